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


def subprocess_env(**extra) -> dict:
    """`os.environ` for a test's child Python process, with the suite's persistent compilation
    cache, so that the child and this process share the programs both compile. (The child then
    need not start cold, unlike `vesph` run by a user, which sets no persistent cache: no test
    here measures or relies on a cold start. JAX leaves the forced host device count out of its
    cache key, so a child with two host devices may reuse single-device programs.)"""
    import os

    return dict(
        os.environ,
        JAX_COMPILATION_CACHE_DIR=str(REPO / ".jax_cache"),
        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.5",
        **extra,
    )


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


class _LayerCache:
    """Hydrostatic layers of spec §8 (Δx = 1 mm, H = 20 mm, c = 10 m/s, η = 1 Pa·s, λ₁ = 0),
    one compiled `Simulator` per set of `SolverConfig` options, shared across tests."""

    scene = PeriodicLayer(dx=1e-3, width=0.02, depth=0.02, c=10.0, eta=1.0)

    def __init__(self):
        self._cache = {}

    def __call__(self, **cfg_options):
        key = tuple(sorted(cfg_options.items()))
        if key not in self._cache:
            sc = self.scene
            cfg, st0 = sc.build(jnp.float64, **cfg_options)
            prm = sc.params(jnp.float64)
            v_bound = float(np.sqrt(sc.g * sc.depth))  # a-priori bound: the layer stays at rest
            dt, active, _ = timestep.stable_dt(
                h=cfg.h,
                rho0=sc.rho0,
                c=sc.c,
                eta0=sc.eta,
                beta=1.0,
                lam=0.0,
                g=sc.g,
                v_bound=v_bound,
            )
            self._cache[key] = dict(
                scene=sc,
                cfg=cfg,
                st0=st0,
                prm=prm,
                sim=Simulator(cfg, st0.n),
                dt=dt,
                active=active,
                v_bound=v_bound,
            )
        return self._cache[key]


@pytest.fixture(scope="session")
def layer_simulator():
    """Factory: `layer_simulator(**cfg_options)` → dict(scene, cfg, st0, prm, sim, dt, active,
    v_bound) for the spec §8 hydrostatic layer; compiled simulators are shared by the session."""
    return _LayerCache()


#: `vesph run` arguments of the tiny CLI run shared by the file-format tests (Δx = d₀/20, T ≤ 0.2).
TINY_RUN_ARGS = ["--dx", "1e-3", "--t-end", "0.2", "--set", "save_every=0.1", "--set", "c=20"]


@pytest.fixture(scope="session")
def tiny_run_file(tmp_path_factory):
    """Path of the HDF5 file of a tiny `vesph run` (written once per session)."""
    from vesph_jax.cli import main

    out = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    assert main(["run", *TINY_RUN_ARGS, "--quiet", "--out", str(out), "--no-png"]) == 0
    return out
