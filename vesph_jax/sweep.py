"""Parameter sweeps of the drop impact over (Re, Wi, β) as one compiled program (members vmapped
or mapped, `run_sweep`'s `mode`; optionally in sub-batches, `max_batch`).

>>> from vesph_jax.drop_run import RunOptions
>>> from vesph_jax.sweep import run_sweep
>>> res = run_sweep(RunOptions(dx=8e-4, t_end=8), re=[0.2], wi=[0.5, 1, 2], beta=[0.1])
>>> res.members["h_max"]

The batch is the Cartesian product of the lists. All members share the scene geometry, the
particle count, Δt (the smallest of the members' stable steps, spec §5), the save grid and one
neighbour capacity (`batch.BatchSimulator`). The Newtonian corner (Wi = 0 or β = 1) is allowed in a
batch: the constitutive update is NaN-free there (`equations.oldroyd_b_update`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import numbers
import time
from collections.abc import Sequence

import numpy as np

from . import diagnostics
from .drop_run import DROP_SOLVER_DEFAULTS, RunOptions, _dtype, choose_dt, monitor_summary


@dataclasses.dataclass
class SweepResult:
    """A finished sweep: per-member diagnostics and parameters, the series [member, time] on
    the common T grid, the batch Δt and timing."""

    options: RunOptions  # the base options (re, wi, beta of the members below)
    members: dict  # re, wi, beta, h_max, spread_max, d_min, bounce, ... : arrays [B]
    T: np.ndarray  # [n_save] common save times (units d0/V)
    spread: np.ndarray  # [B, n_save]
    height: np.ndarray  # [B, n_save]
    fields: dict  # name -> [B, n_save, n_fluid]
    monitor: dict  # name -> [B, n_save - 1]
    summaries: list  # per member: diagnostics.summary(...) plus monitors
    dt: float
    dt_members: list  # each member's own stable Δt bound [s]
    n_steps: int
    warnings: list
    timing: dict
    solver_config: object
    scene: object
    devices: int = 1  # the most devices a (sub-)batch was spread over (`batch.member_mesh`)


def product(re: Sequence[float], wi: Sequence[float], beta: Sequence[float]) -> list[tuple]:
    """The batch: every (Re, Wi, β) of the Cartesian product, Re slowest."""
    return list(itertools.product(re, wi, beta))


def validate_members(points: Sequence[tuple]) -> None:
    """Raise ValueError naming the member and the parameter out of range."""
    if not points:
        raise ValueError("the sweep has no members")
    for k, (r, w, b) in enumerate(points):
        for name, v in (("re", r), ("wi", w), ("beta", b)):
            if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"member {k}: {name} must be a finite number, got {v!r}")
        if not r > 0:
            raise ValueError(f"member {k}: Re must be > 0, got {r!r}")
        if not w >= 0:
            raise ValueError(f"member {k}: Wi must be >= 0, got {w!r}")
        if not 0 <= b <= 1:
            raise ValueError(f"member {k}: beta must lie in [0, 1], got {b!r}")


_SIMS: dict = {}


def run_sweep(
    opts: RunOptions,
    re: Sequence[float] | None = None,
    wi: Sequence[float] | None = None,
    beta: Sequence[float] | None = None,
    *,
    points: Sequence[tuple] | None = None,
    progress=None,
    mode: str = "auto",
    max_batch: int | None = None,
) -> SweepResult:
    """Run the batch (Cartesian product of `re`, `wi`, `beta`, or explicit `points`) with the
    other settings of `opts` (its own re, wi, beta fill lists that are not given).

    `mode`: "vmap" (members advanced together: the form for accelerators), "map" (members one
    after the other inside the same compiled program: on a CPU 0.93x the best single run's speed
    per member for a batch of 8, while vmap ran at 0.85x; `benchmarks/results/step_speed_*.json`,
    session 8)
    or "auto" (map on a CPU, vmap otherwise).

    `max_batch`: at most this many members per compiled program (sub-batches run one after the
    other, for batches whose vmapped state, lists and temporaries would not fit the device's
    memory; None: one program for all). Every sub-batch uses the Δt and save grid of the whole
    sweep, so the members are the same as in one batch (to round-off, tested). A vmapped
    member's memory grows with its particle count (XLA's `memory_analysis()` of a compiled
    batch measures it)."""
    from .batch import BatchSimulator, stack
    from .timestep import steps_per_interval

    if mode == "auto":
        import jax

        mode = "map" if jax.default_backend() == "cpu" else "vmap"
    if points is None:
        points = product(
            [opts.re] if re is None else list(re),
            [opts.wi] if wi is None else list(wi),
            [opts.beta] if beta is None else list(beta),
        )
    points = [tuple(float(v) for v in p) for p in points]
    validate_members(points)
    if max_batch is not None and (
        isinstance(max_batch, bool) or not isinstance(max_batch, numbers.Integral) or max_batch < 1
    ):
        raise ValueError(f"max_batch must be an integer >= 1 (or None), got {max_batch!r}")
    opts.validate()
    dtype = _dtype(opts.precision)
    base = opts.drop()
    solver = {**DROP_SOLVER_DEFAULTS, **opts.solver}
    cfg, st0 = base.build(dtype, shifting=opts.shifting, **solver)
    members = [dataclasses.replace(base, re=r, wi=w, beta=b) for r, w, b in points]
    dts = []
    infos = []
    for m in members:
        m.validate()
        dt_k, info = choose_dt(dataclasses.replace(opts, re=m.re, wi=m.wi, beta=m.beta), m, cfg.h)
        dts.append(dt_k)
        infos.append(info)
    interval = opts.save_every * base.time_scale
    nsp, dt = steps_per_interval(interval, min(dts))
    n_saves = int(round(opts.t_end / opts.save_every))
    v_bound = max(i["v_bound"] for i in infos)
    size = len(members) if max_batch is None else min(max_batch, len(members))
    groups = [members[s : s + size] for s in range(0, len(members), size)]
    t0 = time.perf_counter()
    parts = []
    for g, group in enumerate(groups):
        key = (cfg, st0.n, len(group), mode, np.dtype(dtype).name)  # one per precision
        if key not in _SIMS:
            _SIMS[key] = BatchSimulator(cfg, st0.n, len(group), mode)

        def sub_progress(done, total, t, g=g):  # one bar over all sub-batches
            progress(g * total + done, len(groups) * total, t)

        parts.append(
            _SIMS[key].simulate(
                stack([st0] * len(group)),
                stack([m.params(dtype) for m in group]),
                dt=dt,
                steps_per_save=nsp,
                n_saves=n_saves,
                v_bound=v_bound,
                chunk_saves=max(1, opts.chunk_steps // nsp) if opts.chunk_steps else None,
                progress=None if progress is None else sub_progress,
                member_offset=g * size,
            )
        )
    wall = time.perf_counter() - t0
    res = _concatenate(parts)
    T = res.t / base.time_scale
    spreads, heights, summaries = [], [], []
    for k in range(len(members)):
        sp, hh, _, _ = diagnostics.spread_and_height(
            res.fields["x"][k], res.fields["y"][k], d0=base.d0, dx=base.dx, h=cfg.h
        )
        s = diagnostics.summary(T, sp, hh, dx=base.dx, d0=base.d0)
        s.update(monitor_summary({n: v[k] for n, v in res.monitor.items()}, base))
        spreads.append(sp)
        heights.append(hh)
        summaries.append(s)
    arr = np.asarray
    table = {
        "re": arr([p[0] for p in points]),
        "wi": arr([p[1] for p in points]),
        "beta": arr([p[2] for p in points]),
        "h_max": arr([s["h_max"] for s in summaries]),
        "spread_max": arr([s["d_max"] for s in summaries]),
        "d_min": arr([s["d_min"] for s in summaries]),
        "bounce": arr([bool(s["bounce"]) for s in summaries]),
        "min_pair_over_dx": arr([s["min_pair_over_dx"] for s in summaries]),
        "max_mach": arr([s["max_mach"] for s in summaries]),
        "dt_bound": arr(dts),
    }
    return SweepResult(
        options=opts,
        members=table,
        T=T,
        spread=np.stack(spreads),
        height=np.stack(heights),
        fields=res.fields,
        monitor=res.monitor,
        summaries=summaries,
        dt=dt,
        dt_members=dts,
        n_steps=res.n_steps,
        warnings=res.warnings,
        timing=dict(res.timing, simulate_wall=wall),
        solver_config=cfg,
        scene=base,
        devices=res.devices,
    )


def _concatenate(parts):
    """One `batch.BatchResult` from those of consecutive sub-batches (same Δt and save grid)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    for p in parts[1:]:
        if not (np.array_equal(p.t, first.t) and p.n_steps == first.n_steps):
            raise RuntimeError("sub-batches ran on different save grids")
    timing = {}
    for p in parts:
        for k, v in p.timing.items():
            timing[k] = timing.get(k, 0.0) + v
    return dataclasses.replace(
        first,
        fields={k: np.concatenate([p.fields[k] for p in parts]) for k in first.fields},
        monitor={k: np.concatenate([p.monitor[k] for p in parts]) for k in first.monitor},
        warnings=[w for p in parts for w in p.warnings],
        timing=timing,
        capacity=max(p.capacity for p in parts),
        reallocations=sum(p.reallocations for p in parts),
        devices=max(p.devices for p in parts),  # the most any sub-batch was spread over
    )


__all__ = ["SweepResult", "run_sweep", "product", "validate_members"]
