"""jax-md neighbour lists for the SPH pair passes.

Lists are jax-md `Dense` ((N, K): each particle's neighbours, so each pair twice) or
`OrderedSparse` (each pair once, i < j), as `SolverConfig.neighbour_format` says, with a skin: built for r_cut + skin and rebuilt
inside the jitted step only when a particle has moved skin/2 since the last build (jax-md's
`update`). Wall–wall pairs are masked out: they carry no physics, and with fluid particles first
in the sparse format this makes i the fluid particle of every pair, and in the dense one the
wall rows hold only fluid neighbours (see `equations`). Overflow is never silent: the list's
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
    from jax_md import partition, space

    box = jnp.asarray(cfg.box, dtype=jnp.float32)
    # the box only partitions the cells: without periodic x, free-space distances give the
    # physical pairs (a periodic metric could only add pairs across the box's edges, which the
    # pair passes mask with their own free-space r; the drop's box leaves 4Δx margins, more
    # than r_cut + skin), and skip the wrap of every candidate distance (a rebuild of the half
    # drop at Δx = 4e-4 m: 11.2 → 5.9 ms, benchmarks/results/README.md "Session 7")
    displacement, _ = space.periodic(box) if cfg.periodic_x else space.free()
    nf = cfg.n_fluid

    def is_wall(k):  # point k ≥ N (mirror images) is the image of particle k − N
        return (k % n if cfg.mirror_x else k) >= nf

    def mask_wall_pairs(idx):
        n_pts = idx.shape[0]  # N, or 2N with mirror images
        row = jnp.arange(n_pts)[:, None]
        wall_wall = is_wall(row) & is_wall(idx) & (idx < n_pts)
        # int32 as jax-md's own buffers: without a cell list (small boxes) its candidates are
        # int64 under x64, which its pruning scatters into int32 (a FutureWarning, later an error)
        return jnp.where(wall_wall, idx.shape[0], idx).astype(jnp.int32)

    return partition.neighbor_list(
        displacement,
        box,
        r_cutoff=cfg.r_cut,
        dr_threshold=cfg.skin * cfg.dx,
        capacity_multiplier=cfg.capacity_multiplier,
        custom_mask_function=mask_wall_pairs,
        format=partition.Dense if cfg.neighbour_format == "dense" else partition.OrderedSparse,
    )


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
