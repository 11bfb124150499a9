"""Analytic reference solutions (physics-spec §8).

* Start-up planar Poiseuille flow of an Oldroyd-B fluid between plates at y = 0 and y = L driven
  by a body force F from rest: Waters & King (1970), in the full-gap form of the spec.
* Its Newtonian limit (Morris et al. 1997).
* Homogeneous simple shear of an Oldroyd-B fluid from rest.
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
