"""Free-surface detection (physics-spec §4: ρ* < 0.97 ρ₀ candidates, Marrone et al. 2010 normals
and scan test) through `integrator.evaluate` (pass 1 + surface normals + pass 2).

The test is the spec's own: on a lattice disc (d₀/Δx = 25, 50, 80) every particle that lacks one
of its 4 lattice neighbours is flagged and no particle that has all 8 is flagged. Particles with
all 4 but not all 8 (the staircase corners) may go either way. The detection algorithm is
Marrone, Colagrossi, Le Touzé & Graziani, J. Comput. Phys. 229 (2010) 3652.

A second check (spec §3): with wall particles taking part in the sums, fluid particles resting
on the wall are not surface particles, and the top row of a flat layer is.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import integrator
from vesph_jax.config import SolverConfig
from vesph_jax.neighbours import list_positions, neighbour_fns
from vesph_jax.parameters import fluid_params
from vesph_jax.scenes.drop import DropImpact, lattice_neighbours
from vesph_jax.scenes.layer import PeriodicLayer
from vesph_jax.state import make_state

D0 = 0.02


@functools.partial(jax.jit, static_argnums=3)
def _evaluate(st, idx, prm, cfg):
    return integrator.evaluate(st, idx, prm, cfg, jnp.zeros((), st.x.dtype))


def surface_flags(cfg, st, prm):
    nbrs = neighbour_fns(cfg, st.n).allocate(list_positions(st.x, st.y, cfg))
    assert not bool(nbrs.did_buffer_overflow)
    rates = _evaluate(st, nbrs.idx, prm, cfg)
    return np.asarray(rates.surface), rates


@pytest.mark.parametrize(
    "ratio, kernel", [(25, "cubic"), (50, "cubic"), (80, "cubic"), (50, "wendland_c2")]
)
def test_lattice_disc(ratio, kernel):
    dx = D0 / ratio
    scene = DropImpact(dx=dx, d0=D0)
    (fx, fy), _ = scene.lattice()  # fluid part only: no wall
    fy = fy - scene.height * D0  # centre the disc at the origin
    n = fx.size
    half = 0.5 * D0 + 6 * dx
    cfg = SolverConfig(
        dx=dx,
        n_fluid=n,
        n_wall=0,
        box=(2 * half, 2 * half),
        origin=(-half, -half),
        free_surface=True,
        shifting=False,
        kernel=kernel,
    )
    z = np.zeros(n)
    st = make_state(fx, fy, z, z, np.full(n, 1000.0), dtype=jnp.float64)
    prm = fluid_params(rho0=1000.0, dtype=jnp.float64)
    surf, rates = surface_flags(cfg, st, prm)

    ii = np.round(fx / dx - 0.5).astype(int)
    jj = np.round(fy / dx - 0.5).astype(int)
    assert np.allclose((ii + 0.5) * dx, fx) and np.allclose((jj + 0.5) * dx, fy)
    has4, has8 = lattice_neighbours(fx, fy, dx)
    missed = np.nonzero(~has4 & (surf == 0))[0]
    false = np.nonzero(has8 & (surf != 0))[0]
    assert missed.size == 0, f"{missed.size} of {(~has4).sum()} boundary particles not flagged"
    assert false.size == 0, f"{false.size} interior particles flagged"
    # the outward normals of the flagged particles point away from the centre
    nx, ny = np.asarray(rates.nrm.nx), np.asarray(rates.nrm.ny)
    s = surf != 0
    radial = (nx[s] * fx[s] + ny[s] * fy[s]) / np.hypot(fx[s], fy[s])
    assert np.all(radial > 0.5), radial.min()


def test_layer_on_wall():
    # a flat periodic layer on a 3-layer wall (8 rows of fluid): only the top row is free surface
    scene = PeriodicLayer(dx=1e-3, width=0.016, depth=0.008)
    cfg, st = scene.build(jnp.float64, free_surface=True, shifting=False)
    prm = scene.params(jnp.float64)
    surf, _ = surface_flags(cfg, st, prm)
    nf = cfg.n_fluid
    y = np.asarray(st.y)[:nf]
    top = y > scene.depth - scene.dx
    assert np.all(surf[:nf][top] != 0), "top row not flagged"
    assert np.all(surf[:nf][~top] == 0), f"{int(np.sum(surf[:nf][~top] != 0))} flagged below"
    assert np.all(surf[nf:] == 0)  # wall particles are never surface particles
