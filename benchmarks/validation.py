"""Drop-impact validation runs (physics-spec §7): the validation case and the Re sweep.

    python benchmarks/validation.py --case validation --dx 4e-4
    python benchmarks/validation.py --case re_sweep --dx 4e-4
    python benchmarks/validation.py --case validation --dx 4e-4 --set wall_continuity=wall

Writes `benchmarks/results/<case>_dx<dx>[_<tag>].json` with, per run, the diagnostics summary
(d_max, d_min, h_max, min pair distance / Δx, max Mach, ...), Δt and its active limit, step count,
wall times (compile separate from run) and the command line; a failed run records its cause, step
and time instead of numbers.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

REFERENCES = {
    "validation": {
        "d_max": {"paper": 2.195, "Fang2006": 2.275, "Oishi2012": 2.206},
        "d_min": {"paper": 1.736, "Fang2006": 1.751, "Oishi2012": 1.833},
        "acceptance": {"d_max": [2.15, 2.30], "d_min": [1.70, 1.85]},
    },
    "re_sweep": {"h_max_paper": {"2": 0.0, "1": 0.077, "0.5": 0.120, "0.2": 0.162}},
}


def _parse_set(items):
    from vesph_jax.drop_run import RUN_CHOICES, SCENE_CHOICES, SOLVER_CHOICES

    scene, solver, run = {}, {}, {}
    for it in items:
        k, v = it.split("=", 1)
        for table, out in ((SCENE_CHOICES, scene), (SOLVER_CHOICES, solver), (RUN_CHOICES, run)):
            if k in table:
                typ = table[k]
                out[k] = (v.lower() in ("1", "true", "yes")) if typ is bool else typ(v)
                break
        else:
            raise SystemExit(f"unknown --set key {k!r}")
    return scene, solver, run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=["validation", "re_sweep"], default="validation")
    ap.add_argument("--dx", type=float, default=4e-4)
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--dt", default="auto", help="auto, paper (1e-6 s) or seconds")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--tag", default="")
    ap.add_argument(
        "--re",
        type=float,
        nargs="+",
        default=[2.0, 1.0, 0.5, 0.2],
        help="Reynolds numbers of --case re_sweep (default: the paper's 2 1 0.5 0.2)",
    )
    args = ap.parse_args(argv)
    from vesph_jax.drop_run import RunOptions, run_drop
    from vesph_jax.integrator import SimulationError

    scene, solver, run = _parse_set(args.set)
    if args.case == "validation":
        cases = [dict(re=5.0, wi=1.0, beta=0.1, t_end=args.t_end or 6.0)]
    else:
        cases = [dict(re=re, wi=1.0, beta=0.1, t_end=args.t_end or 8.0) for re in args.re]
    out = {
        "command": " ".join([sys.executable, *sys.argv]),
        "machine": platform.platform(),
        "references": REFERENCES[args.case],
        "runs": [],
    }
    for c in cases:
        dt = args.dt if args.dt in ("auto", "paper") else float(args.dt)
        opts = RunOptions(
            dx=args.dx, precision=args.precision, dt=dt, scene=scene, solver=solver, **c, **run
        )
        t0 = time.perf_counter()
        try:
            res = run_drop(opts)
            rec = {
                "case": c,
                "ok": True,
                "summary": res.summary,
                "dt": res.dt,
                "dt_info": res.dt_info,
                "n_steps": res.n_steps,
                "timing": res.timing,
                "warnings": res.warnings,
                "series": {
                    "T": res.T.tolist(),
                    "spread": res.spread.tolist(),
                    "height": res.height.tolist(),
                },
            }
        except SimulationError as e:
            rec = {"case": c, "ok": False, "error": str(e), "step": e.step, "time": e.time}
        rec["wall_total"] = time.perf_counter() - t0
        print(json.dumps({k: v for k, v in rec.items() if k != "series"}, default=str), flush=True)
        out["runs"].append(rec)
    res_dir = Path(__file__).parent / "results"
    res_dir.mkdir(exist_ok=True)
    name = f"{args.case}_dx{args.dx:g}" + (f"_{args.tag}" if args.tag else "")
    (res_dir / f"{name}.json").write_text(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
