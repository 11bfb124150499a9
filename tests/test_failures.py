"""Every failure mode of a run is detected and reported with its cause, step and time
(`integrator.SimulationError`), never written out as a silent NaN file.

The failure modes are those of the stability map (`benchmarks/stability_map.py`): non-finite
values, loss of positive-definiteness of the conformation tensor, a particle leaving the
neighbour-search box, a step longer than the neighbour list's skin; each is provoked here on a coarse drop, and a time step far above the
stable one (spec §5) must end in one of them, with the failure recorded in the run's file.
"""

from __future__ import annotations

import dataclasses

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import integrator as it
from vesph_jax.drop_run import DROP_SOLVER_DEFAULTS, RunOptions, choose_dt, run_drop
from vesph_jax.scenes.drop import DropImpact

DX = 1.6e-3


@pytest.fixture(scope="module")
def drop():
    scene = DropImpact(dx=DX)
    cfg, st = scene.build(jnp.float64, **DROP_SOLVER_DEFAULTS)
    prm = scene.params(jnp.float64)
    dt, info = choose_dt(RunOptions(dx=DX), scene, cfg.h)
    sim = it.Simulator(cfg, st.n)
    return scene, cfg, st, prm, dt, info["v_bound"], sim


def _fails(drop, **changes):
    scene, cfg, st, prm, dt, v_bound, sim = drop
    st = dataclasses.replace(st, **changes)
    with pytest.raises(it.SimulationError) as e:
        sim.simulate(st, prm, dt=dt, steps_per_save=25, n_saves=4, v_bound=v_bound)
    err = e.value
    assert 0 <= err.step <= 100
    assert np.isfinite(err.time) and err.time == pytest.approx(err.step * dt, rel=1e-9)
    assert f"step {err.step}" in str(err) and err.cause in str(err)
    return err


def test_non_finite_state(drop):
    _, cfg, st, *_ = drop
    err = _fails(drop, vx=st.vx.at[3].set(jnp.nan))
    assert err.code & it.ERR_NONFINITE and "non-finite" in err.cause


def test_conformation_loses_positive_definiteness(drop):
    _, cfg, st, prm, *_ = drop
    fluid = jnp.arange(st.n) < cfg.n_fluid
    # A_xx = 1 + (λ₁/η_p) τ_xx = −2 < 0 on every fluid particle
    bad = -3.0 * prm.eta_p / prm.lam
    err = _fails(drop, txx=jnp.where(fluid, bad, 0.0))
    assert err.code & it.ERR_CONFORMATION and "positive-definiteness" in err.cause


def test_particle_leaving_the_box(drop):
    _, cfg, st, *_ = drop
    err = _fails(drop, vy=st.vy.at[0].set(200.0))
    assert err.code & it.ERR_LEFT_BOX and "left the neighbour-search box" in err.cause


def test_step_longer_than_the_skin(drop):
    """With the midpoint step a particle that moves more than skin·Δx in one step could meet a
    pair the list lacks (`integrator.update_positions`): the run ends at that step."""
    scene, cfg, st, prm, dt, *_ = drop
    assert cfg.time_scheme == "midpoint"
    v = 1.5 * cfg.skin * cfg.dx / dt  # Δt·|v| = 1.5 skin·Δx
    err = _fails(drop, vx=st.vx.at[0].set(v))
    assert err.code & it.ERR_STEP_LENGTH and "in one step" in err.cause
    assert err.step == 1


def test_too_large_time_step_fails_loudly(tmp_path):
    """Δt = 10 × the stable one (spec §5): the run raises, and its file says so."""
    opts = RunOptions(dx=DX, t_end=3.0, precision="float64", chunk_steps=200)
    dt0, _ = choose_dt(opts, opts.drop(), 1.5 * DX)
    opts.dt = 10.0 * dt0
    path = tmp_path / "run.h5"
    with pytest.raises(it.SimulationError) as e:
        run_drop(opts, checkpoint=str(path))
    assert e.value.cause
    with h5py.File(path, "r") as f:
        assert str(f.attrs["status"]).startswith("failed:")
        assert e.value.cause in str(f.attrs["status"])
        for k in ("x", "y", "vx", "rho", "txx"):
            assert np.all(np.isfinite(f["particles"][k][()])), k


def test_speed_above_the_bound_warns_with_the_courant_number(drop):
    """A bound below the drop's own speed: the run finishes, and its warning gives the maximum
    speed and the acoustic Courant number Δt (c + |v|max)/h it reached, recomputed here from the
    run's monitor (spec §5: the automatic Δt keeps it at or below 0.25 at the bound)."""
    scene, cfg, st, prm, dt, _, sim = drop
    bound = 0.5 * scene.impact_speed
    res = sim.simulate(st, prm, dt=dt, steps_per_save=25, n_saves=4, v_bound=bound)
    vmax = float(res.monitor["vmax"].max())
    assert vmax > bound
    (text,) = [w for w in res.warnings if w.startswith("speed exceeded")]
    assert f"max {vmax:.4g} m/s" in text
    assert f"reached {dt * (float(prm.c) + vmax) / cfg.h:.3f}" in text
    quiet = sim.simulate(st, prm, dt=dt, steps_per_save=25, n_saves=4, v_bound=10 * vmax)
    assert not [w for w in quiet.warnings if w.startswith("speed exceeded")]


def test_exceeded_bound_names_the_factor_that_covers_it():
    """A drop that hits the wall at once, with the bound at the impact speed: the jet exceeds it,
    and the run names the `v_bound_factor` (rounded up to 0.1) that covers its speeds."""
    import math

    opts = RunOptions(
        dx=1e-3,
        t_end=0.3,
        save_every=0.1,
        precision="float64",
        v_bound_factor=1.0,
        scene=dict(wall_half_width=1.2, height=0.56, top=2.0),
    )
    res = run_drop(opts)
    vmax = float(res.monitor["vmax"].max())
    assert vmax > res.scene.impact_speed
    need = math.ceil(10 * vmax / res.scene.impact_speed) / 10
    assert any(f"--set v_bound_factor={need:g} would cover" in w for w in res.warnings), (
        res.warnings
    )
