"""jax-md neighbour lists for the SPH pair passes.

Lists are jax-md `Dense` ((N, K): each particle's neighbours, so each pair twice) or
`OrderedSparse` (each pair once, i < j), as `SolverConfig.neighbour_format` says, with a skin: built for r_cut + skin and rebuilt
inside the jitted step only when a particle has moved skin/2 since the last build (jax-md's
`update`). Wall–wall pairs are masked out: they carry no physics, and with fluid particles first
in the sparse format this makes i the fluid particle of every pair, and in the dense one the
wall rows hold only fluid neighbours (see `equations`). With mirror images (`mirror_x`) the
`Dense` list is built over the 2N points (particles, then images) but holds only the N rows of
the real particles, the rows the pair passes read (`_real_rows_fns`: jax-md's cell list and
`NeighborList`, jax-md's rows entry for entry). Overflow is never silent: the list's
error flag is carried out of every chunk and the driver reallocates and redoes the chunk
(`integrator.simulate`), or raises inside traced rollouts.

`jax_md` is imported lazily (it costs seconds to import).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from .config import SolverConfig


def neighbour_fns(cfg: SolverConfig, n: int):
    """jax-md `NeighborListFns` for this configuration and particle count."""
    if cfg.mirror_x:
        return _real_rows_fns(cfg, n)
    return _jax_md_fns(cfg, n, n)


def _jax_md_fns(cfg: SolverConfig, n: int, n_points: int):
    """jax-md's own list over `n_points` points (the N particles, then with mirror images their
    N images: point k is particle k mod N), one row per point, wall–wall pairs masked."""
    from jax_md import partition, space

    box = jnp.asarray(cfg.box, dtype=jnp.float32)
    # the box only partitions the cells: without periodic x, free-space distances give the
    # physical pairs (a periodic metric could only add pairs across the box's edges, which the
    # pair passes mask with their own free-space r; the drop's box leaves 4Δx margins, more
    # than r_cut + skin), and skip the wrap of every candidate distance (a rebuild of the half
    # drop at Δx = 4e-4 m: 11.2 → 5.9 ms, benchmarks/results/README.md "Session 7")
    displacement, _ = space.periodic(box) if cfg.periodic_x else space.free()
    nf = cfg.n_fluid

    def mask_wall_pairs(idx):
        row = jnp.arange(n_points)[:, None]
        wall_wall = (row % n >= nf) & (idx % n >= nf) & (idx < n_points)
        # int32 as jax-md's own buffers: without a cell list (small boxes) its candidates are
        # int64 under x64, which its pruning scatters into int32 (a FutureWarning, later an error)
        return jnp.where(wall_wall, n_points, idx).astype(jnp.int32)

    return partition.neighbor_list(
        displacement,
        box,
        r_cutoff=cfg.r_cut,
        dr_threshold=cfg.skin * cfg.dx,
        capacity_multiplier=cfg.capacity_multiplier,
        custom_mask_function=mask_wall_pairs,
        format=partition.Dense if cfg.neighbour_format == "dense" else partition.OrderedSparse,
    )


def _real_rows_fns(cfg: SolverConfig, n: int):
    """`NeighborListFns` of a `Dense` list over the 2N points of a mirrored scene (the N
    particles, then their mirror images) that holds only the N rows of the real particles.

    The pair passes read only those rows (`equations.dense_pairs`, `dense_wall_pairs`); jax-md's
    own list would also build the N rows of the images, which is half its rebuild. The rows are
    those of jax-md's list, in its order (its cell list, the same 3 × 3 candidate cells in the
    same order, the same cutoff r_cut + skin, the same compaction), so the pairs and their
    summation order are unchanged (`tests/test_neighbours.py::test_real_rows_equal_jax_md_rows`).
    The list is jax-md's `NeighborList`: overflow flags (neighbour and cell buffers), skin check,
    `update` and capacity behave as jax-md's. A rebuild of the half drop at Δx = 4e-4 m on its
    spreading state: 2.33 → 1.48 ms, medians of 30 interleaved rounds
    (`benchmarks/rebuild_cost.py --tag s17`, `benchmarks/results/rebuild_cost_s17.json`).
    """
    import jax
    from jax_md import partition

    m, nf = 2 * n, cfg.n_fluid
    box = jnp.asarray(cfg.box, dtype=jnp.float32)
    cutoff = cfg.r_cut + cfg.skin * cfg.dx
    # jax-md's skin threshold, (dr_threshold / 2)² in float32: the same rebuild decisions
    threshold_sq = (cfg.skin * cfg.dx / jnp.float32(2)) ** 2
    mult = cfg.capacity_multiplier
    # jax-md builds a cell list only when a cell of side r_cut + skin is under a third of the box
    cells = partition.cell_list(box, cutoff, mult) if all(cutoff < b / 3 for b in cfg.box) else None
    # jax-md's 3 × 3 neighbouring cells, x offset slowest (`partition._neighboring_cells_arr`)
    shifts = jnp.stack(jnp.meshgrid(jnp.arange(3) - 1, jnp.arange(3) - 1, indexing="ij"), -1)
    shifts = shifts.reshape(-1, 2).astype(jnp.int32)

    def candidates(pos, cl):
        """(ids, mask, count): candidate ids of the N rows (N, C), those within the cutoff
        that are not the particle itself nor a wall–wall pair, and their running count."""
        if cl is None:
            ids = jnp.broadcast_to(jnp.arange(m, dtype=jnp.int32)[None, :], (n, m))
        else:
            cap = cl.cell_capacity
            gy, gx = cl.id_buffer.shape[:2]
            cell = jnp.mod(cl.particle_cell_id[:n, None, :] + shifts[None], jnp.array([gx, gy]))
            flat = (cell[..., 0] + gx * cell[..., 1]).reshape(-1)
            ids = cl.id_buffer.reshape(-1, cap)[flat].reshape(n, 9 * cap).astype(jnp.int32)
        d = pos[:n, None, :] - jnp.take(pos, ids, axis=0, mode="clip")
        row = jnp.arange(n, dtype=jnp.int32)[:, None]
        wall = (row >= nf) & (ids % n >= nf)
        ok = (jnp.sum(d * d, axis=-1) < cutoff**2) & (ids < m) & (ids != row) & ~wall
        return ids, ok, jnp.cumsum(ok, axis=1, dtype=jnp.int32)

    def compact(ids, ok, count, k):
        """The first k candidates of each row that pass, padded with m (jax-md's layout)."""
        row = jnp.arange(n)[:, None]
        col = jnp.where(ok, count - 1, k)
        return jnp.full((n, k), m, jnp.int32).at[row, col].set(ids, mode="drop")

    # the allocation runs outside jit: compiled, its candidates and compaction are one program
    # each (per capacity) instead of one per operation
    candidates_jit = jax.jit(candidates)
    compact_jit = jax.jit(compact, static_argnums=3)

    def list_fn(pos, nbrs=None, extra_capacity: int = 0):
        if pos.shape[0] != m:
            raise ValueError(f"mirrored list: expected {m} points (N and images), got {pos.shape}")
        if nbrs is None:
            cl = None if cells is None else cells.allocate(pos, extra_capacity=extra_capacity)
            ids, ok, count = candidates_jit(pos, cl)
            occupancy = int(jnp.max(count[:, -1]))
            k = min(int(occupancy * mult + extra_capacity), ids.shape[1], m - 1)
            err = partition.PartitionError(jnp.zeros((), jnp.uint8))
            if cl is not None:
                err = err.update(partition.PEC.CELL_LIST_OVERFLOW, cl.did_buffer_overflow)
            return partition.NeighborList(
                compact_jit(ids, ok, count, k),
                pos,
                err.update(partition.PEC.NEIGHBOR_LIST_OVERFLOW, occupancy > k),
                None if cl is None else cl.cell_capacity,
                k,
                partition.NeighborListFormat.Dense,
                cutoff,
                cells,
                list_fn,
            )

        def rebuild(_):
            err = nbrs.error
            cl = None
            if cells is not None:
                cl = cells.update(pos, nbrs.cell_list_capacity)
                err = err.update(partition.PEC.CELL_LIST_OVERFLOW, cl.did_buffer_overflow)
            ids, ok, count = candidates(pos, cl)
            k = nbrs.max_occupancy
            err = err.update(partition.PEC.NEIGHBOR_LIST_OVERFLOW, jnp.max(count[:, -1]) > k)
            return dataclasses.replace(
                nbrs, idx=compact(ids, ok, count, k), reference_position=pos, error=err
            )

        d = pos - nbrs.reference_position
        moved = jnp.any(jnp.sum(d * d, axis=-1) > threshold_sq)
        return jax.lax.cond(moved, rebuild, lambda _: nbrs, None)

    return partition.NeighborListFns(
        lambda pos, extra_capacity=0: list_fn(pos, extra_capacity=extra_capacity),
        lambda pos, nbrs: list_fn(pos, nbrs),
    )


def jax_md_mirrored_fns(cfg: SolverConfig, n: int):
    """jax-md's own `Dense` list over the 2N points of a mirrored scene, with all 2N rows and
    the wall–wall mask: the solver's list of sessions 7–16, kept as the reference that
    `_real_rows_fns` is tested and timed against (`tests/test_neighbours.py`,
    `benchmarks/real_rows_ab.py`)."""
    return _jax_md_fns(cfg, n, 2 * n)


def list_positions(x, y, cfg: SolverConfig):
    """(N, 2) positions in the neighbour box frame [0, Lx) × [0, Ly); (2N, 2) with the mirror
    images (−x, y) after the particles when `cfg.mirror_x`."""
    if cfg.mirror_x:
        x = jnp.concatenate([x, -x])
        y = jnp.concatenate([y, y])
    px = x - cfg.origin[0]
    if cfg.periodic_x:
        px = jnp.mod(px, cfg.box[0])
    py = y - cfg.origin[1]
    return jnp.stack([px, py], axis=-1)


def moved2(pos, ref, cfg: SolverConfig):
    """Squared distance of each list position `pos` (N, 2) from its reference `ref`, minimum
    image in the box as the periodic lists measure it (a no-op for the free-space lists of
    non-periodic scenes: no particle moves half a box between two builds)."""
    box = jnp.asarray(cfg.box, pos.dtype)
    d = pos - ref
    d = d - box * jnp.round(d / box)
    return jnp.sum(d * d, axis=-1)


def force_rebuild(nbrs, pos, cfg: SolverConfig):
    """Rebuild `nbrs` from `pos` in its own buffers (same capacity, check `did_overflow`): a
    reference position half a box away makes jax-md's `update` rebuild whatever moved."""
    box = jnp.asarray(cfg.box, pos.dtype)
    return dataclasses.replace(nbrs, reference_position=pos + 0.5 * box).update(pos)


def list_arrays(nbrs):
    """The arrays of a jax-md list (its only pytree children): (idx, reference_position, error).

    Compiled chunks take and return these rather than the list: each allocation makes new
    jax-md closures, which would not match the input pytree a chunk was traced with."""
    return (nbrs.idx, nbrs.reference_position, nbrs.error)


def list_template(nbrs):
    """(key, template): the static parts of a list (capacity, jax-md's closures) without its
    arrays, which compiled chunks of that capacity are traced with (`with_arrays`), and the key
    that tells capacities apart."""
    key = (nbrs.idx.shape, nbrs.max_occupancy, nbrs.cell_list_capacity)
    return key, dataclasses.replace(nbrs, idx=None, reference_position=None, error=None)


def with_arrays(template, arrays):
    """The list `template` (static parts: capacity, closures) holding `arrays` (`list_arrays`)."""
    idx, ref, err = arrays
    return dataclasses.replace(template, idx=idx, reference_position=ref, error=err)


def did_overflow(nbrs) -> jnp.ndarray:
    """Boolean (0-d) overflow flag of a jax-md list (neighbour or cell-list buffer)."""
    return nbrs.did_buffer_overflow != 0
