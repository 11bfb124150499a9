"""SPH smoothing kernels (2D).

The cubic B-spline (M4) kernel of Monaghan & Lattanzio (1985) in two dimensions, support radius
2h. All functions are written for arrays of distances and are safe at r = 0 and beyond the support
(they return 0 there, never NaN).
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
