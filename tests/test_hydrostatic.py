"""Hydrostatic rest of a fluid layer on the wall (physics-spec §3 and §8): the first check of the
wall model (Adami, Hu & Adams, J. Comput. Phys. 231 (2012) 7057, validate their wall with a
hydrostatic tank).

A layer of depth H = 20 mm (20 particle rows, Δx = 1 mm), periodic in x, on a 3-layer dummy-
particle wall under gravity, started from the hydrostatic density ρ = ρ₀ + ρ₀ g (H − y)/c², must
stay at rest: p = c²(ρ − ρ₀) within 2 % of ρ₀ g (H − y) (relative to ρ₀ g H) and
|v| ≤ 1e-3 √(g H), at every saved time (spec §8: "stays at rest").

The pressure check leaves out the rows within 2h = 3Δx of the free surface: there the kernel
support is truncated, the SPH pressure gradient is one-sided and those rows settle to a slightly
different spacing (the top row rises by ~0.01Δx and its p sits 1.4–2 % of ρ₀gH above hydrostatic),
a known free-surface property of SPH (Colagrossi, Antuono & Le Touzé, Phys. Rev. E 79 (2009)
056701) and not a wall error. The velocity bound applies to every fluid particle.

The run is 0.2 s (≈ 5400 steps at the acoustic Δt of `timestep.stable_dt`), about 25 acoustic
periods 4H/c of the layer, long enough that a steady drift (e.g. the layer sinking into the wall)
exceeds the tolerance rather than hiding in the start-up transient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import integrator, timestep

T_END = 0.2
N_SAVES = 10

CASES = {
    "default": {},  # the configuration PeriodicLayer builds (solver defaults)
    "no_density_diffusion": {"density_diffusion": 0.0},  # the wall model alone
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_hydrostatic_rest(layer_simulator, case):
    lay = layer_simulator(**CASES[case])
    sc, sim, st0, prm = lay["scene"], lay["sim"], lay["st0"], lay["prm"]
    assert lay["active"] == "acoustic"
    steps, dt = timestep.steps_per_interval(T_END / N_SAVES, lay["dt"])
    res = sim.simulate(
        st0, prm, dt=dt, steps_per_save=steps, n_saves=N_SAVES, v_bound=lay["v_bound"]
    )
    assert not res.warnings, res.warnings
    f = res.fields
    g, H, rho0, c = sc.g, sc.depth, sc.rho0, sc.c
    deep = f["y"][0] < H - 3.0 * sc.dx  # rows more than 2h below the free surface
    assert deep.sum() == 17 * 20
    v_tol = 1e-3 * np.sqrt(g * H)
    worst_p = worst_v = 0.0
    for k in range(1, N_SAVES + 1):
        y = f["y"][k]
        p = c * c * (f["rho"][k] - rho0)
        err = np.abs(p - rho0 * g * (H - y))[deep] / (rho0 * g * H)
        speed = np.hypot(f["vx"][k], f["vy"][k])
        worst_p = max(worst_p, err.max())
        worst_v = max(worst_v, speed.max() / v_tol)
        e_max, v_max = float(err.max()), float(speed.max())
        assert e_max <= 0.02, (
            f"t = {res.t[k]:.3f} s: |p − ρ₀g(H − y)| / ρ₀gH = {e_max:.4f} > 0.02 "
            f"(row of the worst particle: {int(np.argmax(err) // 20)})"
        )
        assert v_max <= v_tol, (
            f"t = {res.t[k]:.3f} s: max |v| = {v_max:.3e} m/s > 1e-3 √(gH) = {v_tol:.3e}"
        )
    print(f"{case}: max pressure error {worst_p:.4f} ρ₀gH, max |v| {worst_v:.3f} × 1e-3 √(gH)")


def test_wall_pressure_extrapolation_at_rest(layer_simulator):
    # Adami et al. (2012) eq. (27) on the hydrostatic layer: p_w = Σ_f [p_f + ρ_f g (y_f − y_w)]
    # W_wf / Σ_f W_wf reproduces ρ₀ g (H − y_w) up to the O(ρ−ρ₀) density factor (< 0.2 %
    # here), so 1e-3 ρ₀gH; wall particles with no fluid in their support get p_w = 0 (spec §3)
    lay = layer_simulator()
    sc, cfg, st0, prm, sim = lay["scene"], lay["cfg"], lay["st0"], lay["prm"], lay["sim"]
    nbrs = sim.allocate(st0)
    rates = jax.jit(integrator.evaluate, static_argnums=3)(
        st0, nbrs.idx, prm, cfg, jnp.zeros((), st0.x.dtype)
    )
    assert bool(rates.window_ok)
    nf = cfg.n_fluid
    yw = np.asarray(st0.y)[nf:]
    pw = np.asarray(rates.mg.p)[nf:]
    rho_w = np.asarray(rates.mg.rho)[nf:]
    # the two upper wall rows lie within 2h = 3Δx of the first fluid row (y = Δx/2)
    near = yw > -2.0 * sc.dx
    assert near.sum() == 2 * 20
    scale = sc.rho0 * sc.g * sc.depth
    np.testing.assert_allclose(pw[near], sc.rho0 * sc.g * (sc.depth - yw[near]), atol=1e-3 * scale)
    # the lowest row is exactly 2h below the first fluid row: outside the support
    assert np.all(pw[~near] == 0.0)
    np.testing.assert_allclose(rho_w, sc.rho0 + pw / sc.c**2, rtol=1e-14)
