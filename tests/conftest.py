"""Shared test set-up: float64, JAX's persistent compilation cache, session-scoped fixtures.

Everything here runs at import time of the test session, before any test module builds arrays,
so the whole suite runs in float64 unless a test says otherwise.
"""

from __future__ import annotations

import pathlib

import jax

REPO = pathlib.Path(__file__).resolve().parents[1]

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", str(REPO / ".jax_cache"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from vesph_jax import timestep  # noqa: E402
from vesph_jax.integrator import Simulator  # noqa: E402
from vesph_jax.scenes.layer import PeriodicLayer  # noqa: E402


def square_lattice(n, dx):
    """Cell-centred n × n square lattice of spacing dx: (x, y) numpy arrays, row-major in y."""
    s = (np.arange(n) + 0.5) * dx
    gx, gy = np.meshgrid(s, s, indexing="xy")
    return gx.ravel(), gy.ravel()


@pytest.fixture(scope="session")
def hydrostatic_layer():
    """The spec §8 hydrostatic layer (dx = 1 mm, H = 20 mm, c = 10 m/s): scene, config, initial
    state, parameters, a compiled `Simulator` and the stable Δt (shared by every test using it)."""
    scene = PeriodicLayer(dx=1e-3, width=0.02, depth=0.02, c=10.0, eta=1.0)
    cfg, st0 = scene.build(jnp.float64)
    prm = scene.params(jnp.float64)
    sim = Simulator(cfg, st0.n)
    dt, active, _ = timestep.stable_dt(
        h=cfg.h, rho0=scene.rho0, c=scene.c, eta0=scene.eta, beta=1.0, lam=0.0,
        g=scene.g, v_bound=0.1,
    )
    return dict(scene=scene, cfg=cfg, st0=st0, prm=prm, sim=sim, dt=dt, active=active)
