"""The time step from the scene's own stability limits (physics-spec §5).

Coefficients from Morris et al. (1997) and Adami et al. (2012):

* acoustic   0.25 h / (c + |v|max)
* viscous    0.125 h² ρ₀ / μ, μ the viscosity of the Laplacian term (η_s, or η₀ at λ₁ = 0)
* polymer    max(0.25 h √(ρ₀ λ₁ / η_p), 0.125 h² ρ₀ / η₀) (elastic wave, never tighter than a
             viscous treatment of the polymer)
* body force 0.25 √(h / |g|)
* relaxation 0.1 λ₁ is not needed: the relaxation is integrated exactly (exponential Euler).
* pair repulsion 1/ω, ω² = 4ε c²/(Δx r₀): the separation of an isolated close pair (both
             particles move) oscillates at ω, so ωΔt = 1 is half the leap-frog bound ωΔt < 2
             (a line of three close particles has a mode at √3/√2 of it); only where
             `SolverConfig.pair_repulsion` is on, and only in the drop's `choose_dt`.

Δt is computed on the host from concrete parameters and an a-priori velocity bound |v|max (the run
checks the bound and records a warning when it is exceeded).
"""

from __future__ import annotations

import math

import numpy as np


def stability_limits(
    *, h, rho0, c, eta0, beta, lam, g, v_bound, repulsion=(0.0, 0.0, 0.0)
) -> dict[str, float]:
    """The individual limits [s]; `inf` where a mechanism is absent. `repulsion` is
    (ε, r₀ [m], Δx [m]) of `SolverConfig.pair_repulsion` (ε = 0: off)."""
    eta_s = beta * eta0
    eta_p = (1.0 - beta) * eta0
    lim = {"acoustic": 0.25 * h / (c + v_bound)}
    mu = eta0 if lam <= 0 else eta_s
    lim["viscous"] = 0.125 * h * h * rho0 / mu if mu > 0 else math.inf
    if lam > 0 and eta_p > 0:
        lim["polymer"] = max(0.25 * h * math.sqrt(rho0 * lam / eta_p), 0.125 * h * h * rho0 / eta0)
    else:
        lim["polymer"] = math.inf
    g = abs(g)
    lim["body_force"] = 0.25 * math.sqrt(h / g) if g > 0 else math.inf
    eps, r0, dx = repulsion
    if eps > 0:
        lim["pair_repulsion"] = 1.0 / math.sqrt(4.0 * eps * c * c / (dx * r0))
    return lim


def stable_dt(**kw) -> tuple[float, str, dict[str, float]]:
    """(Δt, name of the active limit, all limits)."""
    lim = stability_limits(**kw)
    active = min(lim, key=lim.get)
    return lim[active], active, lim


def batch_dt(param_sets: list[dict]) -> tuple[float, str, dict[str, float]]:
    """The smallest Δt over a batch of parameter sets (spec §5: one Δt per batch)."""
    best = None
    for kw in param_sets:
        res = stable_dt(**kw)
        if best is None or res[0] < best[0]:
            best = res
    return best


def steps_per_interval(interval: float, dt_max: float) -> tuple[int, float]:
    """Whole steps per save interval and the Δt ≤ dt_max that lands exactly on the save grid."""
    n = max(1, int(np.ceil(interval / dt_max * (1.0 - 1e-12))))
    return n, interval / n
