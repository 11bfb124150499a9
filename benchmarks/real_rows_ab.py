"""The half drop's step with the solver's mirrored list against jax-md's own, side by side.

    python benchmarks/real_rows_ab.py [--dx 4e-4] [--repeats 21] [--tag TAG]

Since session 17 a mirrored scene's `Dense` list holds only the N rows of the real particles
(`neighbours._real_rows_fns`); before, it was jax-md's `partition.neighbor_list` over the same
2N points, with all 2N rows (the image rows unread). Both give the same rows [:N] entry for
entry, so the same step to the last bit (checked here on the timed states). On `step_speed.py`'s
spreading state (Δx = 4e-4 m, float64, 200 steps of `integrator.step` in a `fori_loop`), this
times three programs in interleaved rounds, one call of each per round: the step with the
solver's list, the step with jax-md's 2N-row list, and the bare two-pass Newtonian step of
`step_speed.py` (the speed issue's reference). Medians; the ratio to the bare step is per
represented fluid particle, as `step_speed.py` reports it. Writes
``benchmarks/results/real_rows_ab[_TAG].json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=4e-4)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--tag", default="")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, str(Path(__file__).parent))
    import step_speed as ss

    from vesph_jax.neighbours import jax_md_mirrored_fns, list_positions

    d = ss.drop_case(args.dx, jnp.float64, 200, 600, 1, parts=False, solver={"mirror_x": True})
    st, _, cfg, prm, dt = d["_state"]
    f_new, (st, nb_new, steps) = d["_timer"]
    nb_old = jax_md_mirrored_fns(cfg, st.n).allocate(list_positions(st.x, st.y, cfg))
    f_old, compile_old = ss._compile(ss.step_loop(prm, cfg, dt), st, nb_old, steps)
    out_new, out_old = f_new(st, nb_new, steps), f_old(st, nb_old, steps)
    identical = all(
        bool(jnp.all(a == b))
        for a, b in zip(jax.tree.leaves(out_new[0]), jax.tree.leaves(out_old[0]), strict=True)
    )
    # the bare step at the whole drop's fluid count, as `step_speed.py` sizes it (N = 1,936 at 4e-4)
    bare = ss.bare_case(2 * cfg.n_fluid, args.dx, jnp.float64, steps, 1)
    old = {"_timer": (f_old, (st, nb_old, steps)), "steps": steps, "n_fluid": cfg.n_fluid}
    old["n_fluid_represented"] = d["n_fluid_represented"]
    names = ["solver's list (N rows)", "jax-md's list (2N rows)", "bare two-pass step"]
    rounds = ss._interleaved([d, old, bare], args.repeats)
    ms = {k: c["step_ms"] for k, c in zip(names, (d, old, bare), strict=True)}
    bare_rate = bare["particle_steps_per_s"]
    ratio = {
        k: c["represented_fluid_particle_steps_per_s"] / bare_rate
        for k, c in zip(names[:2], (d, old), strict=True)
    }
    per_round = [o / n for n, o in zip(rounds[0], rounds[1], strict=True)]
    out = {
        "command": " ".join(["real_rows_ab.py"] + (argv or sys.argv[1:])),
        "device": str(jax.devices()[0]),
        "jax": jax.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "dx": args.dx,
        "n_fluid": cfg.n_fluid,
        "n_wall": cfg.n_wall,
        "bare_n": bare["n"],
        "rows": {"solver": int(nb_new.idx.shape[0]), "jax-md": int(nb_old.idx.shape[0])},
        "capacity": int(nb_new.idx.shape[1]),
        "rebuilds_in_timed_steps": {"solver": int(out_new[2]), "jax-md": int(out_old[2])},
        "identical_end_states": identical,
        "timing": f"median of {args.repeats} interleaved rounds",
        "step_ms": ms,
        "ratio_to_bare_represented": ratio,
        "old_over_new_per_round": {
            "median": statistics.median(per_round),
            "min": min(per_round),
            "max": max(per_round),
        },
        "compile_s": {"solver": d["compile_s"], "jax-md": compile_old},
    }
    for k, v in ms.items():
        r = f", {ratio[k]:.3f}x the bare step" if k in ratio else ""
        print(f"{k:26s} {v:6.3f} ms/step{r}", flush=True)
    print(
        f"identical end states: {identical}; jax-md/solver per round: "
        f"{out['old_over_new_per_round']}"
    )
    name = f"real_rows_ab_{args.tag}.json" if args.tag else "real_rows_ab.json"
    (Path(__file__).parent / "results" / name).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
