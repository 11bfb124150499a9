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


def _evaluate(cfg, st, prm, dt):
    nb = it.Simulator(cfg, st.n).allocate(st)
    return jax.jit(lambda s, i, c=cfg: it.evaluate(s, i, prm, c, dt))(st, nb.idx), nb


def _leaves_equal(a, b, rtol=1e-13):
    """Integer and boolean leaves exactly; float leaves to `rtol` of the leaf's largest value
    (the programs differ, so XLA may contract a product into an FMA in one and not the other:
    1-ulp differences were seen in float64 with the mirror images)."""
    for u, v in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        u, v = np.asarray(u), np.asarray(v)
        if not np.issubdtype(u.dtype, np.floating):
            np.testing.assert_array_equal(u, v)
            continue
        assert np.all(np.isfinite(u) == np.isfinite(v))
        scale = np.max(np.abs(u), initial=0.0) + 1e-300
        assert np.max(np.abs(u - v), initial=0.0) <= rtol * scale


@pytest.mark.parametrize("mirror", [False, True])
def test_wall_row_windows_change_no_result(spreading, mirror):
    """`SolverConfig.wall_row_window`: the wall passes read only the wall rows that hold a fluid
    neighbour. Every rate (wall rows included) and a 60-step trajectory equal those of the
    passes over every wall row to round-off (1e-13, 1e-10 of each field's largest value); a
    window too small for the reached rows falls back to every row. The rows read are summed in
    the same order and a row without a fluid neighbour has no sum either way, so only the
    compiler's contraction choices can differ."""
    scene, cfg, st, prm, dt = spreading
    if mirror:
        cfg, st = scene.build(jnp.float64, **DROP_SOLVER_DEFAULTS)
        fluid = jnp.arange(st.n) < cfg.n_fluid
        st = dataclasses.replace(st, vy=jnp.where(fluid, -scene.impact_speed, 0.0))
    full = dataclasses.replace(cfg, wall_row_window=0.0)
    assert full.wall_row_sizes == ()
    # 60 steps from first contact with either: the same trajectory (the window is read from
    # the first step on); the state reached is where the rates are compared
    ends = [_run(dataclasses.replace(cfg, wall_row_window=f), st, prm, dt, 60)[0] for f in (0, 0.5)]
    _leaves_equal(ends[0], ends[1], rtol=1e-10)
    st = ends[0]
    ref, nb = _evaluate(full, st, prm, dt)
    for frac, fits in ((0.5, True), (0.02, False)):
        c = dataclasses.replace(cfg, wall_row_window=frac)
        sizes = c.wall_row_sizes
        assert len(sizes) == 2 and sizes[-1] == int(np.ceil(frac * c.n_wall))
        branch = int(it.wall_branch(nb.idx, c, st.n))
        # the spreading drop reaches fewer than half of the wall rows and more than 2 %
        assert (branch < len(sizes)) == fits
        got, _ = _evaluate(c, st, prm, dt)
        _leaves_equal(ref, got)


def test_wall_row_window_is_one_switch_for_a_vmapped_batch(spreading):
    """Under `vmap` the window `branch` passed for the whole batch gives each member its
    single run's rates (and `batch_step` passes the widest window any member needs)."""
    _, cfg, st, prm, dt = spreading
    st, nb = _run(cfg, st, prm, dt, 60)
    ref, nb = _evaluate(cfg, st, prm, dt)
    branch = it.wall_branch(nb.idx, cfg, st.n)
    two = jax.tree.map(lambda a: jnp.stack([a, a]), (st, nb.idx))
    for b in (branch, jnp.asarray(len(cfg.wall_row_sizes), jnp.int32)):
        got = jax.jit(
            jax.vmap(lambda s, i, b=b: it.evaluate(s, i, prm, cfg, dt, b), in_axes=(0, 0))
        )(*two)
        _leaves_equal(ref, jax.tree.map(lambda a: a[1], got))


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_wall_row_window_range(bad):
    from vesph_jax.config import SolverConfig

    with pytest.raises(ValueError, match=r"wall_row_window must be in \[0, 1\]"):
        SolverConfig(dx=1e-3, n_fluid=1, box=(1.0, 1.0), wall_row_window=bad)
