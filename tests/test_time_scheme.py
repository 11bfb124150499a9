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
        # against a reference at Δt/16 the ratio for order p is (1 − 16^−p)/(2^−p − 16^−p):
        # 1.87 for p = 1 (2.14 for the next pair), 4.27 for p = 2 (4.6 for the next pair)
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
    x = jnp.array([0.0, 1.0, 2.0])
    st = types.SimpleNamespace(
        x=x, y=jnp.zeros(3), vx=jnp.array([1.0, -1.0, 0.0]), vy=jnp.zeros(3), n=3
    )
    cfg = SolverConfig(dx=0.1, n_fluid=3, box=(10.0, 10.0), origin=(-5.0, -5.0))
    dt = 0.2
    # references: particle 0 ahead of its end position, 1 at its end position, 2 anywhere
    ref = list_positions(jnp.array([0.3, 1.0, 2.0]), jnp.zeros(3), cfg)
    end_cfg = dataclasses.replace(cfg, time_scheme="end")
    mid_cfg = dataclasses.replace(cfg, time_scheme="midpoint")
    np.testing.assert_array_equal(
        integrator.update_positions(st, ref, end_cfg, dt), list_positions(st.x, st.y, cfg)
    )
    got = np.asarray(integrator.update_positions(st, ref, mid_cfg, dt))
    xm = np.asarray(x - 0.5 * dt * st.vx)  # midpoints −0.1, 1.1, 2.0
    # particle 0: end 0.0 is 0.3 from the reference, midpoint −0.1 is 0.4: the midpoint
    assert got[0, 0] == pytest.approx(xm[0] + 5.0)
    # particle 1: end 1.0 is at the reference, midpoint 1.1 is 0.1 away: the midpoint
    assert got[1, 0] == pytest.approx(xm[1] + 5.0)
    # particle 2 does not move: either
    assert got[2, 0] == pytest.approx(2.0 + 5.0)
