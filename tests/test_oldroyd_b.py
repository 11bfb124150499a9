"""The Oldroyd-B constitutive update `equations.oldroyd_b_update` in homogeneous flows.

Start-up of simple shear v_x = γ̇ y from rest (k^{xy} = ∂v_x/∂y = γ̇), upper-convected Maxwell
polymer stress (Bird, Armstrong & Hassager, Dynamics of Polymeric Liquids vol. 1, 2nd ed. 1987,
§7.2 and physics-spec §8):
    τ_xy = η_p γ̇ (1 − e^{−s}),  τ_xx = 2 η_p λ₁ γ̇² (1 − e^{−s} − s e^{−s}),  τ_yy = 0,  s = t/λ₁,
so τ_xx → 2 η_p λ₁ γ̇² at steady state, where the conformation A = I + (λ₁/η_p) τ has
det A = (1 + 2 Wi²) · 1 − Wi² = 1 + Wi², Wi = λ₁ γ̇.

The exponential-Euler step (spec §2) treats the source η_p(k + kᵀ) + λ₁(kτ + τkᵀ) as constant over
a step. τ_xy's source does not involve τ in simple shear (τ_yy = 0), so τ_xy is exact to round-off;
τ_xx's source uses the old τ_xy explicitly, a first-order error: measured max |Δτ_xx| ≈
0.18 (Δt/λ₁) · 2η_pλ₁γ̇² over the start-up. The steady state is a fixed point of the update, exact.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import equations as eq
from vesph_jax.parameters import fluid_params

ETA0, BETA, LAM = 4.0, 0.1, 0.02  # the validation case of spec §6 (η_p = 3.6 Pa·s)


def params(lam=LAM):
    return fluid_params(eta0=ETA0, beta=BETA, lam=lam, dtype=jnp.float64)


def shear_run(gdot, dt, n_steps, lam=LAM):
    """n_steps exponential-Euler steps of simple shear from rest; histories (n_steps,) each."""
    prm = params(lam)

    @jax.jit
    def run(gdot):
        def body(c, _):
            c = eq.oldroyd_b_update(*c, 0.0, gdot, 0.0, 0.0, dt, prm)
            return c, c

        z = jnp.zeros(())
        _, hist = jax.lax.scan(body, (z, z, z), None, length=n_steps)
        return hist

    return [np.asarray(a) for a in run(jnp.asarray(gdot))], prm


def analytic(t, gdot, lam=LAM):
    eta_p = (1.0 - BETA) * ETA0
    s = t / lam
    e = np.exp(-s)
    return 2 * eta_p * lam * gdot**2 * (1 - e - s * e), eta_p * gdot * (1 - e)


@pytest.mark.parametrize("gdot", [10.0, 100.0])  # Wi = 0.2, 2
def test_startup_shear_transient(gdot):
    dt = LAM / 2000
    n = 10 * 2000  # to t = 10 λ₁
    (txx, txy, tyy), prm = shear_run(gdot, dt, n)
    t = dt * np.arange(1, n + 1)
    axx, axy = analytic(t, gdot)
    eta_p = float(prm.eta_p)
    # τ_xy: exact up to round-off
    np.testing.assert_allclose(txy, axy, rtol=0, atol=1e-12 * eta_p * gdot)
    # τ_yy stays 0 (its source vanishes in simple shear)
    assert np.all(tyy == 0.0)
    # τ_xx: first order in Δt, tolerance 0.5 Δt/λ₁ relative to the steady value
    ss = 2 * eta_p * LAM * gdot**2
    err = np.max(np.abs(txx - axx)) / ss
    assert err < 0.5 * dt / LAM, err


def test_startup_shear_first_order_in_dt():
    # halving Δt halves the τ_xx error (first-order explicit upper-convected term)
    gdot = 100.0
    errs = []
    for per_lam in (500, 1000):
        dt = LAM / per_lam
        (txx, _, _), prm = shear_run(gdot, dt, 5 * per_lam)
        t = dt * np.arange(1, 5 * per_lam + 1)
        axx, _ = analytic(t, gdot)
        errs.append(np.max(np.abs(txx - axx)))
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.05), errs


@pytest.mark.parametrize("gdot", [100.0, 500.0])  # Wi = 2, 10
def test_steady_shear_and_conformation(gdot):
    dt = LAM / 200  # steady state is a fixed point: exact for any Δt
    n = 60 * 200  # to t = 60 λ₁ (e^{−60} below round-off)
    (txx, txy, tyy), prm = shear_run(gdot, dt, n)
    eta_p = float(prm.eta_p)
    ss_xx = 2 * eta_p * LAM * gdot**2  # spec §8
    assert txx[-1] == pytest.approx(ss_xx, rel=1e-10)
    assert txy[-1] == pytest.approx(eta_p * gdot, rel=1e-12)
    det, eig = eq.conformation_det(jnp.asarray(txx), jnp.asarray(txy), jnp.asarray(tyy), prm)
    det, eig = np.asarray(det), np.asarray(eig)
    assert np.all(det > 0) and np.all(eig > 0)
    wi = LAM * gdot
    assert det[-1] == pytest.approx(1.0 + wi * wi, rel=1e-10)


def test_pure_relaxation_is_exact():
    # k = 0: τ(t) = τ(0) e^{−t/λ₁} for any Δt (exponential Euler is exact for the relaxation)
    prm = params()
    t0 = (jnp.asarray(30.0), jnp.asarray(-12.0), jnp.asarray(7.5))
    dt = 0.3 * LAM
    tau = t0
    for _ in range(20):
        tau = eq.oldroyd_b_update(*tau, 0.0, 0.0, 0.0, 0.0, dt, prm)
    f = np.exp(-20 * dt / LAM)
    for a, a0 in zip(tau, t0, strict=True):
        assert float(a) == pytest.approx(float(a0) * f, rel=1e-12)


def test_small_lambda_tends_to_viscous_stress():
    # λ₁ → 0⁺: τⁿ⁺¹ → η_p (k + kᵀ) (spec §2), relative error O(λ₁ |k|) plus e^{−Δt/λ₁}
    lam = 1e-9
    prm = params(lam)
    k = (3.0, 40.0, -5.0, -3.0)  # kxx, kxy, kyx, kyy
    tau = (jnp.asarray(100.0), jnp.asarray(50.0), jnp.asarray(-20.0))
    out = eq.oldroyd_b_update(*tau, *k, 1e-5, prm)
    eta_p = float(prm.eta_p)
    want = (2 * eta_p * k[0], eta_p * (k[1] + k[2]), 2 * eta_p * k[3])
    for a, w in zip(out, want, strict=True):
        assert float(a) == pytest.approx(w, rel=1e-6)


def test_newtonian_branch_zero_and_finite_gradients():
    # λ₁ = 0 is the exact Newtonian limit: polymer stress identically 0, its viscosity moves to
    # the Laplacian term (η₀), and nothing evaluates 1/λ₁ unguarded (spec §1)
    k = (3.0, 40.0, -5.0, -3.0)
    tau = (jnp.asarray(100.0), jnp.asarray(50.0), jnp.asarray(-20.0))
    prm0 = params(0.0)
    out = eq.oldroyd_b_update(*tau, *k, 1e-5, prm0)
    assert all(float(a) == 0.0 for a in out)
    assert float(eq.laplacian_viscosity(prm0)) == ETA0
    assert float(eq.laplacian_viscosity(params(LAM))) == pytest.approx(BETA * ETA0)

    def loss(lam, gdot):
        prm = params(lam)

        def body(c, _):
            return eq.oldroyd_b_update(*c, 0.0, gdot, 0.0, 0.0, 1e-4, prm), None

        z = jnp.zeros(())
        (txx, txy, tyy), _ = jax.lax.scan(body, (z, z, z), None, length=50)
        det, eig = eq.conformation_det(txx, txy, tyy, prm)
        energy = eq.elastic_energy_density(txx, txy, tyy, prm)
        return txx + txy + tyy + det + eig + energy + eq.laplacian_viscosity(prm)

    g = jax.jit(jax.grad(loss, argnums=(0, 1)))
    for lam in (0.0, 1e-12, LAM):
        gl, gg = g(jnp.asarray(lam), jnp.asarray(100.0))
        assert np.isfinite(float(gl)) and np.isfinite(float(gg)), lam
    # inside a vmapped batch mixing λ₁ = 0 with λ₁ > 0
    lams = jnp.asarray([0.0, 1e-3, LAM])
    gl, gg = jax.jit(jax.vmap(g, in_axes=(0, None)))(lams, jnp.asarray(100.0))
    assert np.all(np.isfinite(np.asarray(gl))) and np.all(np.isfinite(np.asarray(gg)))
    vals = jax.jit(jax.vmap(loss, in_axes=(0, None)))(lams, jnp.asarray(100.0))
    assert np.all(np.isfinite(np.asarray(vals)))
    # the λ₁ = 0 member of the batch equals the single λ₁ = 0 evaluation
    assert float(vals[0]) == float(jax.jit(loss)(jnp.asarray(0.0), jnp.asarray(100.0)))


def _run_update(update, k, dt, n, prm):
    kxx, kxy, kyx, kyy = (jnp.full((1,), v) for v in k)

    def body(_, t):
        return update(*t, kxx, kxy, kyx, kyy, dt, prm)

    z = jnp.zeros((1,))
    return jax.jit(lambda: jax.lax.fori_loop(0, n, body, (z, z, z)))()


def test_log_conformation_simple_shear_exact_solution():
    """Log-conformation update (Fattal & Kupferman) in homogeneous simple shear from rest:
    τ_xy = η_p γ̇ (1 − e^{−t/λ₁}) and τ_xx → 2 η_p λ₁ γ̇² (physics-spec §8), within the
    O(Δt/λ₁) error of its explicit Euler step (Δt/λ₁ = 1e-3 here)."""
    from vesph_jax.equations import oldroyd_b_update_log
    from vesph_jax.parameters import fluid_params

    lam, gd = 0.1, 5.0
    prm = fluid_params(eta0=2.0, beta=0.25, lam=lam, dtype=jnp.float64)
    eta_p = float(prm.eta_p)
    dt = 1e-4
    for n in (2000, 10000):  # t = 2 λ and 10 λ (steady)
        txx, txy, tyy = _run_update(oldroyd_b_update_log, (0.0, gd, 0.0, 0.0), dt, n, prm)
        t = n * dt
        exact_xy = eta_p * gd * (1 - np.exp(-t / lam))
        np.testing.assert_allclose(float(txy[0]), exact_xy, rtol=2e-3)
    np.testing.assert_allclose(float(txx[0]), 2 * eta_p * lam * gd**2, rtol=2e-3)
    np.testing.assert_allclose(float(tyy[0]), 0.0, atol=1e-6 * eta_p * gd)


def test_log_conformation_keeps_positive_definite_where_tau_form_fails():
    """A strong compression with a large step: the τ-form update loses positive-definiteness of
    A, the log-conformation update cannot."""
    from vesph_jax.equations import conformation_det, oldroyd_b_update, oldroyd_b_update_log
    from vesph_jax.parameters import fluid_params

    prm = fluid_params(eta0=2.0, beta=0.1, lam=0.1, dtype=jnp.float64)
    k = (0.0, 0.0, 0.0, -60.0)  # compress y at 60 1/s
    dt, n = 0.02, 5
    tau = _run_update(oldroyd_b_update, k, dt, n, prm)
    log = _run_update(oldroyd_b_update_log, k, dt, n, prm)
    _, eig_tau = conformation_det(*tau, prm)
    det_log, eig_log = conformation_det(*log, prm)
    assert float(eig_tau[0]) <= 0.0, "the τ-form should fail here (else the test shows nothing)"
    assert float(eig_log[0]) > 0.0 and float(det_log[0]) > 0.0
