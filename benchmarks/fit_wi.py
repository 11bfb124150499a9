"""Inverse fitting of Wi (issue 4 acceptance): identical twin, grid search, finer-Δx observation.

    python benchmarks/fit_wi.py [--t-end 4] [--fine-dx 4e-4] [--out benchmarks/results/fit_wi.json]

Scene: Re = 0.2, β = 0.1, Wi* = 1, Δx = 8e-4 m, float64, the bouncing wall
(`wall_suction=false wall_adhesion=false wall_normal_ghost=free`), observed d(T) and h(T) every
0.1 up to T = --t-end (through the first bounce).

1. Twin: observations made by the fit's own model at Wi* = 1; fit from Wi = 0.3 (optax L-BFGS,
   forward-mode gradients).
2. Grid search with the same number of simulations, log-spaced over Wi ∈ [0.1, 10].
3. Honest: observations from `run_drop` at the finer --fine-dx (host diagnostics of spec §6),
   without and with 1 % noise, fitted at Δx = 8e-4 from Wi = 0.3: the bias.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from vesph_jax.drop_run import RunOptions, run_drop  # noqa: E402
from vesph_jax.fit import FitProblem, Observation, fit, grid_search, plot_fit  # noqa: E402

WALL = dict(wall_suction=False, wall_adhesion=False, wall_normal_ghost="free")


def log(*a):
    print(*a, flush=True)


def run_fit(opts, obs, start, tag, outdir):
    prob = FitProblem(opts, obs)
    t0 = time.perf_counter()
    res = fit(prob, {"wi": start}, max_iter=20, progress=lambda r: log("  ", tag, r))
    wall = time.perf_counter() - t0
    plot_fit(res, os.path.join(outdir, f"fit_wi_{tag}.png"))
    log(tag, res.params, res.converged, res.message, res.n_simulations, f"{wall:.0f} s")
    return (
        prob,
        res,
        {
            "fitted_wi": res.params["wi"],
            "converged": res.converged,
            "message": res.message,
            "iterations": len(res.history) - 1,
            "n_simulations": res.n_simulations,
            "wall_s": wall,
            "history": res.history,
            "dt": prob.dt,
            "steps_per_run": prob.steps_per_save * prob.n_saves,
            "capacity": prob.capacity,
        },
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=4.0)
    ap.add_argument("--fine-dx", type=float, default=4e-4)
    ap.add_argument("--start", type=float, default=0.3)
    ap.add_argument("--out", default="benchmarks/results/fit_wi.json")
    ap.add_argument(
        "--honest", default="fine_noise1pc,fine", help="which finer-dx fits, in this order"
    )
    ap.add_argument(
        "--reuse",
        default=None,
        help="a previous output JSON: keep its twin, grid and fine-run results, redo the fits "
        "to the fine run only",
    )
    a = ap.parse_args()
    outdir = os.path.dirname(a.out) or "."
    base = dict(re=0.2, wi=1.0, beta=0.1, t_end=a.t_end, precision="float64", solver=dict(WALL))
    opts = RunOptions(dx=8e-4, **base)
    doc = {
        "command": "python " + " ".join(sys.argv),
        "machine": platform.processor() or platform.machine(),
        "case": dict(base, dx=8e-4, wi_true=1.0, start=a.start),
    }

    if a.reuse:
        prev = json.load(open(a.reuse))
        doc.update({k: prev[k] for k in ("twin", "grid_search", "fine_run")})
        doc["reused_from"] = a.reuse
        fr = prev["fine_run"]
        fine_obs = Observation(
            fr["T"],
            np.array(fr["spread"]) + fr["dx"] / opts.drop().d0,
            fr["height"],
            "fine run (reused)",
        )
        honest_fits(doc, a, opts, fine_obs, outdir)
        return

    # 1. identical twin
    prob = FitProblem(opts, Observation([a.t_end], [1.0], [0.0]))
    t0 = time.perf_counter()
    ev = prob.evaluate({"wi": 1.0}, with_grad=False)
    twin_obs = Observation(prob.T_model, ev.spread, ev.height, "twin: the fit model at Wi = 1")
    log("twin observation made", f"{time.perf_counter() - t0:.0f} s")
    _, res, doc["twin"] = run_fit(opts, twin_obs, a.start, "twin", outdir)
    doc["twin"]["error_rel"] = abs(res.params["wi"] - 1.0)
    dump(doc, a.out)

    # 2. grid search with the same number of simulations
    n = res.n_simulations
    grid = np.geomspace(0.1, 10.0, n)
    gp = FitProblem(opts, twin_obs)
    t0 = time.perf_counter()
    rows = grid_search(gp, "wi", grid)
    best = min(rows, key=lambda r: r["loss"])
    doc["grid_search"] = {
        "n_simulations": n,
        "grid": grid.tolist(),
        "rows": rows,
        "best_wi": best["wi"],
        "error_rel": abs(best["wi"] - 1.0),
        "wall_s": time.perf_counter() - t0,
    }
    log("grid", best, doc["grid_search"]["wall_s"])
    dump(doc, a.out)

    # 3. observations from a finer resolution (host diagnostics), with and without 1 % noise
    t0 = time.perf_counter()
    fine = run_drop(RunOptions(dx=a.fine_dx, **base))
    fine_obs = Observation.from_run(fine)
    doc["fine_run"] = {
        "dx": a.fine_dx,
        "wall_s": time.perf_counter() - t0,
        "summary": fine.summary,
        "T": fine.T.tolist(),
        "spread": fine.spread.tolist(),
        "height": fine.height.tolist(),
    }
    log("fine run", fine.summary, doc["fine_run"]["wall_s"])
    dump(doc, a.out)
    honest_fits(doc, a, opts, fine_obs, outdir)


def honest_fits(doc, a, opts, fine_obs, outdir):
    honest = {"fine": fine_obs, "fine_noise1pc": fine_obs.with_noise(0.01, seed=0)}
    for tag in [t for t in a.honest.split(",") if t]:
        _, res, doc[tag] = run_fit(opts, honest[tag], a.start, tag, outdir)
        doc[tag]["bias_rel"] = res.params["wi"] - 1.0
        dump(doc, a.out)
    log("wrote", a.out)


def dump(doc, path):
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=1, default=float)


if __name__ == "__main__":
    main()
