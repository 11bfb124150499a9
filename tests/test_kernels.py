"""The 2D cubic-spline (M4) kernel of Monaghan & Lattanzio (1985), physics-spec §2, and the
Wendland C2 kernel (`SolverConfig.kernel`).

References: Monaghan & Lattanzio, A&A 149 (1985) 135 (the kernel and its 2D normalisation
σ = 10/(7πh²)); Monaghan, Annu. Rev. Astron. Astrophys. 30 (1992) 543 (∫W = 1, compact support
2h); the lattice sum 1.0034 for h = 1.5Δx is physics-spec §2.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

from vesph_jax.kernels import (
    SUPPORT,
    cubic_dw,
    cubic_sigma,
    cubic_w,
    wendland_c2_dw,
    wendland_c2_sigma,
    wendland_c2_w,
)

H_VALUES = [1.0, 1.5e-3, 6e-4]


@pytest.mark.parametrize("kernel", [cubic_w, wendland_c2_w], ids=["cubic", "wendland_c2"])
@pytest.mark.parametrize("h", H_VALUES)
def test_kernel_integrates_to_one_radial(h, kernel):
    # ∫_{R²} W dA = 2π ∫_0^{2h} W(r) r dr = 1 (normalisation, Monaghan & Lattanzio 1985;
    # Dehnen & Aly 2012 for the Wendland kernel)
    val, err = integrate.quad(
        lambda r: 2.0 * math.pi * r * float(kernel(r, h)),
        0.0,
        3.0 * h,
        points=[h, 2.0 * h],
        epsabs=1e-14,
        epsrel=1e-12,
    )
    assert abs(val - 1.0) < 1e-10, val


def test_kernel_integrates_to_one_on_plane():
    # Independent of the radial reduction: a 2D midpoint rule over [-2h, 2h]² (the kernel is C²,
    # so the midpoint rule converges as O(δ²); δ = h/400 gives error ~1e-6).
    h = 1.0
    n = 1600
    s = (np.arange(n) + 0.5) / n * 4.0 * h - 2.0 * h
    gx, gy = np.meshgrid(s, s)
    r = np.hypot(gx, gy)
    area = (4.0 * h / n) ** 2
    total = float(jnp.sum(cubic_w(jnp.asarray(r), h))) * area
    assert abs(total - 1.0) < 1e-5, total


@pytest.mark.parametrize("h", H_VALUES)
def test_dw_matches_finite_difference(h):
    # central difference of W with step 1e-6 h: truncation error O(step²) ~ 1e-12 relative;
    # sample points avoid the knots q = 1, 2 where W''' jumps
    q = np.concatenate([np.linspace(0.01, 0.99, 37), np.linspace(1.01, 1.99, 37)])
    r = q * h
    eps = 1e-6 * h
    fd = (np.asarray(cubic_w(r + eps, h)) - np.asarray(cubic_w(r - eps, h))) / (2 * eps)
    dw = np.asarray(cubic_dw(r, h))
    scale = cubic_sigma(h) / h  # |dW/dr| is O(σ/h)
    np.testing.assert_allclose(dw, fd, rtol=0, atol=1e-7 * scale)
    # and the analytic derivative agrees with JAX's own derivative of W
    ad = np.asarray(jax.vmap(jax.grad(lambda rr: cubic_w(rr, h)))(jnp.asarray(r)))
    np.testing.assert_allclose(dw, ad, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("h", H_VALUES)
def test_support_and_origin(h):
    sigma = cubic_sigma(h)
    assert sigma == pytest.approx(10.0 / (7.0 * math.pi * h * h), rel=1e-15)
    beyond = jnp.asarray([SUPPORT * h, SUPPORT * h * (1 + 1e-12), 2.5 * h, 10 * h, 1e6 * h])
    assert np.all(np.asarray(cubic_w(beyond, h)) == 0.0)
    assert np.all(np.asarray(cubic_dw(beyond, h)) == 0.0)
    # r = 0: W = σ (finite), dW/dr = 0, and the derivatives are finite (no NaN)
    w0 = float(cubic_w(jnp.zeros(()), h))
    assert w0 == pytest.approx(sigma, rel=1e-15)
    assert float(cubic_dw(jnp.zeros(()), h)) == 0.0
    g0 = jax.grad(lambda rr: cubic_w(rr, h))(jnp.zeros(()))
    gg0 = jax.grad(lambda rr: cubic_dw(rr, h))(jnp.zeros(()))
    assert np.isfinite(float(g0)) and np.isfinite(float(gg0))
    # continuity at the knot q = 1 (both branches give σ/4) and just inside the support
    assert float(cubic_w(jnp.asarray(h * (1 - 1e-12)), h)) == pytest.approx(0.25 * sigma, rel=1e-9)
    assert float(cubic_w(jnp.asarray(h * (1 + 1e-12)), h)) == pytest.approx(0.25 * sigma, rel=1e-9)
    assert float(cubic_w(jnp.asarray(1.9 * h), h)) > 0.0
    # W is non-negative and decreasing on [0, 2h)
    r = jnp.linspace(0.0, 2.0 * h, 201)[:-1]
    w = np.asarray(cubic_w(r, h))
    assert np.all(w > 0) and np.all(np.diff(w) < 0)


@pytest.mark.parametrize("dx", [1.0, 4e-4, 1e-4])
def test_lattice_partition_of_unity(dx):
    # square lattice, h = 1.5 Δx, V_j = Δx²: Σ_j V_j W_ij ≈ 1.0034 (physics-spec §2), self term
    # included
    h = 1.5 * dx
    k = np.arange(-4, 5)
    gx, gy = np.meshgrid(k * dx, k * dx)
    r = jnp.asarray(np.hypot(gx, gy))
    total = float(jnp.sum(cubic_w(r, h))) * dx * dx
    assert abs(total - 1.0034) < 1e-3, total
    # ... and not exactly 1: the lattice sum is not the integral
    assert abs(total - 1.0) > 1e-3


# ---- the Wendland C2 kernel (`SolverConfig.kernel="wendland_c2"`): Wendland 1995; 2D
# normalisation σ = 7/(4πh²) for support 2h from Dehnen & Aly 2012 (MNRAS 425, 1068), Table 1


@pytest.mark.parametrize("h", H_VALUES)
def test_wendland_c2_derivative_support_and_origin(h):
    assert wendland_c2_sigma(h) == pytest.approx(7.0 / (4.0 * math.pi * h * h), rel=1e-15)
    r = np.linspace(0.01, 1.99, 67) * h
    eps = 1e-6 * h
    fd = (np.asarray(wendland_c2_w(r + eps, h)) - np.asarray(wendland_c2_w(r - eps, h))) / (2 * eps)
    dw = np.asarray(wendland_c2_dw(r, h))
    scale = wendland_c2_sigma(h) / h
    np.testing.assert_allclose(dw, fd, rtol=0, atol=1e-7 * scale)
    ad = np.asarray(jax.vmap(jax.grad(lambda rr: wendland_c2_w(rr, h)))(jnp.asarray(r)))
    np.testing.assert_allclose(dw, ad, rtol=1e-12, atol=1e-12 * scale)
    beyond = jnp.asarray([SUPPORT * h, 2.5 * h, 1e6 * h])
    assert np.all(np.asarray(wendland_c2_w(beyond, h)) == 0.0)
    assert np.all(np.asarray(wendland_c2_dw(beyond, h)) == 0.0)
    assert float(wendland_c2_w(jnp.zeros(()), h)) == pytest.approx(wendland_c2_sigma(h))
    assert float(wendland_c2_dw(jnp.zeros(()), h)) == 0.0
    assert np.isfinite(float(jax.grad(lambda rr: wendland_c2_dw(rr, h))(jnp.zeros(()))))
    w = np.asarray(wendland_c2_w(jnp.linspace(0.0, 2.0 * h, 201)[:-1], h))
    assert np.all(w > 0) and np.all(np.diff(w) < 0)


def test_kernel_choice_reaches_the_pair_geometry():
    """`SolverConfig.kernel` selects the W and ∇W of every pair; an unknown name is refused."""
    from vesph_jax.config import SolverConfig
    from vesph_jax.equations import pair_geometry

    x = jnp.asarray([0.0, 0.7, 1.9])
    y = jnp.asarray([0.0, 0.4, -0.3])
    idx = jnp.asarray([[0, 0, 1], [1, 2, 2]])
    for name, w, dw in (
        ("cubic", cubic_w, cubic_dw),
        ("wendland_c2", wendland_c2_w, wendland_c2_dw),
    ):
        cfg = SolverConfig(dx=1.0 / 1.5, n_fluid=3, box=(10.0, 10.0), kernel=name)
        pr = pair_geometry(x, y, idx, cfg)
        r = np.hypot(
            np.asarray(x)[idx[0]] - np.asarray(x)[idx[1]],
            np.asarray(y)[idx[0]] - np.asarray(y)[idx[1]],
        )
        np.testing.assert_allclose(pr.w, w(r, cfg.h), rtol=1e-6)
        np.testing.assert_allclose(pr.dwr, dw(r, cfg.h) * r, rtol=1e-6)
    with pytest.raises(ValueError, match="kernel must be one of"):
        SolverConfig(dx=1.0, n_fluid=3, box=(10.0, 10.0), kernel="gaussian")
