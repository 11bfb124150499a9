"""Where and when does the drop's closest fluid pair occur?

    python benchmarks/closest_pair.py --dx 2.5e-4 --tag base25
    python benchmarks/closest_pair.py --dx 2.5e-4 --set shift_velocity=relative_max --tag rmax25

The recorded (float64, JSON) form of `drop_probe.py`'s closest-pair column.
Runs the validation case (the drop defaults, float64, saves every 0.05 d₀/V as in
`drop_convergence.py`, so the same Δt as its ladder) and records, per save interval, the run's
closest fluid–fluid pair (the solver's monitor, over every step of the interval) and, at every
save, the closest pair among the saved positions with its location (x, y in units of Δx; x is
the distance from the symmetry axis, y from the wall's surface), the two particles' free-surface
flags and `n_below_06`, the number of particles whose nearest neighbour is closer than 0.6 Δx.
The saved fields hold the whole drop (the simulated half and its mirror images), so one isolated
pair and its image give 4, and x is signed (the reported particle is the first of the closest
pair found, at x > 0 when the pair is real–real). Writes ``benchmarks/results/closest_pair_<tag>.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def snapshot_pairs(x, y, surface, dx, near=0.6):
    """The closest pair of one save (positions [m]) and how many particles have a neighbour
    closer than `near` Δx; also `drop_probe.py`'s per-save line."""
    from scipy.spatial import cKDTree  # scipy comes with jax

    pts = np.stack([x, y], 1)
    d, j = cKDTree(pts).query(pts, k=2)
    i = int(np.argmin(d[:, 1]))
    jj = int(j[i, 1])
    return dict(
        dmin=float(d[i, 1] / dx),
        xi=float(x[i] / dx),
        yi=float(y[i] / dx),
        xj=float(x[jj] / dx),
        yj=float(y[jj] / dx),
        si=int(surface[i]),
        sj=int(surface[jj]),
        n_near=int((d[:, 1] < near * dx).sum()),
    )


def snap(t, c):
    """One save's record in the JSON (`n_below_06`: `n_near` at the default 0.6 Δx)."""
    c["n_below_06"] = c.pop("n_near")
    return {"T": t, **c}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=2.5e-4)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--tag", required=True)
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from vesph_jax.cli import parse_settings
    from vesph_jax.drop_run import RunOptions, run_drop

    scene_set, solver, run_set = parse_settings(args.set)
    if scene_set or run_set:
        ap.error("--set takes solver keys only")
    opts = RunOptions(dx=args.dx, precision="float64", save_every=0.05, solver=solver)
    t0 = time.perf_counter()
    r = run_drop(opts)
    wall = time.perf_counter() - t0
    f = r.fields
    x, y = np.asarray(f["x"]), np.asarray(f["y"])
    surface = np.asarray(f["surface"])
    out = {
        "command": "python benchmarks/closest_pair.py " + " ".join(argv or []),
        "dx": args.dx,
        "solver": solver,
        "summary": {k: v for k, v in r.summary.items() if isinstance(v, (int, float, bool))},
        "wall": wall,
        "T": r.T.tolist(),
        # entry k: the interval that ends at T[k + 1]
        "min_pair_series": (np.asarray(r.monitor["min_pair"]) / args.dx).tolist(),
        "snap": [
            snap(float(r.T[k]), snapshot_pairs(x[k], y[k], surface[k], args.dx))
            for k in range(len(r.T))
        ],
    }
    path = RESULTS / f"closest_pair_{args.tag}.json"
    path.write_text(json.dumps(out, indent=1))
    s = out["summary"]
    print(
        f"{args.tag}: d_max {s['d_max']:.4f} d_min {s['d_min']:.4f} closest pair "
        f"{s['min_pair_over_dx']:.3f} dx ({wall:.0f} s)"
    )
    mp = np.asarray(out["min_pair_series"])
    for k in np.argsort(mp)[:3]:
        print(f"  interval ending T = {r.T[k + 1]:.2f}: {mp[k]:.3f} dx")
    for snap in out["snap"]:
        if snap["dmin"] < 0.56:
            print(
                "  save", {k: round(v, 2) if isinstance(v, float) else v for k, v in snap.items()}
            )


if __name__ == "__main__":
    main()
