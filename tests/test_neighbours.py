"""The jax-md neighbour lists of `neighbours.neighbour_fns` against brute force: the
`OrderedSparse` list and the contiguity of the fluid–wall pairs that `equations.wall_window`
relies on, and the rows of the `Dense` list (the default) that `equations.dense_pairs` reads.

Reference: the exact pair set is computed by brute force (all pairs, minimum image in x where
periodic). The list is built for r_cut + skin (Verlet list with skin, Verlet 1967; jax-md's
`partition.neighbor_list`), so it must hold every pair within r_cut + skin at build time and
every pair within r_cut = 2h after moves smaller than skin/2.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import equations as eq
from vesph_jax.config import SolverConfig
from vesph_jax.neighbours import (
    did_overflow,
    jax_md_mirrored_fns,
    list_positions,
    neighbour_fns,
)

DX = 1e-3
NXF, NYF = 20, 10  # fluid block


def perturbed_scene(periodic: bool, seed: int = 0, fmt: str = "ordered_sparse"):
    """Fluid block on 3 wall rows, fluid positions perturbed by up to ±0.2 Δx."""
    rng = np.random.default_rng(seed)
    xs = (np.arange(NXF) + 0.5) * DX
    ys = (np.arange(NYF) + 0.5) * DX
    fx, fy = (a.ravel() for a in np.meshgrid(xs, ys))
    fx = fx + rng.uniform(-0.2, 0.2, fx.size) * DX
    fy = fy + rng.uniform(-0.2, 0.2, fy.size) * DX
    if periodic:
        wxs = xs  # the wall spans exactly one period
        fx = np.mod(fx, NXF * DX)
        box, origin = (NXF * DX, 30 * DX), (0.0, -10 * DX)
    else:
        wxs = (np.arange(-3, NXF + 3) + 0.5) * DX
        box, origin = (40 * DX, 30 * DX), (-10 * DX, -10 * DX)
    wys = -(np.arange(3) + 0.5) * DX
    wx, wy = (a.ravel() for a in np.meshgrid(wxs, wys))
    x = np.concatenate([fx, wx])
    y = np.concatenate([fy, wy])
    cfg = SolverConfig(
        dx=DX,
        n_fluid=fx.size,
        n_wall=wx.size,
        box=box,
        origin=origin,
        periodic_x=periodic,
        neighbour_format=fmt,
    )
    return cfg, x, y


def brute_pairs(x, y, cfg: SolverConfig, rc: float) -> set:
    """All pairs (i < j) closer than rc, wall–wall pairs excluded."""
    dxm = x[:, None] - x[None, :]
    if cfg.periodic_x:
        lx = cfg.box[0]
        dxm = dxm - lx * np.round(dxm / lx)
    dym = y[:, None] - y[None, :]
    r = np.hypot(dxm, dym)
    n = x.size
    ii, jj = np.nonzero((r < rc) & (np.arange(n)[:, None] < np.arange(n)[None, :]))
    keep = ii < cfg.n_fluid  # i < j: a wall i means a wall j
    return set(zip(ii[keep].tolist(), jj[keep].tolist(), strict=True))


def pair_distances(x, y, cfg, pairs):
    pi = np.array([p[0] for p in pairs])
    pj = np.array([p[1] for p in pairs])
    ddx = x[pi] - x[pj]
    if cfg.periodic_x:
        ddx = ddx - cfg.box[0] * np.round(ddx / cfg.box[0])
    return np.hypot(ddx, y[pi] - y[pj])


def list_pairs(idx, n):
    idx = np.asarray(idx)
    v = idx[0] < n
    assert np.all(idx[1][v] < n), "half-padded pair"
    pairs = list(zip(idx[0][v].tolist(), idx[1][v].tolist(), strict=True))
    assert len(pairs) == len(set(pairs)), "duplicate pairs in the list"
    return set(pairs)


@pytest.fixture(scope="module", params=[False, True], ids=["bounded", "periodic_x"])
def scene(request):
    cfg, x, y = perturbed_scene(request.param)
    n = x.size
    fns = neighbour_fns(cfg, n)
    nbrs = fns.allocate(list_positions(jnp.asarray(x), jnp.asarray(y), cfg))
    return cfg, x, y, fns, nbrs


def test_pairs_equal_brute_force(scene):
    cfg, x, y, fns, nbrs = scene
    n = x.size
    assert not bool(did_overflow(nbrs))
    got = list_pairs(nbrs.idx, n)
    nf = cfg.n_fluid
    for i, j in got:
        assert i < j, (i, j)
        assert i < nf, f"pair ({i}, {j}) has a wall first index"
    # within the kernel support the list is exactly the brute-force set
    r = pair_distances(x, y, cfg, sorted(got))
    within = {p for p, rr in zip(sorted(got), r, strict=True) if rr < cfg.r_cut}
    want = brute_pairs(x, y, cfg, cfg.r_cut)
    assert within == want, (len(within - want), len(want - within))
    # the list is a Verlet list for r_cut + skin: every pair within it, none beyond it
    # (a 1e-9 Δx band around the cutoff is ignored: float32 box, float64 positions)
    rs = cfg.r_cut + cfg.skin * cfg.dx
    inner = brute_pairs(x, y, cfg, rs - 1e-9 * DX)
    outer = brute_pairs(x, y, cfg, rs + 1e-9 * DX)
    assert inner <= got <= outer, (len(inner - got), len(got - outer))
    # sanity of the scene: both kinds of pairs are present
    assert any(j >= nf for _, j in want) and any(j < nf for _, j in want)


def test_periodic_pairs_across_boundary(scene):
    cfg, x, y, fns, nbrs = scene
    got = list_pairs(nbrs.idx, x.size)
    across = [(i, j) for i, j in got if abs(x[i] - x[j]) > 0.5 * cfg.box[0]]
    if cfg.periodic_x:
        # a row of ~NYF fluid particles on each side, 3 columns deep: many pairs wrap
        want = {
            p
            for p in brute_pairs(x, y, cfg, cfg.r_cut)
            if abs(x[p[0]] - x[p[1]]) > 0.5 * cfg.box[0]
        }
        assert len(want) > 3 * NYF
        assert want <= set(across)
        # fluid–wall pairs across the boundary too
        assert any(j >= cfg.n_fluid for _, j in want)
    else:
        assert not across


def test_pairs_within_support_after_small_moves(scene):
    # moves below skin/2 keep the list (no rebuild) and it still holds every pair within 2h
    cfg, x, y, fns, nbrs = scene
    rng = np.random.default_rng(1)
    nf = cfg.n_fluid
    step = 0.24 * cfg.skin * cfg.dx  # |δ| ≤ √2 · 0.24 · skin Δx < skin/2 · Δx
    x2 = x.copy()
    y2 = y.copy()
    x2[:nf] += rng.uniform(-1, 1, nf) * step
    y2[:nf] += rng.uniform(-1, 1, nf) * step
    if cfg.periodic_x:
        x2 = np.mod(x2, cfg.box[0])
    nb2 = nbrs.update(list_positions(jnp.asarray(x2), jnp.asarray(y2), cfg))
    assert np.array_equal(np.asarray(nb2.reference_position), np.asarray(nbrs.reference_position))
    got = list_pairs(nb2.idx, x.size)
    assert brute_pairs(x2, y2, cfg, cfg.r_cut) <= got
    # and pair_geometry marks exactly these pairs valid
    pr = eq.pair_geometry(jnp.asarray(x2), jnp.asarray(y2), nb2.idx, cfg)
    idx = np.asarray(nb2.idx)
    valid = np.asarray(pr.valid)
    vset = set(zip(idx[0][valid].tolist(), idx[1][valid].tolist(), strict=True))
    assert vset == brute_pairs(x2, y2, cfg, cfg.r_cut)


def test_wall_pairs_contiguous_and_windowed(scene):
    cfg, x, y, fns, nbrs = scene
    n = x.size
    nf = cfg.n_fluid
    idx = np.asarray(nbrs.idx)
    real = idx[0] < n
    is_wall = real & (idx[1] >= nf)
    pos = np.nonzero(is_wall)[0]
    n_wall_pairs = pos.size
    assert n_wall_pairs > 0
    # one contiguous run of fluid–wall pairs
    assert pos[-1] - pos[0] + 1 == n_wall_pairs
    # every real pair before the run is fluid–fluid, all padding comes after the real pairs
    assert np.all(real[: pos[0]]) and np.all(idx[1][: pos[0]] < nf)
    assert not np.any(real[pos[-1] + 1 :])
    want = set(zip(idx[0][is_wall].tolist(), idx[1][is_wall].tolist(), strict=True))

    cap = cfg.wall_pair_capacity
    assert cap >= n_wall_pairs  # the default capacity fits the undisturbed scene
    win, ok = jax.jit(eq.wall_window, static_argnums=(1, 2, 3))(nbrs.idx, cfg, n, cap)
    win = np.asarray(win)
    assert win.shape == (2, cap)
    assert bool(ok)
    w_real = win[0] < n
    assert np.all(win[1][~w_real] == n) and np.all(win[0][~w_real] == n)
    got = list(zip(win[0][w_real].tolist(), win[1][w_real].tolist(), strict=True))
    assert len(got) == len(set(got)) and set(got) == want

    # exactly fitting capacity is ok, one less is not
    _, ok_exact = eq.wall_window(nbrs.idx, cfg, n, n_wall_pairs)
    _, ok_small = eq.wall_window(nbrs.idx, cfg, n, n_wall_pairs - 1)
    assert bool(ok_exact)
    assert not bool(ok_small)


def test_wall_window_detects_non_contiguous_run(scene):
    # a fluid–fluid pair moved into the middle of the wall run breaks contiguity: ok must be False
    cfg, x, y, fns, nbrs = scene
    n = x.size
    nf = cfg.n_fluid
    idx = np.asarray(nbrs.idx).copy()
    real = idx[0] < n
    pos = np.nonzero(real & (idx[1] >= nf))[0]
    mid = pos[pos.size // 2]
    first_ff = 0
    assert idx[1][first_ff] < nf
    col = idx[:, first_ff].copy()
    idx = np.delete(idx, first_ff, axis=1)
    idx = np.insert(idx, mid, col, axis=1)
    _, ok = eq.wall_window(jnp.asarray(idx), cfg, n, cfg.wall_pair_capacity)
    assert not bool(ok)


def test_overflow_is_reported():
    # a list allocated for the undisturbed scene overflows when the fluid is compressed
    cfg, x, y = perturbed_scene(False)
    n = x.size
    nf = cfg.n_fluid
    cfg = dataclasses.replace(cfg, capacity_multiplier=1.0)
    fns = neighbour_fns(cfg, n)
    nbrs = fns.allocate(list_positions(jnp.asarray(x), jnp.asarray(y), cfg))
    assert not bool(did_overflow(nbrs))
    y2 = y.copy()
    y2[:nf] *= 0.5  # squash the block: more pairs than the capacity
    nb2 = nbrs.update(list_positions(jnp.asarray(x), jnp.asarray(y2), cfg))
    assert bool(did_overflow(nb2))


@pytest.mark.parametrize("periodic", [False, True], ids=["bounded", "periodic_x"])
def test_dense_rows_equal_brute_force(periodic):
    """Each fluid row of the `Dense` list holds exactly the particles within r_cut + skin of it
    (both directions of every brute-force pair), each wall row only its fluid neighbours, and
    `dense_pairs`/`dense_wall_pairs` mark valid exactly the pairs within r_cut."""
    cfg, x, y = perturbed_scene(periodic, seed=3, fmt="dense")
    n = x.size
    nf = cfg.n_fluid
    nbrs = neighbour_fns(cfg, n).allocate(list_positions(jnp.asarray(x), jnp.asarray(y), cfg))
    assert not bool(did_overflow(nbrs))
    idx = np.asarray(nbrs.idx)
    assert idx.shape[0] == n
    ref = brute_pairs(x, y, cfg, cfg.r_cut + cfg.skin * cfg.dx)
    rows = {p: set() for p in range(n)}
    for a, b in ref:
        rows[a].add(b)
        rows[b].add(a)
    for p in range(n):
        got = idx[p][idx[p] < n].tolist()
        assert len(got) == len(set(got)), f"row {p} has duplicates"
        assert set(got) == rows[p], f"row {p}"
        if p >= nf:
            assert all(q < nf for q in got), f"wall row {p} holds a wall particle"
            # compacted: the fluid neighbours fill the first slots (dense_wall_pairs reads those)
            assert np.all(idx[p][: len(got)] < n), f"wall row {p} is not compacted"
    near = brute_pairs(x, y, cfg, cfg.r_cut)
    xs, ys = jnp.asarray(x), jnp.asarray(y)
    pr = eq.dense_pairs(xs, ys, nbrs.idx, cfg)
    vi, vj = np.nonzero(np.asarray(pr.valid))
    got = {(int(a), int(np.asarray(pr.j)[a, k])) for a, k in zip(vi, vj, strict=True)}
    want = {(a, b) for a, b in near} | {(b, a) for a, b in near if b < nf}
    assert got == want
    wp, ok = eq.dense_wall_pairs(xs, ys, nbrs.idx, cfg)
    assert bool(ok)
    wi, wk = np.nonzero(np.asarray(wp.valid))
    got_w = {(int(np.asarray(wp.i)[a, k]), nf + int(a)) for a, k in zip(wi, wk, strict=True)}
    assert got_w == {(a, b) for a, b in near if b >= nf}


def test_dense_wall_rows_too_few_slots_detected():
    """A wall row with more fluid neighbours than `wall_row_slots` is reported, not truncated."""
    cfg, x, y = perturbed_scene(False, seed=3, fmt="dense")
    small = dataclasses.replace(cfg, wall_pairs_per_particle=1.0)  # 8 slots < 15 neighbours
    nbrs = neighbour_fns(small, x.size).allocate(
        list_positions(jnp.asarray(x), jnp.asarray(y), small)
    )
    _, ok = eq.dense_wall_pairs(jnp.asarray(x), jnp.asarray(y), nbrs.idx, small)
    assert not bool(ok)


@pytest.mark.parametrize(
    "cell_list, dtype",
    [(True, jnp.float64), (True, jnp.float32), (False, jnp.float64)],
    ids=["cell_list", "cell_list_float32", "no_cell_list"],
)
def test_real_rows_equal_jax_md_rows(cell_list, dtype):
    """The mirrored scene's list holds jax-md's rows of the N real particles, entry for entry
    (same pairs, same order), at allocation (also with extra capacity) and after rebuilds; it
    rebuilds exactly when jax-md does (moves just under and just over skin/2), and its error
    flags (neighbour overflow, cell-list overflow, carried over later rebuilds) are jax-md's;
    with and without a cell list (a box under 3 cutoffs), in float64 and float32."""
    from vesph_jax.scenes.drop import DropImpact

    # a box under 3 cutoffs wide (a wall of 2 Δx): jax-md lists it without a cell list, every
    # point a candidate (the drop sticks out of this box, which only the solver would refuse)
    whw = 1.2 if cell_list else 0.06
    sc = DropImpact(dx=1e-3, wall_half_width=whw, height=0.5 + 1.2e-3 / 0.02, top=2.0)
    cfg, st = sc.build(dtype, mirror_x=True)
    n = st.n
    fluid = np.arange(n) < cfg.n_fluid
    rng = np.random.default_rng(4)
    x0 = np.asarray(st.x) + rng.uniform(-0.3, 0.3, n) * cfg.dx * fluid
    y0 = np.asarray(st.y) + rng.uniform(-0.3, 0.3, n) * cfg.dx * fluid

    def at(x, y):
        return list_positions(jnp.asarray(x, dtype), jnp.asarray(y, dtype), cfg)

    def same(a, b):
        np.testing.assert_array_equal(np.asarray(a.idx), np.asarray(b.idx[:n]))
        np.testing.assert_array_equal(
            np.asarray(a.reference_position), np.asarray(b.reference_position)
        )
        assert int(a.error.code) == int(b.error.code)

    ours_fns, ref_fns = neighbour_fns(cfg, n), jax_md_mirrored_fns(cfg, n)
    for extra in (0, 7):
        ours, ref = ours_fns.allocate(at(x0, y0), extra), ref_fns.allocate(at(x0, y0), extra)
        assert ours.idx.shape == (n, ref.idx.shape[1])
        assert ours.cell_list_capacity == ref.cell_list_capacity
        assert (ours.cell_list_capacity is None) == (not cell_list)
        same(ours, ref)
    assert not bool(did_overflow(ours))
    upd = jax.jit(lambda nb, p: nb.update(p))
    # move the fluid by up to 0.4 Δx (> skin/2): both rebuild, with their allocated capacity
    x1 = x0 + rng.uniform(-0.4, 0.4, n) * cfg.dx * fluid
    y1 = y0 + rng.uniform(-0.4, 0.4, n) * cfg.dx * fluid
    ours, ref = upd(ours, at(x1, y1)), upd(ref, at(x1, y1))
    same(ours, ref)
    # one particle moved just under, then just over skin/2: rebuilt only the second time
    for frac, rebuilt in ((0.999, False), (1.001, True)):
        x2 = x1.copy()
        x2[5] += frac * 0.5 * cfg.skin * cfg.dx
        o2, r2 = upd(ours, at(x2, y1)), upd(ref, at(x2, y1))
        same(o2, r2)
        assert bool(jnp.any(o2.reference_position != ours.reference_position)) == rebuilt
    # squash the fluid towards the wall: more neighbours than the capacity; the flag stays set
    # after a rebuild back at the start positions
    yq = np.where(fluid, 0.5 * (y0 - y0.min()) + y0.min(), y0)
    ours, ref = upd(ours, at(x0, yq)), upd(ref, at(x0, yq))
    same(ours, ref)
    assert bool(did_overflow(ours))
    ours, ref = upd(ours, at(x0, y0)), upd(ref, at(x0, y0))
    same(ours, ref)
    assert bool(did_overflow(ours))
