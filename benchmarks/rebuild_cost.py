"""Cost of one neighbour-list rebuild of the half drop, for the list variants that decide it.

    python benchmarks/rebuild_cost.py [--dx 4e-4] [--repeats 30] [--tag TAG]

On the spreading state of `step_speed.py` (the half drop with mirror images, Δx = 4e-4 m, float64,
the drop defaults), each list is rebuilt in its own buffers (`force_rebuild`'s trick) for:

* jax-md's own `Dense` list over the 2N points (the N real particles and all N mirror images,
  so 2N rows), with jax-md's periodic metric (the solver until session 7) and with the
  free-space metric (the solver in sessions 7–16: the drop's box is not periodic, so the two
  give the same pairs);
* the solver's list since session 17 (`neighbours.neighbour_fns`, `_real_rows_fns`): the same
  2N points and cell list, only the N rows of the real particles (with the wall–wall mask,
  which the jax-md variants here do not apply);
* jax-md's list over only the images within r_cut + skin of the mirror plane (N + band
  points; not implemented in the solver: it would need the band's particle indices carried
  with the list).

Rebuilds are timed in interleaved rounds (one of each per round), medians. Writes
``benchmarks/results/rebuild_cost[_TAG].json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=4e-4)
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--tag", default="")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    from jax_md import partition, space

    sys.path.insert(0, str(Path(__file__).parent))
    from step_speed import drop_case

    from vesph_jax.neighbours import force_rebuild, list_positions, neighbour_fns

    r = drop_case(args.dx, jnp.float64, 20, 600, 1, parts=False, solver={"mirror_x": True})
    st, _, cfg, _, _ = r["_state"]
    n = st.n
    pos_all = list_positions(st.x, st.y, cfg)
    band = np.asarray(st.x) < cfg.r_cut + cfg.skin * cfg.dx
    pos_band = jnp.concatenate([pos_all[:n], pos_all[n:][band]])
    box = jnp.asarray(cfg.box, jnp.float32)
    metrics = {"periodic": space.periodic(box)[0], "free": space.free()[0]}
    variants = {
        "2N points, periodic metric": (pos_all, "periodic"),
        "2N points, free metric (the solver, sessions 7-16)": (pos_all, "free"),
        "N + band points, periodic metric": (pos_band, "periodic"),
        "N + band points, free metric": (pos_band, "free"),
    }
    progs = {}
    solver_list = neighbour_fns(cfg, n).allocate(pos_all)
    f = jax.jit(lambda nb, p: force_rebuild(nb, p, cfg).idx)
    jax.block_until_ready(f(solver_list, pos_all))
    progs["N real rows over 2N points (the solver since session 17)"] = (f, solver_list, pos_all)
    for name, (pos, metric) in variants.items():
        fns = partition.neighbor_list(
            metrics[metric],
            box,
            r_cutoff=cfg.r_cut,
            dr_threshold=cfg.skin * cfg.dx,
            capacity_multiplier=cfg.capacity_multiplier,
            format=partition.Dense,
        )
        nb = fns.allocate(pos)
        f = jax.jit(
            lambda nb, p: dataclasses.replace(nb, reference_position=p + 0.5 * box).update(p).idx
        )
        jax.block_until_ready(f(nb, pos))
        progs[name] = (f, nb, pos)
    times = {k: [] for k in progs}
    for _ in range(args.repeats):
        for name, (f, nb, pos) in progs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(nb, pos))
            times[name].append(time.perf_counter() - t0)
    out = {
        "command": " ".join(["rebuild_cost.py"] + (argv or sys.argv[1:])),
        "device": str(jax.devices()[0]),
        "jax": jax.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "dx": args.dx,
        "n_real": int(n),
        "n_band_images": int(band.sum()),
        "rebuild_ms": {k: 1e3 * statistics.median(v) for k, v in times.items()},
        "capacity": {k: int(p[1].idx.shape[1]) for k, p in progs.items()},
        "rows": {k: int(p[1].idx.shape[0]) for k, p in progs.items()},
    }
    for k, v in out["rebuild_ms"].items():
        print(f"{k:58s} {v:7.2f} ms (K = {out['capacity'][k]})", flush=True)
    name = f"rebuild_cost_{args.tag}.json" if args.tag else "rebuild_cost.json"
    path = Path(__file__).parent / "results" / name
    path.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
