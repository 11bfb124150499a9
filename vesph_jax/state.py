"""Particle state: a pytree of per-particle arrays (structure of arrays).

Fluid particles come first (indices 0 … n_fluid−1), wall particles after them. Wall particles never
move; their velocity, pressure and stress are extrapolated from the fluid at every evaluation
(Adami et al. 2012) and are not part of the state. The array index is the particle's stable id:
particles are never reordered.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp


class ParticleState(eqx.Module):
    """State of all particles; every field has shape (N,) with N = n_fluid + n_wall.

    Attributes:
        x, y: positions [m].
        vx, vy: velocities [m/s] (wall entries: 0, the wall's own velocity).
        rho: density [kg/m³] (advanced by the continuity equation).
        txx, txy, tyy: polymer extra stress τ_p [Pa].
        ax, ay: acceleration of the last rate evaluation [m/s²] (the opening kick of the
            kick-drift-kick step uses it).
        drho: dρ/dt of the last rate evaluation [kg/m³/s] (with `time_scheme="midpoint"` it
            predicts the density at the next step's midpoint, ρⁿ + ½Δt dρ/dt).
        surface: free-surface flag of the last evaluation (1.0 surface, 0.0 not) [-].
        t: time [s] (0-d).
        step: number of steps taken (0-d int).
        xc, yc, tc: compensation terms of x, y and t [m, m, s]: minus the rounding error left
            by the last update (Kahan summation, `integrator.compensated_add`). tc is used
            below float64; xc and yc only with `SolverConfig.compensated_positions`; zero and
            never updated otherwise (and always in float64).
    """

    x: jnp.ndarray
    y: jnp.ndarray
    vx: jnp.ndarray
    vy: jnp.ndarray
    rho: jnp.ndarray
    txx: jnp.ndarray
    txy: jnp.ndarray
    tyy: jnp.ndarray
    ax: jnp.ndarray
    ay: jnp.ndarray
    drho: jnp.ndarray
    surface: jnp.ndarray
    t: jnp.ndarray
    step: jnp.ndarray
    xc: jnp.ndarray
    yc: jnp.ndarray
    tc: jnp.ndarray

    @property
    def n(self) -> int:
        return self.x.shape[0]


def make_state(x, y, vx, vy, rho, *, dtype) -> ParticleState:
    """A state with zero polymer stress, zero acceleration and no surface flags."""
    x = jnp.asarray(x, dtype)
    z = jnp.zeros_like(x)
    return ParticleState(
        x=x,
        y=jnp.asarray(y, dtype),
        vx=jnp.asarray(vx, dtype),
        vy=jnp.asarray(vy, dtype),
        rho=jnp.asarray(rho, dtype),
        txx=z,
        txy=z,
        tyy=z,
        ax=z,
        ay=z,
        drho=z,
        surface=z,
        t=jnp.zeros((), dtype),
        step=jnp.zeros((), jnp.int32),
        xc=z,
        yc=z,
        tc=jnp.zeros((), dtype),
    )
