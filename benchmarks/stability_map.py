"""Where the methods fail: a stability map of the drop impact, each cell a measured run (issue 3).

    python benchmarks/stability_map.py                      # every group, Δx = 8e-4, float64
    python benchmarks/stability_map.py --groups wi dt --dx 8e-4
    python benchmarks/stability_map.py --plot-only          # figures from the committed JSON

Groups (physics-spec §6 scene, the drop defaults of `drop_run.DROP_SOLVER_DEFAULTS` unless a
cell says otherwise; the validation case is Re = 5, Wi = 1, β = 0.1, the low-Re case Re = 0.2):

* ``tensile``: particle shifting off / on with A = 2 and A = 5 (the scene's default), each with
  and without the Monaghan (2000)/Gray et al. (2001) artificial stress, at both Re. Disorder
  metrics over time: the minimum fluid–fluid pair distance / Δx (the run's monitor) and the
  spread (standard deviation) of the concentration C_i = Σ_j V_j W_ij over the particles that are
  neither surface particles nor within 2h of a surface particle (computed here from the saved
  particles); snapshots at the end.
* ``wi``: the Weissenberg ladder Wi = 0.01 … 1000 at Re = 0.2, β ∈ {0.01, 0.1}, with the
  exponential-Euler τ update (spec §2) and the log-conformation update (Fattal & Kupferman 2004,
  `constitutive = "log"`): min eig of the conformation tensor A over time.
* ``dt``: multiples 1, 1.5, 2, 3, 4, 6, 8, 12 of the stable Δt (spec §5) and the paper's fixed
  1e-6 s, at both Re.
* ``c``: the sound speed c = 6.25, 12.5 (the spec's), 25, 50 m/s in the validation case: Mach
  number max|v|/c and max |ρ/ρ₀ − 1| against c.

A cell either finishes (T = `--t-end`) or fails with `integrator.SimulationError`, whose cause,
step and time are recorded; the series before the failure are read back from the run's progress
file (flushed every chunk). Writes ``benchmarks/results/stability_map_dx<DX>.json`` and the
figures ``stability_map_dx<DX>.png`` (the map), ``stability_series_dx<DX>.png`` (metrics over
time) and ``stability_snapshots_dx<DX>.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"

VALIDATION = {"re": 5.0, "wi": 1.0, "beta": 0.1}
LOW_RE = {"re": 0.2, "wi": 1.0, "beta": 0.1}


def cells(groups):
    out = []
    if "tensile" in groups:
        for case, base in (("Re=5", VALIDATION), ("Re=0.2", LOW_RE)):
            for shift, a in (("off", None), ("A=2", 2.0), ("A=5", 5.0)):
                for art in (False, True):
                    name = f"{case} shift {shift} {'+ art. stress' if art else 'no art. stress'}"
                    cell = {
                        "group": "tensile",
                        "name": name,
                        **base,
                        "shifting": shift != "off",
                        "solver": {"artificial_stress": art},
                        "scene": {} if a is None else {"shift_a": a},
                    }
                    out.append(cell)
    if "wi" in groups:
        for beta in (0.01, 0.1):
            for form in ("tau", "log"):
                for wi in (0.01, 0.1, 1.0, 10.0, 100.0, 1000.0, 1e4, 1e5):
                    out.append(
                        {
                            "group": "wi",
                            "name": f"Wi={wi:g} beta={beta:g} {form}",
                            "re": 0.2,
                            "wi": wi,
                            "beta": beta,
                            "solver": {"constitutive": form},
                        }
                    )
    if "dt" in groups:
        for case, base in (("Re=5", VALIDATION), ("Re=0.2", LOW_RE)):
            for f in (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, "paper"):
                label = "paper 1e-6 s" if f == "paper" else f"{f:g} x stable"
                out.append({"group": "dt", "name": f"{case} dt {label}", **base, "dt_factor": f})
    if "c" in groups:
        for c in (6.25, 12.5, 25.0, 50.0):
            out.append({"group": "c", "name": f"Re=5 c={c:g}", **VALIDATION, "scene": {"c": c}})
    return out


def concentration_spread(x, y, rho, surface, dx, h, rho0, wx, wy, kernel="cubic"):
    """Std of C_i = Σ_j V_j W_ij (self included, V_j = m/ρ_j for fluid, Δx² for the wall
    particles at (wx, wy), as in the solver's sums, with the run's `SolverConfig.kernel`) over
    the fluid particles that are not surface particles and have no surface particle within 2h."""
    from scipy.spatial import cKDTree

    from vesph_jax.kernels import kernel_w

    w_of = kernel_w(kernel)

    pts = np.stack([x, y], 1)
    tree = cKDTree(pts)
    pairs = tree.query_pairs(2 * h, output_type="ndarray")
    vol = rho0 * dx * dx / rho
    r = np.hypot(*(pts[pairs[:, 0]] - pts[pairs[:, 1]]).T)
    w = np.asarray(w_of(r, h))
    c = vol * float(w_of(0.0, h))
    np.add.at(c, pairs[:, 0], vol[pairs[:, 1]] * w)
    np.add.at(c, pairs[:, 1], vol[pairs[:, 0]] * w)
    surf = surface > 0.5
    near = surf.copy()
    near[pairs[:, 0]] |= surf[pairs[:, 1]]
    near[pairs[:, 1]] |= surf[pairs[:, 0]]
    wr, wi = cKDTree(np.stack([wx, wy], 1)).query(pts, k=32, distance_upper_bound=2 * h)
    ok = np.isfinite(wr)
    c += dx * dx * np.sum(np.where(ok, np.asarray(w_of(np.where(ok, wr, 0.0), h)), 0.0), 1)
    interior = ~near
    return float(np.std(c[interior])) if interior.sum() > 5 else float("nan")


def run_cell(cell, dx, t_end, precision):
    import h5py

    from vesph_jax.drop_run import RunOptions, choose_dt, run_drop
    from vesph_jax.integrator import SimulationError

    opts = RunOptions(
        re=cell["re"],
        wi=cell["wi"],
        beta=cell["beta"],
        dx=dx,
        t_end=t_end,
        precision=precision,
        shifting=cell.get("shifting", True),
        save_every=0.1,
        chunk_steps=400,
        scene=dict(cell.get("scene", {})),
        solver=dict(cell.get("solver", {})),
    )
    f = cell.get("dt_factor", 1.0)
    if f == "paper":
        opts.dt = "paper"
    elif f != 1.0:
        scene = opts.drop()
        dt0, _ = choose_dt(opts, scene, 1.5 * dx)
        opts.dt = f * dt0
    rec = {k: v for k, v in cell.items()}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "run.h5")
        t0 = time.perf_counter()
        try:
            r = run_drop(opts, checkpoint=path)
            rec.update(status="ok", cause="", fail_step=None, fail_T=None)
            rec["summary"] = {k: v for k, v in r.summary.items() if _jsonable(v)}
            rec["dt"] = r.dt
            rec["n_steps"] = r.n_steps
            rec["warnings"] = r.warnings
        except SimulationError as e:
            rec.update(status="failed", cause=e.cause, fail_step=e.step)
            rec["fail_T"] = e.time / opts.drop().time_scale
            rec["message"] = str(e)
        rec["wall_s"] = time.perf_counter() - t0
        if not os.path.exists(path):
            return rec
        with h5py.File(path, "r") as fh:
            d = {g: {k: fh[g][k][()] for k in fh[g]} for g in ("series", "monitor", "particles")}
    scene = opts.drop()
    import jax.numpy as jnp

    cfg, st0 = scene.build(jnp.float64 if precision == "float64" else jnp.float32)
    wx = np.asarray(st0.x)[cfg.n_fluid :]
    wy = np.asarray(st0.y)[cfg.n_fluid :]
    ser, mon, par = d["series"], d["monitor"], d["particles"]
    rec["T"] = ser["T"].tolist()
    rec["spread"] = ser["spread"].tolist()
    rec["height"] = ser["height"].tolist()
    rec["T_reached"] = float(ser["T"][-1])
    # a failure inside the first chunk leaves no monitor rows
    nothing = np.zeros(0)
    rec["min_pair_over_dx"] = (mon.get("min_pair", nothing) / dx).tolist()
    rec["min_eig_A"] = mon.get("min_eig", nothing).tolist()
    rec["max_drho"] = mon.get("drho", nothing).tolist()
    rec["mach"] = (mon.get("vmax", nothing) / scene.c).tolist()
    h = 1.5 * dx
    cs = []
    for k in range(len(par["T"])):
        if not np.any(par["surface"][k] > 0.5):  # flags not yet evaluated (T = 0)
            cs.append(float("nan"))
            continue
        cs.append(
            concentration_spread(
                par["x"][k],
                par["y"][k],
                par["rho"][k],
                par["surface"][k],
                dx,
                h,
                scene.rho0,
                wx,
                wy,
                (opts.solver or {}).get("kernel", "cubic"),
            )
        )
    rec["c_spread"] = cs
    rec["T_particles"] = par["T"].tolist()
    rec["snapshot"] = {
        "T": float(par["T"][-1]),
        "x": (par["x"][-1] / scene.d0).round(5).tolist(),
        "y": (par["y"][-1] / scene.d0).round(5).tolist(),
        "txx": par["txx"][-1].astype(float).round(3).tolist(),
    }
    return rec


def _jsonable(v):
    try:
        json.dumps(v)
        return True
    except TypeError:
        return False


def _finite(a):
    a = np.asarray(a, float)
    return a[np.isfinite(a)]


def _metrics(r):
    """The finite values of a cell's series: min pair/Δx, min eig A, C spread, Mach, |Δρ|/ρ₀."""
    keys = ("min_pair_over_dx", "min_eig_A", "c_spread", "mach", "max_drho")
    return tuple(_finite(r.get(k, [])) for k in keys)


def table(records):
    rows = []
    head = (
        f"{'cell':44s} {'status':7s} {'T':>5s} {'min pair/dx':>11s} {'C spread':>8s} "
        f"{'min eig A':>10s} {'Mach':>6s} {'|drho|':>7s} {'wall s':>7s}  cause"
    )
    rows.append(head)
    for r in records:
        mp, me, cs, ma, dr = _metrics(r)
        t_end = r.get("fail_T") if r["status"] == "failed" else r.get("T_reached")
        rows.append(
            f"{r['name']:44s} {r['status']:7s} {t_end if t_end is not None else float('nan'):5.2f} "
            f"{mp.min() if mp.size else math.nan:11.3f} {cs.max() if cs.size else math.nan:8.4f} "
            f"{me.min() if me.size else math.nan:10.3g} {ma.max() if ma.size else math.nan:6.3f} "
            f"{dr.max() if dr.size else math.nan:7.4f} {r['wall_s']:7.1f}  {r.get('cause', '')}"
        )
    return "\n".join(rows)


def markdown(records):
    """The map as a markdown table (for benchmarks/results/README.md)."""
    rows = [
        "| cell | outcome | T reached | min pair/Δx | max C spread | min eig A | max Mach "
        "| max abs(Δρ/ρ₀) | d_max | d_min | wall s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in records:
        mp, me, cs, ma, dr = _metrics(r)
        sm = r.get("summary", {})
        if r["status"] == "ok":
            outcome, t = "finished", r.get("T_reached")
        else:
            outcome = f"**failed** at step {r['fail_step']}: {r['cause']}"
            t = r["fail_T"]

        def f(a, fn, fmt):
            return format(fn(a), fmt) if a.size else "—"

        rows.append(
            f"| {r['name']} | {outcome} | {t:.2f} | {f(mp, np.min, '.3f')} | "
            f"{f(cs, np.max, '.4f')} | {f(me, np.min, '.3g')} | {f(ma, np.max, '.3f')} | "
            f"{f(dr, np.max, '.3f')} | {sm.get('d_max', float('nan')):.3f} | "
            f"{sm.get('d_min', float('nan')):.3f} | {r['wall_s']:.0f} |"
        )
    return "\n".join(rows)


def plot(records, tag):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = ["tensile", "wi", "dt", "c"]
    recs = {g: [r for r in records if r["group"] == g] for g in groups}
    # ---- the map: one row per cell, colour = time reached / t_end, text = outcome ----
    fig, axes = plt.subplots(1, 4, figsize=(22, 9), gridspec_kw={"width_ratios": [1, 1, 1, 1]})
    for ax, g in zip(axes, groups, strict=True):
        rs = recs[g]
        if not rs:
            ax.axis("off")
            continue
        t_end = max(r.get("T_reached", 0) or 0 for r in rs) or 1.0
        for k, r in enumerate(rs):
            reached = r["fail_T"] if r["status"] == "failed" else r.get("T_reached", 0)
            frac = (reached or 0) / t_end
            col = "tab:green" if r["status"] == "ok" else plt.cm.Reds(0.3 + 0.6 * (1 - frac))
            ax.barh(k, frac, color=col)
            mp = _finite(r.get("min_pair_over_dx", []))
            label = "ok" if r["status"] == "ok" else r["cause"].split("(")[0][:38]
            if mp.size:
                label += f"  min pair {mp.min():.2f}dx"
            ax.text(0.02, k, label, va="center", fontsize=7)
        ax.set_yticks(range(len(rs)))
        ax.set_yticklabels([r["name"] for r in rs], fontsize=7)
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.set_xlabel("fraction of T_end reached")
        ax.set_title(g)
    fig.suptitle(
        f"Stability map, drop impact, Δx = {tag.split('_')[0]} m (green: finished; red: failed)"
    )
    fig.tight_layout()
    fig.savefig(RESULTS / f"stability_map_dx{tag}.png", dpi=110)
    plt.close(fig)
    # ---- series ----
    fig, axes = plt.subplots(2, 3, figsize=(17, 9))
    ax = axes[0, 0]
    for r in recs["tensile"]:
        ax.plot(r.get("T", [0])[1:], r.get("min_pair_over_dx", []), label=r["name"], lw=1)
    ax.set(xlabel="T", ylabel="min pair distance / Δx", title="tensile: closest pair")
    ax.legend(fontsize=6)
    ax = axes[0, 1]
    for r in recs["tensile"]:
        ax.plot(r.get("T_particles", []), r.get("c_spread", []), label=r["name"], lw=1)
    ax.set(xlabel="T", ylabel="std of C_i (interior)", title="tensile: concentration spread")
    ax = axes[0, 2]
    for r in recs["wi"]:
        me = np.asarray(r.get("min_eig_A", []), float)
        ls = "-" if "tau" in r["name"] else "--"
        ax.plot(r.get("T", [0])[1 : 1 + me.size], me, ls, label=r["name"], lw=1)
    ax.set(xlabel="T", ylabel="min eig A", title="Wi ladder: conformation (—: τ, --: log)")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.legend(fontsize=5, ncol=2)
    ax = axes[1, 0]
    for r in recs["dt"]:
        ax.plot(r.get("T", [0])[1:], r.get("max_drho", []), label=r["name"], lw=1)
    ax.set(xlabel="T", ylabel="max |ρ/ρ₀ − 1|", title="time step multiples", yscale="log")
    ax.legend(fontsize=6)
    ax = axes[1, 1]
    rs = recs["c"]
    if rs:
        cs = [r["scene"]["c"] for r in rs]
        ax.plot(cs, [max(_finite(r["mach"]), default=np.nan) for r in rs], "o-", label="max Mach")
        ax.plot(
            cs, [max(_finite(r["max_drho"]), default=np.nan) for r in rs], "s-", label="max |Δρ|/ρ₀"
        )
        ax.set(xscale="log", yscale="log", xlabel="c [m/s]", title="sound speed")
        ax.legend()
    ax = axes[1, 2]
    for r in rs:
        ax.plot(r.get("T", []), r.get("spread", []), label=r["name"])
    ax.set(xlabel="T", ylabel="d(T)", title="sound speed: spreading")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / f"stability_series_dx{tag}.png", dpi=110)
    plt.close(fig)
    # ---- snapshots of the tensile cells ----
    rs = [r for r in recs["tensile"] if "snapshot" in r]
    if rs:
        ncol = 6
        nrow = math.ceil(len(rs) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.2 * nrow), squeeze=False)
        for ax in axes.ravel():
            ax.axis("off")
        for ax, r in zip(axes.ravel(), rs, strict=False):
            s = r["snapshot"]
            ax.scatter(s["x"], s["y"], c=s["txx"], s=1.5, cmap="coolwarm")
            ax.set_aspect("equal")
            ax.set_title(f"{r['name']}\nT = {s['T']:.2f} ({r['status']})", fontsize=7)
        fig.tight_layout()
        fig.savefig(RESULTS / f"stability_snapshots_dx{tag}.png", dpi=110)
        plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--groups", nargs="+", default=["tensile", "wi", "dt", "c"])
    ap.add_argument("--dx", type=float, default=8e-4)
    ap.add_argument("--t-end", type=float, default=6.0)
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--only", default="", help="run only cells whose name contains this")
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--missing", action="store_true", help="run only cells not in the JSON yet")
    ap.add_argument(
        "--tag", default="", help="suffix of the output names (keeps an earlier map's files)"
    )
    args = ap.parse_args(argv)
    tag = f"{args.dx:g}" + (f"_{args.tag}" if args.tag else "")
    out = RESULTS / f"stability_map_dx{tag}.json"
    if args.plot_only:
        records = json.loads(out.read_text())["cells"]
        print(table(records))
        print(markdown(records))
        plot(records, tag)
        return
    old = json.loads(out.read_text())["cells"] if out.exists() else []
    todo = [c for c in cells(args.groups) if args.only in c["name"]]
    if args.missing:
        done = {r["name"] for r in old}
        todo = [c for c in todo if c["name"] not in done]
    names = {c["name"] for c in todo}
    records = [r for r in old if r["name"] not in names]
    meta = {}
    for c in todo:
        rec = run_cell(c, args.dx, args.t_end, args.precision)
        records.append(rec)
        print(table([rec]).splitlines()[1], flush=True)
        meta = {
            "command": "python benchmarks/stability_map.py " + " ".join(argv or []),
            "dx": args.dx,
            "t_end": args.t_end,
            "precision": args.precision,
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        out.write_text(json.dumps({"meta": meta, "cells": records}))
    order = {c["name"]: k for k, c in enumerate(cells(["tensile", "wi", "dt", "c"]))}
    records.sort(key=lambda r: order.get(r["name"], 1e9))
    out.write_text(json.dumps({"meta": meta, "cells": records}))
    print(table(records))
    plot(records, tag)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
