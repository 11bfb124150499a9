"""Vmapped batches: B runs of one scene with different `FluidParams` as one compiled program.

The members share the static configuration, the particle count, Δt (the smallest member's), the
save grid and one neighbour-list capacity. Their states, parameters and neighbour lists carry a
leading batch axis. The step is `integrator.step` with the neighbour update hoisted out of the
vmap:

    s      = vmap(drift)(states)                        # kick + drift, per member
    need   = vmap(moved more than skin/2)(lists, s)     # (B,) booleans
    lists  = lax.cond(any(need), map(update), keep)     # one decision for the whole batch
    states = vmap(advance)(states, s, lists.idx, params)

Under `vmap`, jax-md's own `lax.cond` in `update` becomes a `select` that computes a rebuild for
every member at every step (see `../shared/jax-stack-notes.md`); here the rebuild is computed only
at steps where some member needs it, and inside it each member still keeps its old list unless
its own particles moved (jax-md's per-member criterion), so every member sees exactly the lists a
single run would: a batch equals its members run one by one (to round-off). On a CPU the members'
updates inside that `cond` run one after the other (`lax.map`), so only the members that moved
pay for a rebuild (`default_member_rebuild`).

Overflow is checked after each chunk for the whole batch: on overflow the lists are reallocated
for the worst member (one capacity for all) and the chunk is redone from its start.

With several local devices that divide the batch (or some of them do, `member_mesh`) the members
are spread over them, in either mode: each device runs the same chunk on its own members
(`on_member_shards`, a `jax.shard_map`), deciding its own rebuilds, with nothing exchanged. On a
CPU the devices are host devices, one per core (`jax_num_cpu_devices`, `vesph sweep
--cpu-devices`): a batch of 8 on this 2-core machine then runs as two batches of 4 side by side.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from . import integrator as it
from .config import SolverConfig
from .neighbours import (
    did_overflow,
    force_rebuild,
    list_arrays,
    list_positions,
    list_template,
    moved2,
    neighbour_fns,
    with_arrays,
)
from .parameters import FluidParams
from .state import ParticleState


def stack(trees: Sequence[Any]):
    """Stack pytrees of identical structure along a new leading (batch) axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def needs_rebuild(nbrs, pos, cfg: SolverConfig):
    """jax-md's criterion: some particle moved more than skin/2 since the list was built."""
    thr = 0.5 * cfg.skin * cfg.dx
    return jnp.any(moved2(pos, nbrs.reference_position, cfg) > thr * thr)


def default_member_rebuild() -> str:
    """How a batch step rebuilds its members' lists: "map" on a CPU, "vmap" elsewhere.

    "map" (`lax.map` over the members) keeps jax-md's `lax.cond` a branch, so only the members
    whose own particles moved are rebuilt: on this 2-core CPU a vmapped batch of 8 half drops
    rebuilt 8 lists at each of 69 batch rebuilds in 200 steps (552 member rebuilds), where
    its members alone, each deciding for itself, rebuild 238 times (map mode;
    benchmarks/results/README.md, "Session 7"). "vmap" computes every member's
    rebuild at once and keeps the ones that are due (a select): better where the members run in
    parallel (a GPU). A batch spread over devices (`on_member_shards`) makes this choice on
    each device for its own members.
    """
    return "map" if jax.default_backend() == "cpu" else "vmap"


def batch_step(
    sts: ParticleState,
    nbrs,
    prms: FluidParams,
    cfg: SolverConfig,
    dt,
    rebuild: str | None = None,
):
    """One step of every member; the neighbour rebuild is decided once for the batch, and
    within it per member (`rebuild`: "map" or "vmap"; None: `default_member_rebuild()`)."""
    rebuild = default_member_rebuild() if rebuild is None else rebuild
    s = jax.vmap(lambda st: it.drift(st, cfg, dt))(sts)
    pos = jax.vmap(lambda q, nb: it.update_positions(q, nb.reference_position, cfg, dt))(s, nbrs)
    need = jax.vmap(lambda nb, p: needs_rebuild(nb, p, cfg))(nbrs, pos)
    rebuilt = jnp.any(need)
    if rebuild == "map":  # jax-md's cond stays a branch: only the members that moved rebuild
        update = lambda nb: jax.lax.map(lambda a: a[0].update(a[1]), (nb, pos))  # noqa: E731
    elif rebuild == "vmap":  # every member's rebuild computed, the due ones kept (a select)
        update = lambda nb: jax.vmap(lambda b, p: b.update(p))(nb, pos)  # noqa: E731
    else:
        raise ValueError(f"rebuild must be 'map' or 'vmap', got {rebuild!r}")
    nbrs = jax.lax.cond(rebuilt, update, lambda nb: nb, nbrs)
    # one wall-row window for the batch (the widest any member needs), so that it stays a
    # switch under the vmap (`integrator.evaluate`)
    n = sts.x.shape[-1]
    branch = None
    if cfg.wall_row_sizes:
        branch = jnp.max(jax.vmap(lambda idx: it.wall_branch(idx, cfg, n))(nbrs.idx))
    s, rates = jax.vmap(lambda st, q, idx, prm: it.advance(st, q, idx, prm, cfg, dt, branch))(
        sts, s, nbrs.idx, prms
    )
    return s, nbrs, rates, rebuilt


def batch_interval(
    sts,
    nbrs,
    mons,
    prms,
    cfg: SolverConfig,
    dt,
    v_bound,
    n_steps,
    mode: str = "vmap",
    rebuild: str | None = None,
):
    """`n_steps` batch steps (traced trip count); returns the carry and the members' snapshots.

    `mode="vmap"` advances all members together (`batch_step`); `mode="map"` runs the members one
    after the other inside the same program (`lax.map` of the single-run interval, each member
    with its own exact rebuild decision), which on a CPU keeps the single run's efficiency.
    `rebuild` is `batch_step`'s (None: `default_member_rebuild()`).
    """
    if mode == "map":

        def member(args):
            s, nb, m, p = args
            return it.save_interval(s, nb, m, p, cfg, dt, v_bound, n_steps, static_steps=False)

        return jax.lax.map(member, (sts, nbrs, mons, prms))
    if mode != "vmap":
        raise ValueError(f"mode must be 'vmap' or 'map', got {mode!r}")
    dtype = sts.x.dtype
    mons = jax.vmap(lambda m: it._fresh_monitor(dtype, m.err, m.err_step, m.warn))(mons)

    def body(_, carry):
        s, nb, m = carry
        s, nb, rates, rebuilt = batch_step(s, nb, prms, cfg, dt, rebuild)
        m = jax.vmap(lambda s_, nb_, r_, p_, m_: it._checks(s_, nb_, r_, p_, cfg, v_bound, m_))(
            s, nb, rates, prms, m
        )
        m = m._replace(n_rebuild=m.n_rebuild + rebuilt.astype(jnp.int32))
        return s, nb, m

    sts, nbrs, mons = jax.lax.fori_loop(0, n_steps, body, (sts, nbrs, mons))
    nf = cfg.n_fluid
    snap = {k: getattr(sts, k)[:, :nf] for k in it.SAVED_FIELDS}
    snap["t"] = sts.t
    return sts, nbrs, mons, snap


def member_mesh(batch: int, devices: Sequence | None = None):
    """The one-axis mesh ("batch") of the k ≥ 2 first `devices` (default: the local devices of
    the default backend) over which a batch of `batch` members is spread: the largest k that
    divides `batch`. None when there is one device or no such k (the batch then runs unsharded).

    On a CPU the devices are the host's (`jax_num_cpu_devices`, set before jax starts, as
    `vesph sweep --cpu-devices` does): each device runs on its own core, so a batch spread over
    them runs as that many smaller batches side by side, each with the working set of a few
    members (benchmarks/results/README.md, "Session 16")."""
    devices = list(jax.local_devices() if devices is None else devices)
    k = max((d for d in range(2, len(devices) + 1) if batch % d == 0), default=None)
    if k is None:
        return None
    from jax.sharding import Mesh

    return Mesh(np.asarray(devices[:k]), ("batch",))


def on_member_shards(fn, mesh, *, n_batched: int, n_shared: int, n_out: int, n_series: int = 0):
    """`fn` run on each device of `mesh` for that device's members (`jax.shard_map`).

    `fn` takes `n_batched` pytrees with the batch axis leading (states, lists, monitors,
    parameters), then `n_shared` arguments every device gets whole (Δt, bounds, step counts),
    and returns `n_out` batch-leading pytrees followed by `n_series` pytrees with the batch axis
    second (series stacked over save intervals). Nothing is exchanged between the devices:
    each one decides its own members' neighbour rebuilds (`batch_step`), so its members see the
    lists a single run would, and the sharded batch's states equal the unsharded one's (to
    round-off). In vmap mode the monitor's `n_rebuild` counts each device's own batch rebuild
    steps, so it depends on how the members are spread."""
    from jax.sharding import PartitionSpec as P

    b, series, shared = P("batch"), P(None, "batch"), P()
    return jax.shard_map(
        fn,
        mesh=mesh,
        in_specs=(b,) * n_batched + (shared,) * n_shared,
        out_specs=(b,) * n_out + (series,) * n_series,
        check_vma=False,
    )


@dataclasses.dataclass
class BatchResult:
    t: np.ndarray  # [n_save] save times [s] (common to the members)
    fields: dict  # name -> [B, n_save, n_fluid] (with mirror_x: 2 n_fluid, the images appended)
    monitor: dict  # name -> [B, n_save - 1]
    dt: float
    steps_per_save: int
    n_steps: int
    warnings: list  # per member: list of strings
    timing: dict
    capacity: int
    reallocations: int
    devices: int = 1  # devices the batch axis was sharded over


class BatchSimulator:
    """Compiled batch rollouts for one configuration, particle count and batch size."""

    def __init__(self, cfg: SolverConfig, n: int, batch: int, mode: str = "vmap"):
        if mode not in ("vmap", "map"):
            raise ValueError(f"mode must be 'vmap' or 'map', got {mode!r}")
        self.cfg, self.n, self.batch, self.mode = cfg, n, batch, mode
        self.fns = neighbour_fns(cfg, n)
        self._cache: dict = {}
        self._templates: dict = {}

        # a member's list rebuilt in another's buffers, compiled once per list template (per
        # capacity with the mirrored list; jax-md's own list is a new template at each
        # allocation): outside jit the rebuild's `lax.cond` would compile anew for every member
        # (~0.5 s each, this CPU)
        def rebuild_in(nb, pos):
            nb = force_rebuild(nb, pos, cfg)
            return nb, did_overflow(nb)

        self._rebuild_in = jax.jit(rebuild_in)

    def mesh(self):
        """The one-axis ("batch") mesh the members are spread over, or None (`member_mesh`)."""
        return member_mesh(self.batch)

    def sharding(self):
        """A `NamedSharding` of the batch axis over `mesh()`'s devices, or None."""
        mesh = self.mesh()
        if mesh is None:
            return None
        from jax.sharding import NamedSharding, PartitionSpec

        return NamedSharding(mesh, PartitionSpec("batch"))

    def allocate(self, sts: ParticleState, extra_capacity: int = 0, max_tries: int = 8):
        """One neighbour capacity for every member: allocate for the member with the most pairs,
        then rebuild every member's list in it (raising the capacity until none overflows)."""
        cfg = self.cfg
        pos = [list_positions(sts.x[k], sts.y[k], cfg) for k in range(self.batch)]
        sizes = [self.fns.allocate(p).max_occupancy for p in pos]
        worst = int(np.argmax(sizes))
        extra = extra_capacity
        for _ in range(max_tries):
            template = self.fns.allocate(pos[worst], extra_capacity=extra)
            # every member's list rebuilt in the template's buffers (one capacity for the batch)
            built = [
                self._rebuild_in(template, p) if k != worst else (template, False)
                for k, p in enumerate(pos)
            ]
            if not any(bool(over) for _, over in built):
                return stack([nb for nb, _ in built]), extra
            extra += max(1, int(np.ceil(0.25 * template.max_occupancy / self.n)))
        raise it.SimulationError(it.ERR_OVERFLOW, 0, 0.0, "(allocating the batch's lists)")

    def _template(self, nbrs):
        """(key, template) of this list capacity (`neighbours.list_template`): the compiled
        chunks take and return the list's arrays only (`neighbours.list_arrays`,
        `neighbours.with_arrays`), as `integrator.Simulator` does."""
        key, template = list_template(nbrs)
        return key, self._templates.setdefault(key, template)

    def _chunk(self, nbrs, n_intervals: int, args):
        """The AOT-compiled chunk for this list capacity (and the compile time, 0 if cached).
        `args` = (states, the list's arrays (`_arrays`), monitors, params, dt, v_bound, steps).
        The members' rebuilds are `default_member_rebuild()`'s, on each device for its own."""
        template_key, template = self._template(nbrs)
        key = (
            template_key,
            n_intervals,
            jax.tree_util.tree_structure(args),
            tuple((a.shape, a.dtype) for a in jax.tree_util.tree_leaves(args)),
        )
        if key not in self._cache:
            t0 = time.perf_counter()
            cfg = self.cfg

            def run(sts, arrays, mons, prms, dt, v_bound, n_steps):
                nb = with_arrays(template, arrays)

                def interval(carry, _):
                    s, b, m = carry
                    s, b, m, snap = batch_interval(
                        s, b, m, prms, cfg, dt, v_bound, n_steps, self.mode
                    )
                    return (s, b, m), (m, snap)

                (sts, nb, mons), (ms, snaps) = jax.lax.scan(
                    interval, (sts, nb, mons), None, length=n_intervals
                )
                return sts, list_arrays(nb), mons, ms, snaps

            mesh = self.mesh()
            if mesh is not None:  # each device runs its members as a batch of its own
                run = on_member_shards(run, mesh, n_batched=4, n_shared=3, n_out=3, n_series=2)
            self._cache[key] = jax.jit(run).lower(*args).compile()
            return self._cache[key], time.perf_counter() - t0
        return self._cache[key], 0.0

    def simulate(
        self,
        sts0: ParticleState,
        prms: FluidParams,
        *,
        dt: float,
        steps_per_save: int,
        n_saves: int,
        v_bound: float,
        chunk_saves: int | None = None,
        progress: Callable[[int, int, float], None] | None = None,
        max_reallocations: int = 8,
        member_offset: int = 0,
    ) -> BatchResult:
        """Run the batch for `n_saves` save intervals (states and params with a batch axis).
        Errors name member k as k + `member_offset` (the sub-batches of `sweep.run_sweep`)."""
        cfg, b = self.cfg, self.batch
        dtype = sts0.x.dtype
        from .symmetry import check_half_state

        check_half_state(sts0.x, cfg, fresh=bool(np.all(np.asarray(sts0.step) == 0)), gx=prms.gx)
        if chunk_saves is None:
            chunk_saves = it._pick_chunk(n_saves, steps_per_save)
        timing = {"compile": 0.0, "run": 0.0, "allocate": 0.0}
        t0 = time.perf_counter()
        nbrs, extra = self.allocate(sts0)
        timing["allocate"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        init = jax.jit(jax.vmap(lambda s, nb, p: it.initialise(s, nb, p, cfg)))
        sts = jax.block_until_ready(init(sts0, nbrs, prms))
        timing["compile"] += time.perf_counter() - t0
        sts_first = sts  # the saved t0 snapshot: initialised, so it holds the surface flags
        mons = stack([it.initial_monitor(dtype)] * b)
        sharding = self.sharding()  # members spread over the devices (`on_member_shards`)
        if sharding is not None:
            prms = jax.device_put(prms, sharding)
        dt_a = jnp.asarray(dt, dtype)
        vb = jnp.asarray(v_bound, dtype)
        nst = jnp.asarray(steps_per_save, jnp.int32)
        snaps_all, mons_all = [], []
        done = reallocs = 0
        while done < n_saves:
            n_int = min(chunk_saves, n_saves - done)
            if sharding is not None:
                # every call with the members' placement the chunk was compiled for (a list
                # reallocated after an overflow is built from gathered positions: replicated)
                sts, nbrs, mons = jax.device_put((sts, nbrs, mons), sharding)
            args = (sts, list_arrays(nbrs), mons, prms, dt_a, vb, nst)
            fn, ctime = self._chunk(nbrs, n_int, args)
            timing["compile"] += ctime
            t0 = time.perf_counter()
            new_sts, new_arrays, new_mons, ms, snaps = jax.block_until_ready(fn(*args))
            new_nb = with_arrays(self._template(nbrs)[1], new_arrays)
            timing["run"] += time.perf_counter() - t0
            errs = np.asarray(new_mons.err)
            if np.any(errs & it.ERR_OVERFLOW) and not np.any(errs & it.ERR_WALL_WINDOW):
                reallocs += 1
                if reallocs > max_reallocations:
                    k = int(np.argmax(errs != 0))
                    raise it.SimulationError(
                        int(errs[k]),
                        int(new_mons.err_step[k]),
                        float(new_sts.t[k]),
                        f"(member {k + member_offset}, after {max_reallocations} reallocations)",
                    )
                t0 = time.perf_counter()
                nbrs, extra = self.allocate(sts, extra_capacity=extra + max(1, extra // 2 + 2))
                timing["allocate"] += time.perf_counter() - t0
                continue
            if np.any(errs):
                k = int(np.argmax(errs != 0))
                es = int(np.asarray(new_mons.err_step)[k])
                raise it.SimulationError(
                    int(errs[k]),
                    es,
                    float(sts0.t[k]) + es * dt,
                    f"(batch member {k + member_offset})",
                )
            sts, nbrs, mons = new_sts, new_nb, new_mons
            snaps_all.append(jax.device_get(snaps))
            mons_all.append(jax.device_get(ms))
            done += n_int
            if progress is not None:
                progress(done, n_saves, float(np.asarray(sts.t)[0]))
        nf = cfg.n_fluid
        fields = {}
        for k in it.SAVED_FIELDS:
            first = np.asarray(getattr(sts_first, k)[:, :nf])[:, None]
            rest = [np.swapaxes(np.asarray(s[k]), 0, 1) for s in snaps_all]  # [B, n_int, nf]
            fields[k] = np.concatenate([first] + rest, axis=1)
        if cfg.mirror_x:  # the whole drop: real particles, then their images
            from .symmetry import unfold

            fields = unfold(fields)
        t = np.concatenate(
            [[float(np.asarray(sts0.t)[0])]] + [np.asarray(s["t"])[:, 0] for s in snaps_all]
        )
        monitor = {
            name: np.concatenate(
                [np.swapaxes(np.asarray(getattr(m, name)), 0, 1) for m in mons_all], axis=1
            )
            for name in it.Monitor._fields
        }
        warn = np.asarray(mons.warn)
        c = np.asarray(prms.c)
        warnings = [
            it.warning_texts(
                int(warn[k]),
                float(monitor["vmax"][k].max()),
                float(v_bound),
                float(c[k]),
                dt=float(dt),
                h=cfg.h,
            )
            for k in range(b)
        ]
        return BatchResult(
            t=t,
            fields=fields,
            monitor=monitor,
            dt=float(dt),
            steps_per_save=steps_per_save,
            n_steps=steps_per_save * n_saves,
            warnings=warnings,
            timing=timing,
            capacity=int(nbrs.idx.shape[-1]),
            reallocations=reallocs,
            devices=len(sharding.device_set) if sharding is not None else 1,
        )


__all__ = [
    "stack",
    "needs_rebuild",
    "default_member_rebuild",
    "batch_step",
    "batch_interval",
    "BatchSimulator",
    "member_mesh",
    "on_member_shards",
]
