"""Order of accuracy in time of the kick-drift-kick step (`SolverConfig.time_scheme`).

"midpoint" (the default) evaluates the continuity equation and the velocity gradient at the
step's midpoint x^{n+½} with the predicted midpoint density, the force with the predicted
velocity ṽ^{n+1}, and takes a midpoint constitutive step: second order. "end" takes those rates
at x^{n+1} with ρⁿ and v^{n+½}: first order. Measured on a short impact of a coarse drop with
shifting off (the shift is a first-order splitting with thresholds), against a run at Δt/16: the
error ratio between Δt and Δt/2 is 2^p for order p. The full-size study is
`benchmarks/time_order.py` (benchmarks/results/README.md, "Session 9").
"""

from __future__ import annotations

import dataclasses
import types

import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import integrator
from vesph_jax.config import SolverConfig
from vesph_jax.neighbours import list_positions
from vesph_jax.parameters import fluid_params
from vesph_jax.scenes.drop import DropImpact

DT = 2e-5  # as tests/test_drop.py: below every stability limit of this drop (acoustic ≈ 3e-5 s)
T_END = 2.4e-3  # contact at ≈ 1.2 ms: half of the window is the impact


def _impact_errors(scheme):
    sc = DropImpact(dx=1e-3, wall_half_width=1.2, height=0.56, top=2.0)
    cfg, st = sc.build(jnp.float64, shifting=False, mirror_x=True, time_scheme=scheme)
    sim = integrator.Simulator(cfg, st.n)
    prm = sc.params(jnp.float64)
    out = {}
    for f in (1, 2, 4, 16):
        n = int(round(T_END / DT)) * f
        res = sim.simulate(
            st, prm, dt=DT / f, steps_per_save=n, n_saves=1, v_bound=1.5 * sc.impact_speed
        )
        out[f] = {k: res.fields[k][-1] for k in ("x", "y", "vx", "vy", "rho", "txx")}
    return {
        f: {k: float(np.sqrt(np.mean((out[f][k] - out[16][k]) ** 2))) for k in out[16]}
        for f in (1, 2, 4)
    }


@pytest.fixture(scope="module")
def impact_errors():
    """RMS differences of the fields at T_END from the Δt/16 run, per scheme and Δt factor."""
    return {scheme: _impact_errors(scheme) for scheme in ("midpoint", "end")}


@pytest.mark.parametrize("scheme", ["midpoint", "end"])
def test_observed_order_in_time(impact_errors, scheme):
    err = impact_errors[scheme]
    for k in ("x", "y", "vx", "vy", "rho", "txx"):
        # against a reference at Δt/16 the ratio of successive errors for order p is
        # (1 − 16^−p)/(2^−p − 16^−p): 2.14 for p = 1 (2.33 for the next pair), 4.05 for p = 2
        # (4.2 for the next pair); measured 2.16–2.18 / 2.34–2.35 and 4.06–4.10 / 4.20–4.32
        r1, r2 = err[1][k] / err[2][k], err[2][k] / err[4][k]
        if scheme == "midpoint":
            assert r1 > 3.3 and r2 > 3.3, (k, r1, r2)
        else:
            assert 1.6 < r1 < 2.6 and 1.6 < r2 < 2.6, (k, r1, r2)


def test_midpoint_error_far_below_end_error(impact_errors):
    for k in ("x", "vx", "rho", "txx"):
        mid, end = impact_errors["midpoint"][1][k], impact_errors["end"][1][k]
        assert mid < 0.2 * end, (k, mid, end)


def _startup_shear(update_scheme, form, dt, n, gdot, prm):
    """n constitutive steps of simple shear from rest with k_xy = γ̇ (homogeneous flow)."""
    cfg = SolverConfig(
        dx=1.0, n_fluid=1, box=(1.0, 1.0), time_scheme=update_scheme, constitutive=form
    )
    z = jnp.zeros((1,))
    tau = (z, z, z)
    k = (z, z + gdot, z, z)
    for _ in range(n):
        st = types.SimpleNamespace(txx=tau[0], txy=tau[1], tyy=tau[2])
        tau = integrator.constitutive_step(st, k, prm, cfg, dt)
    return [float(a[0]) for a in tau]


@pytest.mark.parametrize("form", ["tau", "log"])
def test_constitutive_step_orders(form):
    """Start-up of simple shear against the exact solution (tests/test_oldroyd_b.py): the
    midpoint constitutive step is second order in τ_xx, the end-point one first order."""
    lam, gdot = 0.02, 100.0
    prm = fluid_params(eta0=4.0, beta=0.1, lam=lam, dtype=jnp.float64)
    eta_p = float(prm.eta_p)
    t = 2 * lam
    s = t / lam
    exact_xx = 2 * eta_p * lam * gdot**2 * (1 - np.exp(-s) - s * np.exp(-s))
    for scheme, order in (("midpoint", 2), ("end", 1)):
        errs = []
        for per_lam in (20, 40):
            dt = lam / per_lam
            txx, _, _ = _startup_shear(scheme, form, dt, 2 * per_lam, gdot, prm)
            errs.append(abs(txx - exact_xx))
        ratio = errs[0] / errs[1]
        assert 2**order * 0.8 < ratio < 2**order * 1.25, (scheme, form, errs)


def test_update_positions_take_the_farther_of_midpoint_and_end():
    """The list update is checked at whichever of x^{n+½} and x^{n+1} moved farther from the
    reference, so a rebuild is due when either has moved skin/2."""
    # velocities +1, −1, 0, +1 (m/s), Δt = 0.2 s: midpoints x − 0.1 v
    x = jnp.array([0.0, 1.0, 2.0, 3.0])
    st = types.SimpleNamespace(
        x=x, y=jnp.zeros(4), vx=jnp.array([1.0, -1.0, 0.0, 1.0]), vy=jnp.zeros(4), n=4
    )
    cfg = SolverConfig(dx=0.1, n_fluid=4, box=(10.0, 10.0), origin=(-5.0, -5.0))
    dt = 0.2
    # references: 0 ahead of its end (the midpoint is farther), 1 at its end (midpoint
    # farther), 3 behind its midpoint (the end is farther)
    ref = list_positions(jnp.array([0.3, 1.0, 2.0, 2.8]), jnp.zeros(4), cfg)
    end_cfg = dataclasses.replace(cfg, time_scheme="end")
    mid_cfg = dataclasses.replace(cfg, time_scheme="midpoint")
    np.testing.assert_array_equal(
        integrator.update_positions(st, ref, end_cfg, dt), list_positions(st.x, st.y, cfg)
    )
    got = np.asarray(integrator.update_positions(st, ref, mid_cfg, dt))[:, 0] - 5.0
    np.testing.assert_allclose(got, [-0.1, 1.1, 2.0, 3.0], atol=1e-12)

    # periodic in x: positions and distances in the box frame, through the edge at x = L = 4:
    # the midpoint (−0.05) wraps to 3.95, at the reference; the end (0.05) is 0.1 from it
    per = SolverConfig(dx=0.1, n_fluid=1, box=(4.0, 4.0), periodic_x=True)
    one = types.SimpleNamespace(
        x=jnp.array([0.05]), y=jnp.array([1.0]), vx=jnp.array([1.0]), vy=jnp.zeros(1), n=1
    )
    ref_p = list_positions(jnp.array([3.95]), jnp.array([1.0]), per)
    got = np.asarray(integrator.update_positions(one, ref_p, per, 0.2))
    np.testing.assert_allclose(got[0, 0], 0.05, atol=1e-12)

    # mirror images (2N list positions): an image takes the same choice as its particle
    mir = SolverConfig(dx=0.1, n_fluid=4, box=(10.0, 10.0), origin=(-5.0, -5.0), mirror_x=True)
    x2 = jnp.array([0.5, 1.0, 2.0, 3.0])
    st2 = types.SimpleNamespace(x=x2, y=jnp.zeros(4), vx=st.vx, vy=st.vy, n=4)
    ref2 = list_positions(jnp.array([0.8, 1.0, 2.0, 2.8]), jnp.zeros(4), mir)
    got = np.asarray(integrator.update_positions(st2, ref2, mir, dt))[:, 0] - 5.0
    want = np.array([0.4, 1.1, 2.0, 3.0])
    np.testing.assert_allclose(got, np.concatenate([want, -want]), atol=1e-12)


@pytest.fixture(scope="module")
def shifted_fall_errors():
    """RMS position errors of the shifted validation drop at Δx = 8e-4 after 0.4 d₀/V of free
    fall, at Δt = Δt_auto/f (f = 1, 2, 4) against f = 16, per `shift_speed_time`."""
    from vesph_jax.drop_run import RunOptions, run_drop

    dt_auto = 1.7094017094e-5  # the automatic Δt at Δx = 8e-4 (acoustic limit)
    out = {}
    for sp in ("end", "midpoint"):
        fields = {}
        for f in (1, 2, 4, 16):
            opts = RunOptions(
                dx=8e-4,
                precision="float64",
                t_end=0.4,
                save_every=0.4,
                dt=dt_auto / f,
                solver={"shift_speed_time": sp},
            )
            r = run_drop(opts)
            fields[f] = {k: np.asarray(r.fields[k][-1]) for k in ("x", "y")}
        out[sp] = {
            f: {k: float(np.sqrt(np.mean((fields[f][k] - fields[16][k]) ** 2))) for k in "xy"}
            for f in (1, 2, 4)
        }
    return out


@pytest.mark.parametrize("speed_time", ["end", "midpoint"])
def test_shift_speed_time_sets_the_order_of_the_positions(shifted_fall_errors, speed_time):
    """The shift moves a particle by Δt times a speed: taken at v^{n+1} (the default, "end")
    that is a first-order error in the positions, taken at the drift's v^{n+½} ("midpoint") the
    step stays second order where the shift is smooth (the falling drop: no contact, no flag
    changes). Measured ratios: end 2.27 / 2.38 (x), midpoint 4.05 / 4.19 (session 21)."""
    err = shifted_fall_errors[speed_time]
    for k in "xy":
        r1, r2 = err[1][k] / err[2][k], err[2][k] / err[4][k]
        if speed_time == "midpoint":
            assert r1 > 3.5 and r2 > 3.5, (k, r1, r2)
        else:
            assert 1.8 < r1 < 2.9 and 1.8 < r2 < 2.9, (k, r1, r2)
    if speed_time == "midpoint":
        assert err[1]["x"] < 0.7 * shifted_fall_errors["end"][1]["x"]
