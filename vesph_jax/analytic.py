"""Analytic reference solutions (physics-spec §8).

* Start-up planar Poiseuille flow of an Oldroyd-B fluid between plates at y = 0 and y = L driven
  by a body force F from rest: Waters & King (1970), in the full-gap form of the spec.
* Its Newtonian limit (Morris et al. 1997).
* Homogeneous simple shear of an Oldroyd-B fluid from rest.

And one numerical reference that does not share their derivation: the same start-up channel by
1D finite differences (`startup_channel_fd`), which checks the series (tested to 2e-5 ū∞).
"""

from __future__ import annotations

import numpy as np


def waters_king(y, t, *, F, L, nu0, lam, beta, terms=200):
    """Velocity u(y, t) [m/s] of start-up Oldroyd-B Poiseuille flow (Waters & King 1970).

    With N = (2k − 1)π, E = ν₀λ₁/L², t̃ = t/λ₁, α_N = 1 + βEN², β_N = √(α_N² − 4EN²) (complex when
    negative), γ_N = 1 − (2 − β)EN²:
    u = F/(2ν₀) y(L − y) − Σ_k 4FL²/(ν₀N³) sin(Ny/L) e^{−α_N t̃/2}[cosh(β_N t̃/2) + γ_N/β_N sinh(β_N t̃/2)],
    the bracket evaluated as ½[(1 + γ/β) e^{(β−α)t̃/2} + (1 − γ/β) e^{−(β+α)t̃/2}] so that it does not
    overflow (spec §8).
    """
    y = np.asarray(y, float)
    E = nu0 * lam / L**2
    tt = t / lam
    u = F / (2 * nu0) * y * (L - y)
    for k in range(1, terms + 1):
        N = (2 * k - 1) * np.pi
        a = 1 + beta * E * N * N
        b = np.sqrt(complex(a * a - 4 * E * N * N))
        g = 1 - (2 - beta) * E * N * N
        br = 0.5 * (
            (1 + g / b) * np.exp((b - a) * tt / 2) + (1 - g / b) * np.exp(-(b + a) * tt / 2)
        )
        u = u - 4 * F * L * L / (nu0 * N**3) * np.sin(N * y / L) * br.real
    return u


def startup_channel_fd(y, t_out, *, F, L, rho, eta0, lam, beta, cells=200):
    """Start-up Oldroyd-B (or, with λ₁ = 0, Newtonian) channel flow by 1D finite differences: an
    independent numerical reference for the series above (not a series, so it checks them).

    ρ ∂u/∂t = ∂σ_xy/∂y + ρF, σ_xy = η_s ∂u/∂y + τ_xy, λ₁ ∂τ_xy/∂t = η_p ∂u/∂y − τ_xy (the xy
    component of Oldroyd-B in unidirectional flow), u = 0 at y = 0 and L, from rest. u at cell
    centres, τ_xy at faces (second order in space), explicit in time with the exact exponential
    update of τ over a step; Δt = 0.2 min(Δy²/ν_s, Δy/c_s, λ₁), c_s = √(η_p/(ρλ₁)).
    Returns u [m/s] at `y` (linear interpolation; `y` inside (0, L)) for each time in `t_out`
    (ascending), shape (len(t_out), len(y)).
    """
    y = np.atleast_1d(np.asarray(y, float))
    t_out = np.asarray(t_out, float)
    if np.any(t_out < 0) or np.any(np.diff(t_out) < 0):
        raise ValueError(f"t_out must be ascending and >= 0, got {t_out}")
    if not 0 <= beta <= 1:
        raise ValueError(f"beta must lie in [0, 1], got {beta}")
    eta_s, eta_p = beta * eta0, (1 - beta) * eta0
    if lam <= 0:
        eta_s, eta_p = eta0, 0.0
    dy = L / cells
    yc = (np.arange(cells) + 0.5) * dy
    u = np.zeros(cells)
    tau = np.zeros(cells + 1)
    limits = [dy * dy * rho / eta_s] if eta_s > 0 else []
    if lam > 0:
        limits.append(lam)
        if eta_p > 0:
            limits.append(dy / np.sqrt(eta_p / (rho * lam)))
    dt = 0.2 * min(limits)
    out = np.empty((len(t_out), y.size))
    t = 0.0
    for n, target in enumerate(t_out):
        while t < target - 1e-15 * max(target, 1.0):
            h = min(dt, target - t)
            ug = np.concatenate([[-u[0]], u, [-u[-1]]])  # u = 0 on the walls
            dudy = (ug[1:] - ug[:-1]) / dy
            if lam > 0:
                a = np.exp(-h / lam)
                tau = tau * a + eta_p * dudy * (1 - a)
            sig = eta_s * dudy + tau
            u = u + h * ((sig[1:] - sig[:-1]) / (rho * dy) + F)
            t += h
        ue = np.concatenate([[0.0], u, [0.0]])
        out[n] = np.interp(y, np.concatenate([[0.0], yc, [L]]), ue)
    return out


def newtonian_poiseuille(y, t, *, F, L, nu, terms=200):
    """Start-up Newtonian Poiseuille flow (Morris et al. 1997, eq. 22)."""
    y = np.asarray(y, float)
    u = F / (2 * nu) * y * (L - y)
    for n in range(terms):
        m = 2 * n + 1
        u = u - 4 * F * L * L / (nu * np.pi**3 * m**3) * np.sin(m * np.pi * y / L) * np.exp(
            -(m**2) * np.pi**2 * nu * t / L**2
        )
    return u


def simple_shear_txy(t, *, eta_p, lam, rate):
    """τ_xy(t) = η_p γ̇ (1 − e^{−t/λ₁}) of Oldroyd-B simple shear from rest (exact)."""
    return eta_p * rate * (1 - np.exp(-np.asarray(t) / lam))
