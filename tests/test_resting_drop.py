"""A drop at rest (g = 0, no wall) and the drop's free fall before impact (issue "Hydrostatic rest
and a resting drop"; physics-spec §4 "near-surface band [choice]"; `benchmarks/resting_drop.py`
is the full study, these are its invariants at Δx = 1e-3 m = d₀/20, 316 fluid particles).

* The lattice disc at ρ = ρ₀, v = 0, g = 0 is an exact equilibrium of the discrete equations:
  p = c²(ρ − ρ₀) = 0, τ_p = 0 and every pair term is proportional to v_ij, ρ_j − ρ_i, p, τ or g,
  so all rates are exactly 0 and the shift (∝ |v|) is 0 too. The surface flags are the lattice
  perimeter of the detection test (spec §4) and never change.
* With a zero-mean random velocity of std 0.01 V per component the drop must stay a drop: momentum
  ~0, area (Σ m/ρ) drift at the acoustic-noise level, the perimeter flagged and the interior not,
  the noise decaying (viscous and polymer damping), no clustering.
* In free fall (the drop scene: wall, g, v₀) the drop moves as a rigid body until it is 2h from the
  wall: its centre of mass follows the analytic y₀ − v₀t − gt²/2 (internal forces cancel, and the
  kick-drift-kick step is exact for a constant acceleration) and every particle stays within a
  small fraction of Δx of its rigidly moved initial position.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax.config import SolverConfig
from vesph_jax.drop_run import DROP_SOLVER_DEFAULTS, RunOptions, choose_dt, simulator_for
from vesph_jax.scenes.drop import DropImpact, lattice_neighbours
from vesph_jax.state import make_state
from vesph_jax.timestep import steps_per_interval

DX = 1e-3
VALIDATION = dict(re=5.0, wi=1.0, beta=0.1)
SAVE_EVERY = 0.05  # save interval in d₀/V (37–40 steps)


def _resting(noise):
    """The drop scene's fluid lattice without wall, g = 0, drop solver defaults, shifting on."""
    scene = DropImpact(dx=DX, g=0.0, **VALIDATION)
    (fx, fy), _ = scene.lattice()
    n = fx.size
    yc = scene.height * scene.d0
    half = 0.5 * scene.d0 + 10 * DX  # margins ≫ 2h + skin: no periodic images in the list
    cfg = SolverConfig(
        dx=DX,
        n_fluid=n,
        n_wall=0,
        box=(2 * half, 2 * half),
        origin=(-half, yc - half),
        free_surface=True,
        shifting=True,
        **{**DROP_SOLVER_DEFAULTS, "mirror_x": False},  # a whole disc, built here
    )
    rng = np.random.default_rng(0)
    vx, vy = (rng.normal(0.0, noise * scene.v0, n) if noise else np.zeros(n) for _ in range(2))
    st = make_state(
        fx, fy, vx - vx.mean(), vy - vy.mean(), np.full(n, scene.rho0), dtype=jnp.float64
    )
    return scene, cfg, st, scene.params(jnp.float64)


def _run(scene, cfg, st, prm, t_end):
    dt_bound, info = choose_dt(RunOptions(dx=DX, **VALIDATION), scene, cfg.h)
    nsp, dt = steps_per_interval(SAVE_EVERY * scene.time_scale, dt_bound)
    n_saves = int(round(t_end / SAVE_EVERY))
    sim = simulator_for(cfg, st.n)  # the noise test reuses the rest test's compiled code
    res = sim.simulate(st, prm, dt=dt, steps_per_save=nsp, n_saves=n_saves, v_bound=info["v_bound"])
    assert not res.warnings, res.warnings
    return res


@pytest.fixture(scope="module")
def rest_lattice():
    scene, cfg, st, prm = _resting(0.0)
    fx, fy = np.asarray(st.x), np.asarray(st.y)
    has4, has8 = lattice_neighbours(fx, fy, DX, scene.height * scene.d0)
    return dict(lack4=~has4, lack8=~has8)


def test_resting_drop_is_an_exact_equilibrium(rest_lattice):
    scene, cfg, st, prm = _resting(0.0)
    res = _run(scene, cfg, st, prm, t_end=0.3)  # 225 steps
    f = res.fields
    # every rate is exactly 0 in floating point (see the module docstring; measured: exactly 0
    # to T = 4, benchmarks/resting_drop.py); 1e-12 leaves room only for round-off
    assert float(res.monitor["vmax"].max()) <= 1e-12 * scene.v0
    assert np.abs(f["x"] - f["x"][0]).max() <= 1e-12 * DX
    assert np.abs(f["y"] - f["y"][0]).max() <= 1e-12 * DX
    assert np.abs(f["rho"] / scene.rho0 - 1.0).max() <= 1e-12
    assert float(res.monitor["min_pair"].min()) == pytest.approx(DX, rel=1e-12)
    # surface flags: the spec §4 lattice-disc criterion at t = 0 (the saved t0 snapshot is the
    # initialised state): every particle lacking one of its 4 axis neighbours (56 of them), none
    # with all 8; the staircase corners (4 but not 8) may go either way, as in the spec's test
    # (measured: none flagged here, but they sit within round-off of the scan test's threshold)
    lack4, lack8 = rest_lattice["lack4"], rest_lattice["lack8"]
    corner = lack8 & ~lack4
    assert int(lack4.sum()) == 56
    f0 = f["surface"][0] != 0
    assert np.all(f0[lack4]) and not np.any(f0[~lack8])
    # then the same set at every save (one compiled loop); against t0 (another compiled
    # function) only the corners may differ
    surf = f["surface"][1:] != 0
    assert np.all(surf == surf[:1]), "surface flags changed in a drop at exact rest"
    assert np.all((surf[0] == f0) | corner)


def test_resting_drop_with_velocity_noise(rest_lattice):
    eps = 0.01  # velocity noise std / V per component (Ma ≈ 3e-3)
    scene, cfg, st, prm = _resting(eps)
    res = _run(scene, cfg, st, prm, t_end=0.5)  # 375 steps
    f, mon = res.fields, res.monitor
    m = scene.rho0 * cfg.area
    mass = m * cfg.n_fluid  # fixed particle masses: the total mass is conserved by construction
    # momentum: internal forces are pairwise antisymmetric, but the Taylor correction after the
    # shift (v ← v + δr·∇v) is not momentum conserving; measured max |P|/(MV) = 8.9e-9 (shifting
    # off: 3e-19). 1e-7 allows 10× that and is ≪ the noise's own momentum scale ε/√N = 6e-4
    p = np.hypot(f["vx"].sum(1), f["vy"].sum(1)) * m / (mass * scene.v0)
    assert p.max() <= 1e-7, p.max()
    # area Σ m/ρ: the noise makes acoustic density fluctuations of δρ/ρ₀ ~ εV/c = 8e-4 per
    # particle; their mean over N = 316 is ~8e-4/√N = 4.5e-5 (measured max drift 3.07e-5);
    # a systematic drift of the area (e.g. a shift that compresses the drop) would exceed 1e-4
    area = (m / f["rho"]).sum(1)
    assert np.abs(area / area[0] - 1).max() <= 1e-4
    # flags: the particles move by ~εV·(damping time) ≲ 0.02 Δx, so every perimeter particle
    # (lacking an axis neighbour) stays flagged and no interior particle (all 8) is ever flagged;
    # the staircase corners (4 but not 8 neighbours) may go either way (measured: 1 of them
    # flips once). The count stays within 56 + 4.
    lack4, lack8 = rest_lattice["lack4"], rest_lattice["lack8"]
    surf = f["surface"][1:] != 0
    assert np.all(surf[:, lack4]), "a perimeter particle lost its surface flag"
    assert not np.any(surf[:, ~lack8]), "an interior particle was flagged"
    assert surf.sum(1).max() <= lack4.sum() + 4
    # speeds: below 0.01 c throughout (max |v| = 0.039 V = 3.1e-3 c, monitor), never above the
    # initial maximum (nothing drives the flow), and damped: the last interval's max is 2.3e-3 V
    # at T = 0.5 (6 % of the start); 20 % leaves room
    v0max = float(np.hypot(f["vx"][0], f["vy"][0]).max())
    assert float(mon["vmax"].max()) <= min(v0max * (1 + 1e-9), 0.01 * scene.c)
    assert float(mon["vmax"][-1]) <= 0.2 * v0max
    # no clustering (measured min pair 0.978 Δx)
    assert float(mon["min_pair"].min()) >= 0.9 * DX


def test_free_fall_is_rigid():
    # the drop scene with its solver defaults (near-surface band on, relative shifting velocity)
    scene = DropImpact(dx=DX, **VALIDATION)
    # the whole drop, as measured in benchmarks/resting_drop.py
    cfg, st = scene.build(jnp.float64, shifting=True, **{**DROP_SOLVER_DEFAULTS, "mirror_x": False})
    prm = scene.params(jnp.float64)
    nf = cfg.n_fluid
    y = np.asarray(st.y)
    # stop while the lowest fluid particle is 2h + Δx above the top wall particle: no fluid–wall
    # pair in the kernel support (gap 31 Δx at t = 0 → T_stop = 1.207, run to T = 1.2)
    gap = y[:nf].min() - y[nf:].max() - cfg.r_cut - DX
    g, v0 = scene.g, scene.v0
    t_stop = (-v0 + math.sqrt(v0 * v0 + 2 * g * gap)) / g
    t_end = math.floor(t_stop / scene.time_scale / SAVE_EVERY) * SAVE_EVERY
    res = _run(scene, cfg, st, prm, t_end=t_end)
    f, t = res.fields, res.t
    assert f["y"][-1].min() - y[nf:].max() > cfg.r_cut  # the wall never came into reach
    drop = v0 * t + 0.5 * g * t * t  # analytic fall distance
    assert drop[-1] > 25 * DX
    # centre of mass: internal forces cancel pairwise and the step is exact for constant g, so
    # only round-off and the (non-conservative) shift move it off the analytic curve (measured
    # 2e-7 Δx); a half-kick or Δt error would give O(g Δt t) ≈ 6e-3 Δx
    com_dev = f["y"].mean(1) - (f["y"][0].mean() - drop)
    assert np.abs(com_dev).max() <= 1e-4 * DX
    assert np.abs(f["x"].mean(1) - f["x"][0].mean()).max() <= 1e-4 * DX
    # shape: displacement from the rigid motion. Measured 4.7e-3 Δx, from the δ-SPH density
    # diffusion (its hydrostatic term ρ₀g·x_ji/c² builds a density gradient in a drop that is in
    # free fall; without diffusion the fall is rigid to 2e-12 Δx). The absolute shifting law
    # pushes the near-surface layers out by 0.39 Δx (with the band) and 0.83 Δx (without it):
    # the bound 0.02 Δx separates a rigid fall from any of those
    dev = np.hypot(f["x"] - f["x"][0], f["y"] - (f["y"][0] - drop[:, None]))
    assert dev.max() <= 0.02 * DX, dev.max() / DX
    # the velocity stays the rigid one, v₀ + g t downwards (measured max deviation 3.2e-4 V)
    vdev = np.hypot(f["vx"], f["vy"] + (v0 + g * t)[:, None])
    assert vdev.max() <= 2e-3 * v0
    # Σ m/ρ (measured +1.1e-7) and min pair distance (0.995 Δx)
    area = (scene.rho0 * cfg.area / f["rho"]).sum(1)
    assert abs(area[-1] / area[0] - 1) <= 1e-5
    assert float(res.monitor["min_pair"].min()) >= 0.98 * DX
