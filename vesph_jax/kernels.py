"""SPH smoothing kernels (2D).

The cubic B-spline (M4) kernel of Monaghan & Lattanzio (1985) in two dimensions, support radius
2h (spec §2, the default), and the Wendland (1995) C2 kernel with the same support, which has no
pairing instability (Dehnen & Aly 2012, MNRAS 425, 1068–1082: its Fourier transform is
positive), selected by `SolverConfig.kernel`. All functions are written for arrays of distances
and are safe at r = 0 and beyond the support (they return 0 there, never NaN).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

#: Support radius in units of h.
SUPPORT = 2.0


def cubic_sigma(h):
    """2D normalisation of the M4 kernel, 10 / (7 π h²)  [1/m²]."""
    return 10.0 / (7.0 * math.pi * h * h)


def cubic_w(r, h):
    """Kernel value W(r, h)  [1/m²], 2D cubic spline (Monaghan & Lattanzio 1985).

    W = σ (1 − 3/2 q² + 3/4 q³) for 0 ≤ q < 1, σ/4 (2 − q)³ for 1 ≤ q < 2, 0 beyond,
    with q = r/h and σ = 10/(7πh²).
    """
    q = r / h
    s = cubic_sigma(h)
    inner = 1.0 - 1.5 * q * q + 0.75 * q * q * q
    outer = 0.25 * (2.0 - q) ** 3
    return s * jnp.where(q < 1.0, inner, jnp.where(q < 2.0, outer, 0.0))


def cubic_dw(r, h):
    """Radial derivative dW/dr  [1/m³] of the 2D cubic spline; 0 at r = 0 and for q ≥ 2.

    dW/dr = σ/h (−3 q + 9/4 q²) for q < 1, −3σ/(4h) (2 − q)² for 1 ≤ q < 2.
    The gradient with respect to x_i is ∇_i W_ij = dW/dr · (x_i − x_j) / r_ij.
    """
    q = r / h
    s = cubic_sigma(h) / h
    inner = -3.0 * q + 2.25 * q * q
    outer = -0.75 * (2.0 - q) ** 2
    return s * jnp.where(q < 1.0, inner, jnp.where(q < 2.0, outer, 0.0))


def wendland_c2_sigma(h):
    """2D normalisation of the Wendland C2 kernel with support 2h, 7 / (4 π h²)  [1/m²]."""
    return 7.0 / (4.0 * math.pi * h * h)


def wendland_c2_w(r, h):
    """Kernel value W(r, h)  [1/m²], 2D Wendland C2 with support 2h (Wendland 1995; the
    normalisation of Dehnen & Aly 2012, Table 1, with H = 2h).

    W = σ (1 − q/2)⁴ (2q + 1) for 0 ≤ q < 2, 0 beyond, with q = r/h and σ = 7/(4πh²).
    """
    q = r / h
    t = jnp.maximum(1.0 - 0.5 * q, 0.0)
    t2 = t * t
    return wendland_c2_sigma(h) * t2 * t2 * (2.0 * q + 1.0)


def wendland_c2_dw(r, h):
    """Radial derivative dW/dr  [1/m³] of the 2D Wendland C2 kernel; 0 at r = 0 and for q ≥ 2.

    dW/dr = −5 σ/h q (1 − q/2)³.
    """
    q = r / h
    t = jnp.maximum(1.0 - 0.5 * q, 0.0)
    return -5.0 * wendland_c2_sigma(h) / h * q * t * t * t


#: `SolverConfig.kernel` → (W(r, h), dW/dr(r, h)).
KERNELS = {"cubic": (cubic_w, cubic_dw), "wendland_c2": (wendland_c2_w, wendland_c2_dw)}


def kernel_w(name: str):
    """W(r, h) of the kernel `name` (`KERNELS`)."""
    return KERNELS[name][0]


def kernel_dw(name: str):
    """dW/dr(r, h) of the kernel `name` (`KERNELS`)."""
    return KERNELS[name][1]
