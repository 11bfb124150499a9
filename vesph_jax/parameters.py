"""Physical parameters: a pytree of (traced) arrays.

Changing any value here never recompiles a rollout; every leaf can be `jax.vmap`-ed over or
differentiated. Dimensionless groups follow physics-spec §1 with drop diameter d₀ and impact speed V
as scales: Re = ρ₀ V d₀ / η₀, Wi = λ₁ V / d₀, β = η_s / η₀.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp


class FluidParams(eqx.Module):
    """Dimensional parameters of an Oldroyd-B fluid and its scene (SI units, scalars).

    Attributes:
        rho0: reference density ρ₀ [kg/m³].
        c: artificial sound speed [m/s] (equation of state p = c²(ρ − ρ₀)).
        eta0: total viscosity η₀ = η_s + η_p [Pa·s].
        beta: viscosity ratio β = η_s/η₀ [-], in [0, 1].
        lam: polymer relaxation time λ₁ [s], ≥ 0 (0 is the exact Newtonian limit).
        gx, gy: body force per unit mass [m/s²].
        shift_a: particle-shifting coefficient A [-] (Lind et al. 2012; the paper uses 5).
    """

    rho0: jnp.ndarray
    c: jnp.ndarray
    eta0: jnp.ndarray
    beta: jnp.ndarray
    lam: jnp.ndarray
    gx: jnp.ndarray
    gy: jnp.ndarray
    shift_a: jnp.ndarray

    @property
    def eta_s(self):
        """Solvent viscosity η_s = β η₀ [Pa·s]."""
        return self.beta * self.eta0

    @property
    def eta_p(self):
        """Polymer viscosity η_p = (1 − β) η₀ [Pa·s]."""
        return (1.0 - self.beta) * self.eta0


def fluid_params(
    *,
    rho0=1000.0,
    c=12.5,
    eta0=4.0,
    beta=0.1,
    lam=0.02,
    gx=0.0,
    gy=-9.81,
    shift_a=5.0,
    dtype=None,
) -> FluidParams:
    """Build `FluidParams` with every leaf a 0-d array of `dtype` (default: JAX's float)."""
    vals = dict(rho0=rho0, c=c, eta0=eta0, beta=beta, lam=lam, gx=gx, gy=gy, shift_a=shift_a)
    return FluidParams(**{k: jnp.asarray(v, dtype=dtype) for k, v in vals.items()})


def from_dimensionless(re, wi, beta, *, rho0, v_ref, d0, c, g, shift_a, dtype=None) -> FluidParams:
    """`FluidParams` from (Re, Wi, β) with ρ₀, V, d₀ fixed (Re varied through η₀, spec §1).

    η₀ = ρ₀ V d₀ / Re,  λ₁ = Wi d₀ / V.  Works on traced values (vmap/grad over re, wi, beta).
    """
    re = jnp.asarray(re, dtype=dtype)
    wi = jnp.asarray(wi, dtype=dtype)
    beta = jnp.asarray(beta, dtype=dtype)
    eta0 = rho0 * v_ref * d0 / re
    lam = wi * d0 / v_ref
    return FluidParams(
        rho0=jnp.asarray(rho0, dtype=eta0.dtype),
        c=jnp.asarray(c, dtype=eta0.dtype),
        eta0=eta0,
        beta=beta,
        lam=lam,
        gx=jnp.asarray(0.0, dtype=eta0.dtype),
        gy=jnp.asarray(-g, dtype=eta0.dtype),
        shift_a=jnp.asarray(shift_a, dtype=eta0.dtype),
    )
