"""What the wall rows that no fluid particle reaches cost the drop step (issue 5's wall lever).

    python benchmarks/wall_rows.py [--dx 4e-4] [--half-widths 3 1.5] [--repeats 15] [--tag TAG]
    python benchmarks/wall_rows.py --windows 0 0.5 [--repeats 21] [--tag TAG]

The half drop (mirror images, the drop's default) on `step_speed.py`'s spreading state, float64,
with the wall spanning |x| ≤ W d₀ for each W of `--half-widths` (every wall row read:
`wall_row_window=0`, as in session 18; the default W = 3; a narrower
wall has fewer wall particles, all other particles and pairs the same as long as the drop does
not reach the wall's end). It counts the wall rows that hold a fluid neighbour at the timed
state and times the whole step of each W in interleaved rounds (`step_speed._interleaved`),
plus wall passes a and b jitted alone. The step with the narrower wall bounds from above what
compacting the wall rows to the reached ones (a static wall, a list of active rows) could save:
compaction would add its own gather and scatter. The states differ only in their wall, and
with it the neighbour list's padding and the order of sums: the runs are not bit-identical.
With `--windows F …` it instead compares values of `SolverConfig.wall_row_window` on the
default wall (0: the wall passes read every wall row; the drop default 0.5: windows of 25 % and
50 % of the rows, holding the reached ones): the same particles and list, results equal to
round-off (`tests/test_pair_layouts.py`).
Writes `benchmarks/results/wall_rows_TAG.json`.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import step_speed as ss  # noqa: E402

OUT = Path(__file__).resolve().parent / "results"


def active_wall_rows(case) -> int:
    from vesph_jax.equations import list_size

    st, _, cfg, _, _ = case["_state"]
    f, (st0, nbrs, _) = case["_timer"]
    idx = nbrs.idx
    nf, n = cfg.n_fluid, st.n
    return int(jnp.sum(idx[nf:n, 0] < list_size(n, cfg)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=4e-4)
    ap.add_argument("--half-widths", type=float, nargs="+", default=[3.0, 1.5])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm-steps", type=int, default=600)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--windows", type=float, nargs="+", default=None)
    ap.add_argument("--tag", default="")
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    cases = []
    variants = (
        [(3.0, f) for f in a.windows]
        if a.windows is not None
        else [(w, None) for w in a.half_widths]
    )
    for w, f in variants:
        # the half-width mode times every wall row (as session 18 did, before the window)
        solver = {"mirror_x": True, "wall_row_window": 0.0 if f is None else f}
        c = ss.drop_case(
            a.dx,
            jnp.float64,
            a.steps,
            a.warm_steps,
            3,
            parts=True,
            solver=solver,
            scene_kw={"wall_half_width": w},
        )
        c["wall_half_width"] = w
        c["wall_row_window"] = c["_state"][2].wall_row_window
        c["active_wall_rows"] = active_wall_rows(c)
        cases.append(c)
    rounds = ss._interleaved(cases, a.repeats)
    base = cases[0]
    rows = []
    for c, ts in zip(cases, rounds, strict=True):
        parts = c["parts_ms"]
        row = {
            "wall_half_width": c["wall_half_width"],
            "wall_row_window": c["wall_row_window"],
            "wall_rows_read": c["wall_rows_read"],
            "n_fluid": c["n_fluid"],
            "n_wall": c["n_wall"],
            "active_wall_rows": c["active_wall_rows"],
            "step_ms": c["step_ms"],
            "step_over_default": c["step_ms"] / base["step_ms"],
            "round_ms": [1e3 * t / c["steps"] for t in ts],
            "wall_pass_a_ms": parts["wall pass a (window + ghost velocity)"],
            "wall_pass_b_ms": parts["wall pass b (pressure, stress)"],
            "rebuild_ms": parts["neighbour rebuild"],
            "rebuilds_in_timed_steps": c["rebuilds_in_timed_steps"],
        }
        rows.append(row)
        print(
            f"W = {row['wall_half_width']:g} d0, window {row['wall_row_window']:g}: N_f "
            f"{row['n_fluid']}, N_w {row['n_wall']} ({row['active_wall_rows']} reached, "
            f"{row['wall_rows_read']} read), step {row['step_ms']:.3f} ms "
            f"({row['step_over_default']:.3f} x the default), wall a {row['wall_pass_a_ms']:.3f} "
            f"ms, wall b {row['wall_pass_b_ms']:.3f} ms, rebuild {row['rebuild_ms']:.3f} ms"
        )
    out = OUT / f"wall_rows{'_' + a.tag if a.tag else ''}.json"
    out.write_text(
        json.dumps(
            {
                "command": "python benchmarks/wall_rows.py " + " ".join(argv or sys.argv[1:]),
                "machine": platform.platform(),
                "jax": jax.__version__,
                "device": str(jax.devices()[0]),
                "dx": a.dx,
                "steps": a.steps,
                "repeats": a.repeats,
                "rows": rows,
            },
            indent=1,
        )
        + "\n"
    )
    print("wrote", out)


if __name__ == "__main__":
    main()
