"""The two layouts of the pair passes give the same rates.

`SolverConfig.neighbour_format = "dense"` (jax-md `Dense` rows, pair sums as row sums, each pair
computed from both ends) and `"ordered_sparse"` (each pair once, sums by scatter, fluid–wall pairs
from a window) are two independent implementations of the same sums (`equations`). On a drop
that is spreading on the wall (surface flags, polymer stress, wall pairs all active), every rate
of `integrator.evaluate` on the fluid particles must agree to round-off in float64, and a short
run must follow the same trajectory.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import integrator as it
from vesph_jax.drop_run import DROP_SOLVER_DEFAULTS
from vesph_jax.scenes.drop import DropImpact

DX = 1e-3


@pytest.fixture(scope="module")
def spreading():
    """A coarse drop 60 steps after touching the wall (float64), and its configuration."""
    scene = DropImpact(dx=DX, height=0.5 + DX / 0.02)
    # the whole drop: the sparse layout has no mirror images
    cfg, st = scene.build(jnp.float64, **{**DROP_SOLVER_DEFAULTS, "mirror_x": False})
    prm = scene.params(jnp.float64)
    fluid = jnp.arange(st.n) < cfg.n_fluid
    v = DropImpact(dx=DX).impact_speed
    st = dataclasses.replace(st, vy=jnp.where(fluid, -v, 0.0))
    dt = jnp.asarray(0.25 * cfg.h / (prm.c + v), jnp.float64)
    return scene, cfg, st, prm, dt


def _run(cfg, st, prm, dt, steps):
    sim = it.Simulator(cfg, st.n)
    nbrs = sim.allocate(st, extra_capacity=8)

    @jax.jit
    def go(s, nb):
        s = it.initialise(s, nb, prm, cfg)

        def body(_, c):
            s, nb = c
            s, nb, _, _ = it.step(s, nb, prm, cfg, dt)
            return s, nb

        return jax.lax.fori_loop(0, steps, body, (s, nb))

    s, nb = go(st, nbrs)
    assert not bool(nb.did_buffer_overflow)
    return s, nb


def test_rates_agree(spreading):
    _, cfg, st, prm, dt = spreading
    sparse = dataclasses.replace(cfg, neighbour_format="ordered_sparse")
    dense = dataclasses.replace(cfg, neighbour_format="dense")
    st, _ = _run(sparse, st, prm, dt, 60)
    nf = cfg.n_fluid
    out = {}
    for c in (sparse, dense):
        nb = it.Simulator(c, st.n).allocate(st)
        r = jax.jit(lambda s, i, c=c: it.evaluate(s, i, prm, c, dt))(st, nb.idx)
        assert bool(r.window_ok)
        out[c.neighbour_format] = r
    a, b = out["ordered_sparse"], out["dense"]
    assert int(np.sum(np.asarray(a.surface))) > 10  # the detection is exercised
    assert float(jnp.max(jnp.abs(st.txx))) > 0  # and the polymer stress
    fields = {
        "drho": (a.p1.drho, b.p1.drho),
        "kxx": (a.p1.kxx, b.p1.kxx),
        "kyx": (a.p1.kyx, b.p1.kyx),
        "rho_star": (a.p1.rho_star, b.p1.rho_star),
        "gcx": (a.p1.gcx, b.p1.gcx),
        "scy": (a.p1.scy, b.p1.scy),
        "lxy": (a.p1.lxy, b.p1.lxy),
        "ax": (a.p2.ax, b.p2.ax),
        "ay": (a.p2.ay, b.p2.ay),
        "grho_y": (a.p2.grho_y, b.p2.grho_y),
        "dtxy_dx": (a.p2.gt[2], b.p2.gt[2]),
        "wall p": (a.mg.p[nf:], b.mg.p[nf:]),
        "ghost vx": (a.mg.vx[nf:], b.mg.vx[nf:]),
        "wall txx": (a.mg.txx[nf:], b.mg.txx[nf:]),
    }
    for name, (u, v) in fields.items():
        u, v = np.asarray(u), np.asarray(v)
        if u.shape[0] == st.n:
            u, v = u[:nf], v[:nf]
        scale = np.max(np.abs(u)) + 1e-300
        assert np.max(np.abs(u - v)) <= 1e-10 * scale, name
    np.testing.assert_array_equal(np.asarray(a.surface[:nf]), np.asarray(b.surface[:nf]))
    np.testing.assert_array_equal(np.asarray(a.p2.band[:nf]), np.asarray(b.p2.band[:nf]))
    assert float(a.p1.min_pair) == pytest.approx(float(b.p1.min_pair), rel=1e-14)


def test_trajectories_agree(spreading):
    _, cfg, st, prm, dt = spreading
    ends = [
        _run(dataclasses.replace(cfg, neighbour_format=f), st, prm, dt, 100)[0]
        for f in ("ordered_sparse", "dense")
    ]
    nf = cfg.n_fluid
    for name in ("x", "y", "vx", "vy", "rho", "txx"):
        u = np.asarray(getattr(ends[0], name))[:nf]
        v = np.asarray(getattr(ends[1], name))[:nf]
        spread = np.max(np.abs(u)) + 1e-300
        assert np.max(np.abs(u - v)) <= 1e-8 * spread, name
