"""Speed of the drop-impact step and of each of its parts, against a bare two-pass SPH step.

    python benchmarks/step_speed.py                      # Δx = 4e-4, float64 and float32
    python benchmarks/step_speed.py --dx 4e-4 8e-4 2e-4 --precision float64
    python benchmarks/step_speed.py --quick              # fewer repeats (a smoke run)

For each Δx and precision it prints and writes (`benchmarks/results/step_speed[_TAG].json`):

* the full step of the drop scene (Oldroyd-B, wall, free-surface detection, shifting, the drop
  defaults of `drop_run.DROP_SOLVER_DEFAULTS`), of the whole drop and (dense list) of the half
  drop with mirror images (`mirror_x`, the scene default), timed inside a jitted `lax.fori_loop` of
  `--steps` steps that includes the neighbour update (rebuilt only when a particle has moved
  half the skin), on a state taken during spreading (the drop starts touching the wall and is
  advanced `--warm-steps` steps first, so fluid–wall pairs and surface flags are realistic);
* each part alone, jitted separately on that state: neighbour update (a forced rebuild, and the
  skin check alone), wall pass a (ghost velocity), pass 1, wall pass b (pressure and stress),
  surface normals, pass 2, the Oldroyd-B update, the shift;
* "the limit": a bare Newtonian weakly compressible step (pass 1: summation density; pass 2:
  pressure + Morris viscous force; kick-drift-kick; no wall, no stress, no shifting) on a
  periodic square of about the same particle count, the same jax-md `OrderedSparse` list, skin,
  kernel and dtype.

Throughput is fluid-particle-steps per second (wall particles not counted) for the drop step and
particle-steps per second for the bare step. Times are medians over `--repeats` runs; the
whole steps (drop and bare) and the batches with the single run they are compared with are
timed in interleaved rounds, so that each ratio compares programs that ran side by side through
the same machine load. Compile time is reported separately. The device and versions are recorded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def _median_time(fn, args, repeats):
    out = fn(*args)
    jax.block_until_ready(out)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def _interleaved(cases, repeats):
    """Re-time the whole-step programs of `cases` (results of `drop_case`/`bare_case`, each with
    its compiled program in `_timer`) in interleaved rounds, one call of each per round, and
    replace their step times and throughputs with the medians: the ratios then compare
    programs that ran side by side through the same machine load (this CPU's speed drifts by
    up to 1.4× within minutes). Returns each case's per-round times [s], in `cases`' order."""
    cases = [c for c in cases if c is not None]
    times = [[] for _ in cases]
    for _ in range(repeats):
        for k, c in enumerate(cases):
            f, a = c["_timer"]
            t0 = time.perf_counter()
            jax.block_until_ready(f(*a))
            times[k].append(time.perf_counter() - t0)
    for c, ts in zip(cases, times, strict=True):
        t = statistics.median(ts)
        steps = c["steps"]
        c["timing"] = f"median of {repeats} interleaved rounds"
        c["step_ms"] = 1e3 * t / steps
        if "n_fluid" in c:
            c["fluid_particle_steps_per_s"] = c["n_fluid"] * steps / t
            c["represented_fluid_particle_steps_per_s"] = c["n_fluid_represented"] * steps / t
        else:
            c["particle_steps_per_s"] = c["n"] * steps / t
    return times


def _compile(fn, *args):
    t0 = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return c, time.perf_counter() - t0


def step_loop(prm, cfg, dt):
    """`run(state, list, n)`: n steps of `integrator.step` in a `fori_loop` (a traced trip
    count, as the solver's chunks), returning (state, list, rebuilds)."""
    from vesph_jax import integrator as it

    def run(st, nb, n):
        def body(_, c):
            s, b, k = c
            s, b, _, rebuilt = it.step(s, b, prm, cfg, dt)
            return s, b, k + rebuilt.astype(jnp.int32)

        return jax.lax.fori_loop(0, n, body, (st, nb, jnp.zeros((), jnp.int32)))

    return run


def drop_case(
    dx, dtype, steps, warm_steps, repeats, parts=True, solver=None, fmt="dense", scene_kw=None
):
    from vesph_jax import equations as eq
    from vesph_jax import integrator as it
    from vesph_jax.drop_run import DROP_SOLVER_DEFAULTS, RunOptions, choose_dt
    from vesph_jax.neighbours import list_positions
    from vesph_jax.scenes.drop import DropImpact

    # lowest particle just above the wall; `scene_kw`: other DropImpact fields (wall_rows.py)
    scene = DropImpact(dx=dx, height=0.5 + 1.0 * dx / 0.02, **(scene_kw or {}))
    # the whole drop unless `solver` says mirror_x (the scene default, timed with --mirror)
    solver = {"neighbour_format": fmt, "mirror_x": False, **(solver or {})}
    cfg, st0 = scene.build(dtype, **{**DROP_SOLVER_DEFAULTS, **solver})
    prm = scene.params(dtype)
    dt, info = choose_dt(RunOptions(dx=dx), scene, cfg.h)
    # impact speed as from the default height (the drop starts touching the wall)
    v_impact = DropImpact(dx=dx).impact_speed
    fluid = jnp.arange(st0.n) < cfg.n_fluid
    st0 = dataclasses.replace(st0, vy=jnp.where(fluid, -v_impact, 0.0).astype(dtype))
    sim = it.Simulator(cfg, st0.n)
    nbrs = sim.allocate(st0, extra_capacity=0)
    dt = jnp.asarray(dt, dtype)

    run_steps = step_loop(prm, cfg, dt)
    st = jax.jit(lambda s, b: it.initialise(s, b, prm, cfg))(st0, nbrs)
    warm, _ = _compile(run_steps, st, nbrs, warm_steps)
    st, nbrs, _ = warm(st, nbrs, warm_steps)
    # reallocate with the spreading state's occupancy (as `simulate` would after an overflow)
    nbrs = sim.allocate(st)
    full, t_compile = _compile(run_steps, st, nbrs, steps)
    t_full, (s_end, nb_end, n_rebuild) = _median_time(full, (st, nbrs, steps), repeats)
    overflow = bool(nb_end.did_buffer_overflow)

    # with mirror images the state holds half of the drop; the represented drop has twice its
    # fluid particles (throughput per computed and per represented particle both reported)
    represented = cfg.n_fluid * (2 if cfg.mirror_x else 1)
    result = {
        "case": "drop step (mirror symmetry)" if cfg.mirror_x else "drop step",
        "mirror_x": cfg.mirror_x,
        "n_fluid_represented": represented,
        "represented_fluid_particle_steps_per_s": represented * steps / t_full,
        "format": cfg.neighbour_format,
        "dx": dx,
        "dtype": jnp.dtype(dtype).name,
        "n_fluid": cfg.n_fluid,
        "n_wall": cfg.n_wall,
        "neighbour_capacity": int(nbrs.idx.shape[1]),  # pairs (sparse) or slots per row (dense)
        "steps": steps,
        "rebuilds_in_timed_steps": int(n_rebuild),
        "overflow": overflow,
        "compile_s": t_compile,
        "step_ms": 1e3 * t_full / steps,
        "fluid_particle_steps_per_s": cfg.n_fluid * steps / t_full,
    }
    result["_state"] = (st, scene, cfg, prm, dt)
    result["_timer"] = (full, (st, nbrs, steps))
    if not parts:
        result["parts_ms"] = {}
        return result
    # ---- parts, each jitted alone on the spreading state ----
    n = st.n
    idx = nbrs.idx
    pos = list_positions(st.x, st.y, cfg)
    parts = {}

    def timed(name, fn, *args):
        c, _ = _compile(fn, *args)
        t, out = _median_time(c, args, repeats * 5)
        parts[name] = t
        return out

    shifted = pos + 0.3 * cfg.dx  # every particle moved > skin/2: forces a rebuild
    timed("neighbour rebuild", lambda b, p: b.update(p).idx, nbrs, shifted)
    timed("neighbour skin check", lambda b, p: b.update(p).idx, nbrs, pos)
    dense = cfg.neighbour_format == "dense"
    geometry = eq.dense_pairs if dense else eq.pair_geometry
    pr = timed("pair geometry", lambda x, y, i: geometry(x, y, i, cfg), st.x, st.y, idx)

    # the wall-row window the step reads at this state (`SolverConfig.wall_row_window`)
    sizes = cfg.wall_row_sizes if dense else ()
    branch = int(it.wall_branch(idx, cfg, n)) if sizes else 0
    window = sizes[branch] if branch < len(sizes) else None
    result["wall_rows_read"] = window if window is not None else cfg.n_wall

    def wall_a(x, y, vx, vy, i):
        if dense:
            rows = None if window is None else eq.reached_wall_rows(i, cfg, n, window)[0]
            wp, _ = eq.dense_wall_pairs(x, y, i, cfg, rows)
        else:
            win, ok = eq.wall_window(i, cfg, n, cfg.wall_pair_capacity)
            wp = eq.pair_geometry(x, y, win, cfg)
        return wp, eq.wall_velocity(wp, vx, vy, cfg)

    wp, wv = timed("wall pass a (window + ghost velocity)", wall_a, st.x, st.y, st.vx, st.vy, idx)
    p1 = timed(
        "pass 1 (continuity, k, ρ*, C, ∇C, B⁻¹)",
        lambda pr, vx, vy, rho: eq.pass_one(pr, vx, vy, rho, prm, cfg, detection=True),
        pr,
        wv.vx,
        wv.vy,
        st.rho,
    )
    tau = timed(
        "Oldroyd-B update",
        lambda t1, t2, t3, p1: eq.oldroyd_b_update(
            t1, t2, t3, p1.kxx, p1.kxy, p1.kyx, p1.kyy, dt, prm
        ),
        st.txx,
        st.txy,
        st.tyy,
        p1,
    )
    mg = timed(
        "wall pass b (pressure, stress)",
        lambda wp, wv, rho, t: eq.wall_pressure(wp, wv, rho, *t, prm, cfg),
        wp,
        wv,
        st.rho,
        tau,
    )
    nrm = timed("surface normals", lambda p1: eq.surface_normals(p1, prm, cfg, n), p1)
    mu = eq.laplacian_viscosity(prm)
    timed(
        "pass 2 (momentum, scan test, ∇ρ, ∇τ)",
        lambda pr, mg, nrm, s: eq.pass_two(pr, mg, nrm, s, mu, prm, cfg, need_gradients=True),
        pr,
        mg,
        nrm,
        st.surface,
    )
    rates = jax.jit(lambda s, i: it.evaluate(s, i, prm, cfg, dt))(st, idx)
    fl = jnp.arange(n) < cfg.n_fluid
    timed("shift + Taylor correction", lambda s, r: it.shift(s, r, prm, cfg, dt, fl), st, rates)
    timed("evaluate (all passes)", lambda s, i: it.evaluate(s, i, prm, cfg, dt), st, idx)
    result["parts_ms"] = {k: 1e3 * v for k, v in parts.items()}
    return result


def batch_cases(drop_result, sizes, modes, steps, repeats, member_rebuilds=(None,)):
    """Batches (`vesph_jax.batch`) of the spreading state, members with Wi spread over [0.5, 2],
    in each of `modes`: per-member fluid-particle-steps/s against the single run of `drop_case`.

    The single run and every batch are compiled first and then timed in interleaved rounds (one
    call of each per round, `repeats` rounds, medians), so the ratios compare programs that ran
    side by side through the same machine load. `ratio_to_best_single` divides by the best
    single-run configuration: the single run or a batch of 1 in any mode, whichever is fastest.
    In vmap mode each of `member_rebuilds` is timed (`batch.batch_step`'s `rebuild`; None: the
    default of this backend, `batch.default_member_rebuild`).
    """
    from vesph_jax import batch
    from vesph_jax import integrator as it

    st, scene, cfg, prm, dt = drop_result["_state"]
    single_fn, single_args = drop_result["_timer"]
    progs = []
    variants = [
        (mode, rb) for mode in modes for rb in (member_rebuilds if mode == "vmap" else ("map",))
    ]
    for mode, rb in variants:
        rb = batch.default_member_rebuild() if rb is None else rb
        for b in sizes:
            wis = np.geomspace(0.5, 2.0, b) if b > 1 else [scene.wi]
            prms = batch.stack([scene.params(st.x.dtype, wi=float(w)) for w in wis])
            sts = batch.stack([st] * b)
            bs = batch.BatchSimulator(cfg, st.n, b)
            nbs, _ = bs.allocate(sts)

            def run(s, nb, prms, n, mode=mode, rb=rb):
                mons = batch.stack([it.initial_monitor(s.x.dtype)] * s.x.shape[0])
                s, nb, mons, _ = batch.batch_interval(
                    s, nb, mons, prms, cfg, dt, jnp.asarray(10.0, s.x.dtype), n, mode, rb
                )
                return s, nb, mons.n_rebuild

            comp, t_compile = _compile(run, sts, nbs, prms, steps)
            progs.append((mode, rb, b, 1, comp, (sts, nbs, prms, steps), t_compile))
            # the members spread over the host devices (`--cpu-devices`), as `vesph sweep` does
            mesh = bs.mesh()
            if mesh is not None:
                sharded = batch.on_member_shards(run, mesh, n_batched=3, n_shared=1, n_out=3)
                args = jax.device_put((sts, nbs, prms), bs.sharding()) + (steps,)
                comp, t_compile = _compile(sharded, *args)
                progs.append((mode, rb, b, mesh.size, comp, args, t_compile))
    fns = [(single_fn, single_args)] + [(c, a) for *_, c, a, _ in progs]
    outs = [jax.block_until_ready(f(*a)) for f, a in fns]  # warm
    times = [[] for _ in fns]
    for _ in range(repeats):
        for k, (f, a) in enumerate(fns):
            t0 = time.perf_counter()
            jax.block_until_ready(f(*a))
            times[k].append(time.perf_counter() - t0)
    t_single = statistics.median(times[0])
    single_tput = cfg.n_fluid * steps / t_single
    out = []
    for (mode, rb, b, ndev, _, _, t_compile), ts, res in zip(
        progs, times[1:], outs[1:], strict=True
    ):
        t = statistics.median(ts)
        n_rebuild = np.asarray(res[2])
        out.append(
            {
                "case": "batch of members in one program",
                "mode": mode,
                "member_rebuild": rb,
                "mirror_x": cfg.mirror_x,
                "batch": b,
                # the members spread over this many host devices, each a batch of b / devices
                "devices": ndev,
                "dtype": jnp.dtype(st.x.dtype).name,
                "dx": drop_result["dx"],
                "steps": steps,
                # vmap: batch steps with a rebuild (each rebuilds only the members that moved
                # when member_rebuild is "map"); map: member rebuilds
                # (vmap mode, each device deciding for its own members: the largest count)
                "rebuilds": int(n_rebuild.sum() if mode == "map" else n_rebuild.max()),
                "overflow": bool(np.any(np.asarray(res[1].did_buffer_overflow))),
                "compile_s": t_compile,
                "step_ms": 1e3 * t / steps,
                "per_member_fluid_particle_steps_per_s": b * cfg.n_fluid * steps / t,
                "single_step_ms_same_rounds": 1e3 * t_single / steps,
            }
        )
    best = max(
        [single_tput] + [r["per_member_fluid_particle_steps_per_s"] for r in out if r["batch"] == 1]
    )
    for r in out:
        r["ratio_to_single"] = r["per_member_fluid_particle_steps_per_s"] / single_tput
        r["ratio_to_best_single"] = r["per_member_fluid_particle_steps_per_s"] / best
    return out


def bare_case(n_target, dx, dtype, steps, repeats, fmt="dense"):
    """Bare Newtonian WCSPH step (summation density; pressure + Morris viscosity), periodic box,
    on a jax-md list of format `fmt` ("dense": row sums; "ordered_sparse": two scatters)."""
    from jax_md import partition, space

    from vesph_jax.kernels import cubic_dw, cubic_w

    side = int(round(np.sqrt(n_target)))
    n = side * side
    L = side * dx
    h = 1.5 * dx
    rc = 2.0 * h
    rho0, c, eta = 1000.0, 12.5, 0.4
    m = rho0 * dx * dx
    s = (np.arange(side) + 0.5) * dx
    gx, gy = np.meshgrid(s, s)
    x0, y0 = gx.ravel(), gy.ravel()
    k = 2 * np.pi / L
    vx0 = np.sin(k * x0) * np.cos(k * y0)  # Taylor–Green vortex, 1 m/s
    vy0 = -np.cos(k * x0) * np.sin(k * y0)
    box = jnp.asarray([L, L], dtype)
    disp, _ = space.periodic(box)
    fns = partition.neighbor_list(
        disp,
        box,
        r_cutoff=rc,
        dr_threshold=0.5 * dx,
        format=partition.Dense if fmt == "dense" else partition.OrderedSparse,
    )
    pos = jnp.asarray(np.stack([x0, y0], 1), dtype)
    nbrs = fns.allocate(pos)
    dt = jnp.asarray(0.25 * h / (c + 1.5), dtype)

    def geometry(x, y, i, j, ex):
        ddx = x[i] - x[j]
        ddy = y[i] - y[j]
        ddx = ddx - L * jnp.round(ddx / L)
        ddy = ddy - L * jnp.round(ddy / L)
        r2 = ddx * ddx + ddy * ddy
        valid = ex & (r2 < rc * rc) & (r2 > 0)
        r = jnp.sqrt(jnp.where(valid, r2, 1.0))
        w = jnp.where(valid, cubic_w(r, h), 0.0)
        dw = jnp.where(valid, cubic_dw(r, h), 0.0)
        return ddx, ddy, r2, r, w, dw

    def forces(i, j, ddx, ddy, r2, r, dw, rho, vx, vy):
        p = c * c * (rho - rho0)
        pr = p / (rho * rho)
        visc = 2.0 * eta * dw * r / (rho[i] * rho[j] * (r2 + 0.01 * h * h))
        a = -(pr[i] + pr[j]) * dw / r
        fx = m * (a * ddx + visc * (vx[i] - vx[j]))
        fy = m * (a * ddy + visc * (vy[i] - vy[j]))
        return fx, fy

    w0 = m * cubic_w(jnp.zeros((), dtype), h)

    def passes(x, y, vx, vy, idx):
        if fmt == "dense":  # row sums over each particle's K neighbour slots
            i = jnp.arange(n)[:, None]
            j = jnp.minimum(idx, n - 1)
            ddx, ddy, r2, r, w, dw = geometry(x, y, i, j, idx < n)
            rho = w0 + jnp.sum(m * w, axis=1)
            fx, fy = forces(i, j, ddx, ddy, r2, r, dw, rho, vx, vy)
            return jnp.sum(fx, axis=1), jnp.sum(fy, axis=1)
        # each pair once (i < j), scattered to both ends
        i = jnp.minimum(idx[0], n - 1)
        j = jnp.minimum(idx[1], n - 1)
        ex = (idx[0] < n) & (idx[1] < n)
        ddx, ddy, r2, r, w, dw = geometry(x, y, i, j, ex)
        si = jnp.where(ex, idx[0], n)
        sj = jnp.where(ex, idx[1], n)
        rho = w0 + jnp.zeros((n,), dtype)
        rho = rho.at[si].add(m * w, mode="drop").at[sj].add(m * w, mode="drop")
        fx, fy = forces(i, j, ddx, ddy, r2, r, dw, rho, vx, vy)
        cols = jnp.stack([fx, fy], -1)
        acc = jnp.zeros((n, 2), dtype).at[si].add(cols, mode="drop").at[sj].add(-cols, mode="drop")
        return acc[:, 0], acc[:, 1]

    def run(x, y, vx, vy, nb, nsteps):
        def body(_, cr):
            x, y, vx, vy, ax, ay, nb = cr
            vx = vx + 0.5 * dt * ax
            vy = vy + 0.5 * dt * ay
            x = jnp.mod(x + dt * vx, L)
            y = jnp.mod(y + dt * vy, L)
            nb = nb.update(jnp.stack([x, y], -1))
            ax, ay = passes(x, y, vx, vy, nb.idx)
            return x, y, vx + 0.5 * dt * ax, vy + 0.5 * dt * ay, ax, ay, nb

        z = jnp.zeros((n,), dtype)
        return jax.lax.fori_loop(0, nsteps, body, (x, y, vx, vy, z, z, nb))

    args = (
        jnp.asarray(x0, dtype),
        jnp.asarray(y0, dtype),
        jnp.asarray(vx0, dtype),
        jnp.asarray(vy0, dtype),
        nbrs,
        steps,
    )
    comp, t_compile = _compile(run, *args)
    t, out = _median_time(comp, args, repeats)
    return {
        "_timer": (comp, args),
        "case": "bare two-pass Newtonian step (the limit)",
        "format": fmt,
        "dx": dx,
        "dtype": jnp.dtype(dtype).name,
        "n": n,
        "steps": steps,
        "overflow": bool(out[-1].did_buffer_overflow),
        "compile_s": t_compile,
        "step_ms": 1e3 * t / steps,
        "particle_steps_per_s": n * steps / t,
    }


def _print_drop(prec, d, b):
    """One line for a drop-step result `d` against the bare step `b`, then its parts."""
    rate = f"{d['fluid_particle_steps_per_s'] / 1e3:.0f} k fluid-particle-steps/s"
    what = d["format"]
    if d["mirror_x"]:
        what += ", mirror_x"
        rate = (
            f"{d['fluid_particle_steps_per_s'] / 1e3:.0f} k computed and "
            f"{d['represented_fluid_particle_steps_per_s'] / 1e3:.0f} k represented "
            "fluid-particle-steps/s"
        )
    print(
        f"{prec} dx={d['dx']:g} {what}: drop step {d['step_ms']:.2f} ms ({rate}, "
        f"N_f={d['n_fluid']} of {d['n_fluid_represented']}, N_w={d['n_wall']}, "
        f"{d['rebuilds_in_timed_steps']} rebuilds in {d['steps']} steps, compile "
        f"{d['compile_s']:.1f} s); bare step {b['step_ms']:.2f} ms "
        f"({b['particle_steps_per_s'] / 1e3:.0f} k particle-steps/s, N={b['n']}); "
        f"ratio (represented) {d['ratio_to_limit']:.2f}",
        flush=True,
    )
    for k, v in d["parts_ms"].items():
        print(f"    {k:42s} {v:7.3f} ms", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[4e-4])
    ap.add_argument("--precision", nargs="+", default=["float64", "float32"])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm-steps", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tag", default="")
    ap.add_argument("--batch", type=int, nargs="*", default=[1, 2, 4, 8])
    ap.add_argument("--batch-modes", nargs="+", default=["vmap", "map"], choices=["vmap", "map"])
    ap.add_argument(
        "--member-rebuild",
        nargs="+",
        default=[None],
        choices=["map", "vmap"],
        help="vmap batches: how the members' lists are rebuilt (default: this backend's, "
        "batch.default_member_rebuild)",
    )
    ap.add_argument(
        "--cpu-devices",
        type=int,
        default=None,
        metavar="N",
        help="ask jax for N host devices (jax_num_cpu_devices): the batches are also timed "
        "with their members spread over them (batch.member_mesh), as `vesph sweep` does; "
        "the single runs use one device",
    )
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument(
        "--no-mirror",
        dest="mirror",
        action="store_false",
        help="do not time the dense drop step with mirror symmetry (mirror_x, the drop default: "
        "half the particles computed) side by side with the whole drop",
    )
    ap.add_argument(
        "--formats",
        nargs="+",
        default=["dense", "ordered_sparse"],
        choices=["dense", "ordered_sparse"],
        help="neighbour-list formats of the drop step and of the bare step (batches: first)",
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.warm_steps, args.repeats = 50, 100, 2
    if args.cpu_devices is not None:  # before jax's first operation
        jax.config.update("jax_num_cpu_devices", args.cpu_devices)
    if "float64" in args.precision:
        jax.config.update("jax_enable_x64", True)
    results = []
    for prec in args.precision:
        dtype = jnp.float64 if prec == "float64" else jnp.float32
        for dx in args.dx:
            per_format = []
            for fmt in args.formats:
                d = drop_case(dx, dtype, args.steps, args.warm_steps, args.repeats, fmt=fmt)
                b = bare_case(d["n_fluid"], dx, dtype, args.steps, args.repeats, fmt=fmt)
                per_format.append((d, b))
            dm = None
            if args.mirror and "dense" in args.formats:
                dm = drop_case(
                    dx, dtype, args.steps, args.warm_steps, args.repeats, solver={"mirror_x": True}
                )
            # the whole steps once more, side by side: the ratios below come from these rounds
            _interleaved([c for pair in per_format for c in pair] + [dm], max(args.repeats, 5))
            for d, b in per_format:
                d["ratio_to_limit"] = d["fluid_particle_steps_per_s"] / b["particle_steps_per_s"]
                results += [d, b]
                _print_drop(prec, d, b)
            if dm is not None:
                b = next(b for d, b in per_format if d["format"] == "dense")
                dm["ratio_to_limit"] = (
                    dm["represented_fluid_particle_steps_per_s"] / b["particle_steps_per_s"]
                )
                results.append(dm)
                _print_drop(prec, dm, b)
            best_bare = max(b["particle_steps_per_s"] for _, b in per_format)
            for d, _ in per_format:
                d["ratio_to_best_limit"] = d["fluid_particle_steps_per_s"] / best_bare
                if d is not per_format[0][0]:
                    d.pop("_state")
                    d.pop("_timer")
            # batches of the scene's default configuration: the mirrored half drop if timed
            d = per_format[0][0] if dm is None else dm
            for bres in (
                batch_cases(
                    d, args.batch, args.batch_modes, args.steps, args.repeats, args.member_rebuild
                )
                if args.batch
                else []
            ):
                results.append(bres)
                print(
                    f"    batch {bres['batch']} ({bres['mode']}, member rebuild "
                    f"{bres['member_rebuild']}, {d['format']}, {bres['devices']} device(s)): "
                    f"{bres['step_ms']:.2f} ms/step, "
                    f"{bres['per_member_fluid_particle_steps_per_s'] / 1e3:.0f} k per member "
                    f"({bres['ratio_to_single']:.2f}x the single run timed in the same rounds, "
                    f"{bres['single_step_ms_same_rounds']:.2f} ms/step; "
                    f"{bres['ratio_to_best_single']:.2f}x the best single-run configuration; "
                    f"{bres['rebuilds']} rebuilds, compile {bres['compile_s']:.1f} s)",
                    flush=True,
                )
            for r in [c for pair in per_format for c in pair] + [dm]:
                if r is not None:
                    r.pop("_state", None)
                    r.pop("_timer", None)
    meta = {
        "command": " ".join([Path(sys.argv[0]).name] + (argv or sys.argv[1:])),
        "device": str(jax.devices()[0]),
        "devices": [str(d) for d in jax.devices()],
        "platform": platform.platform(),
        "processor": platform.processor(),
        "jax": jax.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    if not args.no_write:
        out = (
            Path(__file__).parent
            / "results"
            / f"step_speed{'_' + args.tag if args.tag else ''}.json"
        )
        out.write_text(json.dumps({"meta": meta, "results": results}, indent=1))
        print("wrote", out)


if __name__ == "__main__":
    main()
