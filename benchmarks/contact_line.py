"""What sets the recoil minimum d_min of the validation case: the contact lines on the no-slip wall.

    python benchmarks/contact_line.py [--runs 8e-4:1,4e-4:1,4e-4:2,4e-4:4,2.5e-4:1]
        [--set wall_slip_length=1e-4 --tag b=0.1mm] [--out benchmarks/results/contact_line]

Each run is the validation case (Re = 5, Wi = 1, β = 0.1, T from 0 to 6, float64, saves every
0.05) at Δx:DIV, with Δt = Δt_auto/DIV (Δt_auto: the automatic step at that Δx). Per run: d(T)
and the contact width w(T) (`vesph_jax.diagnostics.spread_and_height`: the extent of the particles
within Δx of the wall, i.e. the wetted footprint between the two contact lines), d_max, d_min,
w_max, w at T(d_min) and the recession w_max − min w afterwards, the closest pair (overall and per
save interval), Δt, steps and
wall time; a run that fails records its error instead. Runs already in PREFIX.json with the same key (Δx, DIV, tag) are kept. Writes
PREFIX.json and PREFIX.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from vesph_jax.config import SolverConfig  # noqa: E402
from vesph_jax.drop_run import SOLVER_CHOICES, RunOptions, choose_dt, run_drop  # noqa: E402
from vesph_jax.integrator import SimulationError  # noqa: E402
from vesph_jax.timestep import steps_per_interval  # noqa: E402


def one(dx: float, div: float, solver: dict) -> dict:
    base = RunOptions(dx=dx, t_end=6.0, save_every=0.05, precision="float64", solver=solver)
    if div != 1:
        # the automatic Δt of this Δx as `run_drop` takes it (the bound, fitted to the saves)
        scene = base.drop()
        bound = choose_dt(base, scene, solver.get("h_factor", SolverConfig.h_factor) * dx)[0]
        dt_auto = steps_per_interval(base.save_every * scene.time_scale, bound)[1]
        base = dataclasses.replace(base, dt=dt_auto / div)
    t0 = time.perf_counter()
    r = run_drop(base)
    wall = time.perf_counter() - t0
    s = r.summary
    keys = ("d_max", "T_d_max", "d_min", "T_d_min", "w_max", "T_w_max", "w_at_d_min")
    out = {k: s[k] for k in keys}
    out.update(
        dx=dx,
        div=div,
        dt=r.dt,
        steps=r.n_steps,
        w_recession=s["w_recession"],
        min_pair_over_dx=s["min_pair_over_dx"],
        # per save interval (entry k ends at T[k + 1]): where in the run the closest pair occurs
        min_pair_series=(np.asarray(r.monitor["min_pair"]) / dx).tolist(),
        wall_s=wall,
        T=r.T.tolist(),
        spread=r.spread.tolist(),
        contact_width=[None if not np.isfinite(v) else float(v) for v in r.contact_width],
        warnings=r.warnings,
    )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="8e-4:1,4e-4:1,4e-4:2,4e-4:4,2.5e-4:1")
    ap.add_argument("--set", action="append", default=[], help="SolverConfig KEY=VALUE")
    ap.add_argument("--tag", default="no-slip")
    ap.add_argument("--out", default="benchmarks/results/contact_line")
    a = ap.parse_args()
    solver = {}
    for it in a.set:
        k, v = it.split("=", 1)
        if k not in SOLVER_CHOICES:
            raise SystemExit(f"unknown --set key {k!r}; valid: {sorted(SOLVER_CHOICES)}")
        typ = SOLVER_CHOICES[k]
        solver[k] = v.lower() in ("1", "true", "yes") if typ is bool else typ(v)
    old = {}
    if os.path.exists(a.out + ".json"):
        with open(a.out + ".json") as fh:
            old = json.load(fh)
    command = "python " + " ".join(sys.argv)
    doc = {
        "commands": old.get("commands", []) + [command],
        "machine": platform.processor() or platform.machine(),
        "case": "validation: Re 5, Wi 1, beta 0.1, T 0..6, float64, save every 0.05",
        "runs": dict(old.get("runs", {})),
    }
    for item in a.runs.split(","):
        dx_s, div_s = item.split(":")
        dx, div = float(dx_s), float(div_s)
        key = f"{a.tag} dx={dx:g} div={div:g}"
        if key in doc["runs"] and doc["runs"][key].get("solver") == solver:
            r = doc["runs"][key]
        else:
            try:
                r = one(dx, div, solver)
            except SimulationError as e:  # recorded, and the other runs go on
                r = {"dx": dx, "div": div, "failed": True, "error": str(e)}
            r["solver"] = solver
            r["tag"] = a.tag
            doc["runs"][key] = r
            with open(a.out + ".json", "w") as fh:
                json.dump(doc, fh, indent=1)
        if r.get("failed"):
            print(f"{key}: FAILED: {r['error']}", flush=True)
            continue
        print(
            f"{key}: d_max {r['d_max']:.4f} d_min {r['d_min']:.4f} (T {r['T_d_min']:.2f}) "
            f"w_max {r['w_max']:.4f} (T {r['T_w_max']:.2f}) w(T_dmin) {r['w_at_d_min']:.4f} "
            f"recession {r['w_recession']:.4f} min pair {r['min_pair_over_dx']:.3f} dx "
            f"dt {r['dt']:.3g} steps {r['steps']} {r['wall_s']:.0f} s",
            flush=True,
        )
    with open(a.out + ".json", "w") as fh:
        json.dump(doc, fh, indent=1)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 4.5), layout="constrained")
    done = {k: r for k, r in doc["runs"].items() if not r.get("failed")}
    for i, (key, r) in enumerate(sorted(done.items(), key=lambda kv: -kv[1]["dx"])):
        col = f"C{i % 10}"
        T = np.array(r["T"])
        w = np.array([np.nan if v is None else v for v in r["contact_width"]])
        a0.plot(T, r["spread"], "-", color=col, label=key)
        a0.plot(T, w, ":", color=col)
        a1.plot(1e3 * r["dx"], r["w_recession"], "o", color=col, label=key)
    a0.set(xlabel="T = tV/d0", ylabel="d/d0 (solid), contact width w/d0 (dotted)")
    a0.set_title("validation case: spreading width and wetted footprint")
    a0.legend(fontsize=7)
    a1.set(xlabel="dx [mm]", ylabel="w_max - min w after it", title="contact-line recession")
    a1.set_xlim(left=0)
    a1.set_ylim(bottom=0)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=7)
    fig.savefig(a.out + ".png", dpi=100)
    print("wrote", a.out + ".json")


if __name__ == "__main__":
    main()
