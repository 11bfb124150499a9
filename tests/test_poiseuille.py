"""Start-up planar Poiseuille flow (physics-spec §8): the series, then the SPH channel against it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax.analytic import newtonian_poiseuille, startup_channel_fd, waters_king
from vesph_jax.integrator import Simulator
from vesph_jax.scenes.layer import PeriodicLayer
from vesph_jax.timestep import stable_dt


def test_waters_king_series_values():
    """Half-gap E_h = 4E = 1, β = 1/9: centreline u/ū∞ from physics-spec §8."""
    L, nu0 = 1.0, 1.0
    lam = 0.25 * L * L / nu0  # E = ν₀λ₁/L² = 0.25
    F = 1.0
    ubar = F * L * L / (12 * nu0)
    ref = {0.5: 1.4896, 1: 2.4662, 2: 2.0580, 3: 1.3214, 5: 1.5237, 10: 1.5039}
    for tt, val in ref.items():
        u = waters_king(0.5 * L, tt * lam, F=F, L=L, nu0=nu0, lam=lam, beta=1 / 9)
        assert abs(u / ubar - val) < 1e-3, (tt, u / ubar, val)


@pytest.mark.parametrize("E,beta", [(1.0, 0.05), (0.25, 1 / 9), (0.0, 1.0)])
def test_series_against_finite_differences(E, beta):
    """The series (Waters–King; Morris for E = 0) against an independent 1D finite-difference
    solution (`startup_channel_fd`, 200 cells): within 1e-3 ū∞ at five heights and six times up
    to 10λ₁ of E = 0.25. This covers the strongly elastic E = 1, β = 0.05 case of the channel
    benchmark, whose series values physics-spec §8 does not list (measured: 2e-5 ū∞)."""
    L, rho, eta0, F = 0.01, 1000.0, 1.0, 1.2
    nu0 = eta0 / rho
    ubar = F * L * L / (12 * nu0)
    lam = E * rho * L * L / eta0
    t = np.array([0.5, 1, 2, 3, 5, 10]) * 0.25 * rho * L * L / eta0
    y = np.array([0.1, 0.25, 0.5, 0.7, 0.9]) * L
    fd = startup_channel_fd(y, t, F=F, L=L, rho=rho, eta0=eta0, lam=lam, beta=beta)
    for n, tn in enumerate(t):
        if E == 0:
            ser = newtonian_poiseuille(y, tn, F=F, L=L, nu=nu0)
        else:
            ser = waters_king(y, tn, F=F, L=L, nu0=nu0, lam=lam, beta=beta)
        np.testing.assert_allclose(fd[n], ser, rtol=0, atol=1e-3 * ubar, err_msg=f"t={tn}")


def test_newtonian_limit_of_series():
    """Waters–King with λ₁ → 0 tends to the Newtonian (Morris) series."""
    L, nu, F = 1.0, 1.0, 1.0
    y = np.linspace(0.05, 0.95, 7)
    for t in (0.01, 0.05, 0.2):
        a = waters_king(y, t, F=F, L=L, nu0=nu, lam=1e-6, beta=0.5)
        b = newtonian_poiseuille(y, t, F=F, L=L, nu=nu)
        np.testing.assert_allclose(a, b, atol=2e-4 * F * L * L / nu)


def _channel(nres, lam, beta, n_saves=10, t_end=None, F=1.2, **cfg_options):
    L, eta0, rho, c = 0.01, 1.0, 1000.0, 1.0
    dx = L / nres
    # width ≥ 3 cell-list cells: jax-md's no-cell-list path warns (int64→int32 scatter) under x64
    lay = PeriodicLayer(dx=dx, width=12 * dx, depth=L, c=c, eta=eta0, top_wall=True, g=0.0)
    cfg, st = lay.build(jnp.float64, **cfg_options)
    prm = lay.params(jnp.float64, lam=lam, beta=beta, gx=F, gy=0.0)
    dt, _, _ = stable_dt(h=cfg.h, rho0=rho, c=c, eta0=eta0, beta=beta, lam=lam, g=0.0, v_bound=0.1)
    if t_end is None:
        t_end = 10 * lam if lam > 0 else 0.1
    nsp = int(np.ceil(t_end / n_saves / dt))
    dt = t_end / n_saves / nsp
    res = Simulator(cfg, st.n).simulate(
        st, prm, dt=dt, steps_per_save=nsp, n_saves=n_saves, v_bound=0.1
    )
    return res, dict(F=F, L=L, nu0=eta0 / rho, dx=dx)


def _centre_errors(res, p, lam, beta):
    """Signed centreline error (u_c − u_series)/ū∞ at each save after the first; the two rows
    next to y = L/2, each against the series at its own height."""
    ubar = p["F"] * p["L"] ** 2 / (12 * p["nu0"])
    out = []
    for k in range(1, len(res.t)):
        y, u = res.fields["y"][k], res.fields["vx"][k]
        c = np.abs(y - p["L"] / 2) < 0.6 * p["dx"]
        ref = waters_king(y[c], res.t[k], F=p["F"], L=p["L"], nu0=p["nu0"], lam=lam, beta=beta)
        out.append(float((u[c].mean() - np.mean(ref)) / ubar))
    return np.array(out)


@pytest.mark.slow
def test_oldroyd_b_channel_centreline():
    """E = 0.25, β = 1/9, L/Δx = 40, the channel's corrected velocity gradient: centreline within
    2.5 % of ū∞ of the Waters–King series at 10 saves over t ≤ 10λ₁, through the overshoot to
    the steady state (measured: max 1.53 % at t = 3λ₁; benchmarks/channel_convergence.py, with
    a save every 0.1λ₁, finds 1.6 % at L/Δx = 40)."""
    lam = 0.25 * 1000 * 0.01**2 / 1.0
    res, p = _channel(40, lam, 1 / 9)
    err = _centre_errors(res, p, lam, 1 / 9)
    assert np.max(np.abs(err)) < 0.025, err


@pytest.mark.slow
def test_channel_corrected_gradient_removes_lattice_bias():
    """E = 0.25, β = 1/9, L/Δx = 80, saves at t = 0.5, 1, 1.5, 2 λ₁ (the overshoot's fall).

    The uncorrected velocity gradient carries the lattice moment of the kernel gradient (1.0067 at
    h = 1.5Δx, physics-spec §2) into the polymer stress, and its error at t = 2λ₁ grows with
    refinement (−1.0 / −2.0 % of ū∞ at L/Δx = 40 / 80, benchmarks/results/README.md session 5);
    with k B (Bonet & Lok 1999, the channel's default) the error converges. Measured here:
    corrected max 0.46 %, uncorrected −2.02 % at 2λ₁. The tolerances separate the two."""
    lam = 0.25 * 1000 * 0.01**2 / 1.0
    res, p = _channel(80, lam, 1 / 9, n_saves=4, t_end=2 * lam)
    corrected = _centre_errors(res, p, lam, 1 / 9)
    assert np.max(np.abs(corrected)) < 0.01, corrected
    res, p = _channel(80, lam, 1 / 9, n_saves=4, t_end=2 * lam, gradient_correction=False)
    plain = _centre_errors(res, p, lam, 1 / 9)
    assert plain[-1] < -0.015, plain


@pytest.mark.slow
def test_newtonian_channel_viscosity_unbiased():
    """Newtonian start-up at L/Δx = 20 against Morris et al. (1997)'s series with the consistent
    viscous operator (`viscous_eta2=0`): centreline within 0.6 % of ū∞ at each of 10 saves to
    t = L²/ν (then steady to 5e-5). Measured: max 0.33 %. With the default regularisation
    η² = 0.01 h² the viscosity is ~1.2 % low at every resolution and the same run reaches
    1.15 %, so the tolerance separates the two operators."""
    res, p = _channel(20, 0.0, 1.0, viscous_eta2=0.0)
    ubar = p["F"] * p["L"] ** 2 / (12 * p["nu0"])
    for k in range(1, len(res.t)):
        y, u = res.fields["y"][k], res.fields["vx"][k]
        c = np.abs(y - p["L"] / 2) < 0.6 * p["dx"]
        ref = newtonian_poiseuille(y[c], res.t[k], F=p["F"], L=p["L"], nu=p["nu0"])
        err = abs(u[c].mean() - np.mean(ref)) / ubar
        assert err < 0.006, (res.t[k], err)


def test_background_pressure_exerts_no_force_on_the_lattice():
    """A constant background pressure p_b = 10 Pa in the closed channel at rest (F = 0): on the
    lattice of fluid and wall particles Σ_j ∇_i W_ij = 0, so the symmetric SPH pressure force of a
    constant p_b vanishes (the continuum's ∇p_b = 0). 56 steps, float64: every velocity stays at
    round-off and the density stays ρ₀ (the equation of state has no p_b)."""
    lam = 0.25 * 1000 * 0.01**2
    res, _ = _channel(20, lam, 0.05, n_saves=2, t_end=56 * 1.7e-4, F=0.0, background_pressure=10.0)
    assert res.n_steps >= 40
    for k in range(len(res.t)):
        speed = np.hypot(res.fields["vx"][k], res.fields["vy"][k])
        assert speed.max() < 1e-12, (k, speed.max())  # [m/s]; p_b/ρ₀ over 1 Δx ~ 20 m/s²
        np.testing.assert_allclose(res.fields["rho"][k], 1000.0, rtol=1e-12)


def test_background_pressure_needs_a_confined_scene():
    from vesph_jax.config import SolverConfig

    with pytest.raises(ValueError, match="background_pressure > 0 needs a confined scene"):
        SolverConfig(dx=1e-3, n_fluid=4, box=(1.0, 1.0), background_pressure=1.0)
    with pytest.raises(ValueError, match="background_pressure must be a finite pressure >= 0"):
        SolverConfig(dx=1e-3, n_fluid=4, box=(1.0, 1.0), background_pressure=-1.0)
    lay = PeriodicLayer(dx=1e-3, width=0.012, depth=0.01, g=0.0)
    with pytest.raises(ValueError, match="needs the closed channel"):
        lay.build(jnp.float64, background_pressure=1.0)


def test_background_pressure_enters_the_stress():
    """`background_pressure` p_b is applied: the merged pressure of the stress is c²(ρ − ρ₀) + p_b
    on every fluid particle and on every wall particle with fluid near (its Shepard value + p_b),
    and the wall density is that of p_b = 0 (the equation of state has no p_b)."""
    from vesph_jax import integrator

    lay = PeriodicLayer(dx=1e-3, width=0.012, depth=0.01, c=1.0, eta=1.0, top_wall=True, g=0.0)
    cfg0, st = lay.build(jnp.float64)
    cfg1, _ = lay.build(jnp.float64, background_pressure=10.0)
    prm = lay.params(jnp.float64, lam=0.025, beta=0.1, gx=0.0, gy=0.0)
    st = st.__class__(**{**st.__dict__, "rho": st.rho * (1.0 + 1e-3 * np.cos(st.y / 0.003))})
    mg = []
    evaluate = jax.jit(integrator.evaluate, static_argnames="cfg")  # one program, not one per op
    for cfg in (cfg0, cfg1):
        nbrs = Simulator(cfg, st.n).allocate(st)
        mg.append(evaluate(st, nbrs.idx, prm, cfg=cfg, dt=jnp.zeros((), st.x.dtype)).mg)
    near = np.asarray(mg[0].rho) != 1000.0  # wall rows with fluid near, and all fluid rows
    nf = cfg0.n_fluid
    np.testing.assert_allclose(np.asarray(mg[1].p)[:nf], np.asarray(mg[0].p)[:nf] + 10.0, atol=1e-9)
    wall_near = near[nf:]
    assert wall_near.sum() > 0
    np.testing.assert_allclose(
        np.asarray(mg[1].p)[nf:][wall_near], np.asarray(mg[0].p)[nf:][wall_near] + 10.0, atol=1e-9
    )
    np.testing.assert_allclose(np.asarray(mg[1].rho), np.asarray(mg[0].rho), rtol=1e-13)


@pytest.mark.parametrize("b_over_L", [0.02, 0.05, 0.2])
def test_navier_slip_channel_steady_profile(b_over_L):
    """Steady Newtonian channel with a Navier slip length b on both walls
    (`SolverConfig.wall_slip_length`) against the exact profile
    u(y) = F/(2ν) (y(L − y) + bL), whose centreline is 1 + 4b/L times the no-slip one (1.08, 1.2
    and 1.8 here; b = 0.4, 1 and 4 Δx), at L/Δx = 20, t = 2L²/ν (the slowest mode is down to
    ~3e-5 of u_c). Centreline within 1 %, every particle within 1.5 % of u_c. Measured:
    centreline 0.27 / 0.48 / 0.45 %, profile 0.80 / 0.92 / 0.61 % (and at L/Δx = 40,
    b = 0.05 L: 0.02 % / 0.36 %)."""
    L = 0.01
    res, p = _channel(20, 0.0, 1.0, viscous_eta2=0.0, wall_slip_length=b_over_L * L, t_end=0.2)
    nu, F = p["nu0"], p["F"]
    y, u = res.fields["y"][-1], res.fields["vx"][-1]
    exact = F / (2 * nu) * (y * L - y * y + b_over_L * L * L)
    c = np.abs(y - L / 2) < 0.6 * p["dx"]
    uc = exact[c].mean()
    assert abs(u[c].mean() / uc - 1) < 0.01
    assert np.max(np.abs(u - exact)) / uc < 0.015


def test_wall_slip_length_is_checked():
    from vesph_jax.config import SolverConfig

    for bad in (-1e-4, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="wall_slip_length must be a finite length >= 0"):
            SolverConfig(dx=1e-3, n_fluid=1, box=(1.0, 1.0), wall_slip_length=bad)
    with pytest.raises(ValueError, match="needs wall_slip=False"):
        SolverConfig(dx=1e-3, n_fluid=1, box=(1.0, 1.0), wall_slip_length=1e-4, wall_slip=True)
