"""A quick probe of one drop-impact run: per save time d, h, the closest fluid pair and where it is.

    python benchmarks/drop_probe.py T_END [KEY=VALUE ...] [OUT.npz]
    RE=0.2 python benchmarks/drop_probe.py 5 wall_suction=false wall_normal_ghost=free \\
        wall_adhesion=false probe.npz

float32, save every 0.05 d0/V; KEY=VALUE are scene or solver choices (as `vesph run --set`), the
environment variable RE sets Re (default 5). Prints the diagnostics summary and, per save time,
d(T), h(T), the smallest nearest-neighbour distance / dx with its position, the number of
particles closer than 0.5 dx to a neighbour and the lowest particle's height; with OUT.npz saves
x, y, vx, vy, rho, txx and the surface flags for plotting. The "scratch" rows of
`benchmarks/results/README.md` were made with it.
"""

import os
import sys

import numpy as np
from closest_pair import snapshot_pairs  # the sibling script (sys.path[0])

from vesph_jax.drop_run import SCENE_CHOICES, RunOptions, run_drop


def _value(v):
    low = v.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(v)
    except ValueError:
        return v


def main(argv):
    t_end = float(argv[0])
    kv = dict(a.split("=", 1) for a in argv[1:] if "=" in a)
    out = next((a for a in argv[1:] if a.endswith(".npz")), None)
    solver = {k: _value(v) for k, v in kv.items()}
    scene = {k: solver.pop(k) for k in list(solver) if k in SCENE_CHOICES}
    opts = RunOptions(
        re=float(os.environ.get("RE", 5)),
        t_end=t_end,
        save_every=0.05,
        precision="float32",
        solver=solver,
        scene=scene,
    )
    r = run_drop(opts)
    print(r.summary, r.timing)
    X, Y = r.fields["x"], r.fields["y"]
    dx = r.scene.dx
    for k in range(len(r.T)):
        c = snapshot_pairs(X[k], Y[k], r.fields["surface"][k], dx, near=0.5)
        print(
            f"T={r.T[k]:.2f} d={r.spread[k]:.3f} h={r.height[k]:.4f} minpair={c['dmin']:.3g} "
            f"at x={c['xi'] * dx / r.scene.d0:.3f} y={c['yi']:.2f}dx n<0.5dx={c['n_near']} "
            f"ymin={Y[k].min() / dx:.2f}dx"
        )
    if out:
        f = r.fields
        np.savez(
            out,
            X=X,
            Y=Y,
            T=r.T,
            txx=f["txx"],
            rho=f["rho"],
            vx=f["vx"],
            vy=f["vy"],
            surf=f["surface"],
        )


if __name__ == "__main__":
    main(sys.argv[1:])
