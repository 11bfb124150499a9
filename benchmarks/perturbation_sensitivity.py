"""Sensitivity of the drop-impact diagnostics to a tiny perturbation of the initial lattice.

    python benchmarks/perturbation_sensitivity.py --eps 1e-6 --seeds 0 1 2
    python benchmarks/perturbation_sensitivity.py --eps 1e-6 --seeds 0 --no-mirror
    python benchmarks/perturbation_sensitivity.py --eps 1e-6 --seeds 0 1 --dt paper
    python benchmarks/perturbation_sensitivity.py --eps 1e-6 --seeds 0 --dt 5.2083e-6
    python benchmarks/perturbation_sensitivity.py --eps 1e-4 --seeds 0 1 --solver shift_cap=1.0
    python benchmarks/perturbation_sensitivity.py --eps 1e-4 --seeds 0 1 --chunk-steps 234
    python benchmarks/perturbation_sensitivity.py --report cd728ff 1e95eb4   # ensemble table only

Each run is the validation case (Re = 5, Wi = 1, β = 0.1, Δx = 4e-4 m, T to 6, the drop defaults)
with Gaussian noise of standard deviation ε Δx added to every fluid particle's initial x and y
(seeded; with mirror symmetry only the real half is drawn, so the noise is symmetric; with
`--no-mirror` the whole drop is perturbed, asymmetrically). ε = 0 is the exact lattice. Appends
one JSON record per run (d_max, d_min, their times, min pair distance, steps, timing, the command)
to `benchmarks/results/perturbation_sensitivity.json`.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).parent / "results" / "perturbation_sensitivity.json"


def run(
    eps: float,
    seed: int,
    *,
    mirror: bool,
    precision: str,
    dt: str,
    dx: float,
    solver: dict | None = None,
    chunk_steps: int = 2000,
) -> dict:
    from drop_convergence import perturbed_lattice  # the sibling script (sys.path[0])

    from vesph_jax.drop_run import RunOptions, run_drop

    dt_opt = dt if dt in ("auto", "paper") else float(dt)
    with perturbed_lattice(eps, seed):
        r = run_drop(
            RunOptions(
                dx=dx,
                precision=precision,
                dt=dt_opt,
                solver={"mirror_x": mirror, **(solver or {})},
                chunk_steps=chunk_steps,
            )
        )
    s = r.summary
    return dict(
        eps=eps,
        seed=seed,
        mirror_x=mirror,
        precision=precision,
        dt_policy=dt,
        dt=r.dt,
        dx=dx,
        solver=solver or {},
        chunk_steps=chunk_steps,
        # what ran: save intervals per compiled chunk (at least one, whatever chunk_steps)
        chunk_saves=max(1, chunk_steps // r.dt_info["steps_per_save"]),
        n_steps=r.n_steps,
        d_max=s["d_max"],
        T_d_max=s["T_d_max"],
        d_min=s["d_min"],
        T_d_min=s["T_d_min"],
        min_pair_over_dx=s["min_pair_over_dx"],
        timing=r.timing,
    )


def code_version() -> str:
    """`git describe --always --dirty` of the checkout ("" without git): the code that ran.
    Records of different commits differ at round-off, which moves d_min."""
    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=OUT.parent,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:  # no git on this machine
        return ""


def mean_se_sd(values: list) -> str:
    """ "mean ± standard error (standard deviation)" of a sample, 4 decimals."""
    sd = statistics.stdev(values) if len(values) > 1 else float("nan")
    return f"{statistics.fmean(values):.4f} ± {sd / math.sqrt(len(values)):.4f} ({sd:.4f})"


def report(records: list, commits: list[str]) -> str:
    """Ensemble table of the records whose commit starts with one of `commits` (the code
    versions that share today's defaults): per (precision, Δt policy, solver overrides, Δx, ε),
    n, mean ± standard error and standard deviation of d_max and d_min, the closest pair's
    range, how many runs leave the core issue's bands (d_min < 1.70, pair < 0.5 Δx), and how
    many ran from a working tree with uncommitted changes ("dirty")."""
    groups: dict = {}
    for r in records:
        if not any(str(r.get("commit", "")).startswith(c) for c in commits):
            continue
        solver = json.dumps(r.get("solver") or {})
        if r.get("chunk_steps", 2000) != 2000:  # records before session 19: the default
            solver += f" chunk_steps={r['chunk_steps']}"
        key = (r["precision"], r["dt_policy"], solver, r["dx"], r["eps"])
        groups.setdefault(key, []).append(r)
    lines = [
        "| precision | Δt | solver | Δx | ε | n | d_max mean ± s.e. (s.d.) "
        "| d_min mean ± s.e. (s.d.) | closest pair [Δx] | d_min < 1.70 | pair < 0.5 | dirty |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, rs in sorted(groups.items()):
        cols = [mean_se_sd([r[q] for r in rs]) for q in ("d_max", "d_min")]
        pairs = [r["min_pair_over_dx"] for r in rs]
        low = sum(r["d_min"] < 1.70 for r in rs)
        close = sum(p < 0.5 for p in pairs)
        # runs from a working tree with uncommitted changes (`git describe --dirty`): in these
        # files the change was the results JSON itself, which other runs were appending to
        dirty = sum(str(r.get("commit", "")).endswith("-dirty") for r in rs)
        lines.append(
            f"| {key[0]} | {key[1]} | {key[2]} | {key[3]:g} | {key[4]:g} | {len(rs)} | "
            f"{cols[0]} | {cols[1]} | {min(pairs):.3f}–{max(pairs):.3f} | {low} | {close} "
            f"| {dirty} |"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--report",
        nargs="+",
        metavar="COMMIT",
        help="no runs: the ensemble table of the records of these commits (prefixes)",
    )
    ap.add_argument("--eps", type=float, nargs="+", default=[1e-6])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--no-mirror", dest="mirror", action="store_false")
    ap.add_argument("--precision", default="float64", choices=["float32", "float64"])
    ap.add_argument("--dt", default="auto", help="auto, paper or seconds")
    ap.add_argument("--dx", type=float, default=4e-4)
    ap.add_argument(
        "--chunk-steps",
        type=int,
        default=2000,
        help="steps per compiled chunk (RunOptions.chunk_steps; the list is rebuilt per chunk)",
    )
    ap.add_argument(
        "--solver",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="SolverConfig overrides, e.g. shift_cap=1.0 (the solver keys of `vesph run --set`)",
    )
    args = ap.parse_args(argv)
    if args.chunk_steps < 1:
        ap.error(f"--chunk-steps must be a whole number of steps >= 1, got {args.chunk_steps}")
    if args.report:
        print(report(json.loads(OUT.read_text()), args.report))
        return
    from vesph_jax.cli import parse_settings

    scene_set, solver, run_set = parse_settings(args.solver)
    if scene_set or run_set:
        ap.error(f"--solver takes SolverConfig keys only, got {sorted({**scene_set, **run_set})}")
    import jax

    if args.precision == "float64":
        jax.config.update("jax_enable_x64", True)
    records = json.loads(OUT.read_text()) if OUT.exists() else []
    cmd = " ".join(["perturbation_sensitivity.py"] + (argv or sys.argv[1:]))
    commit = code_version()
    for eps in args.eps:
        for seed in args.seeds:
            rec = run(
                eps,
                seed,
                mirror=args.mirror,
                precision=args.precision,
                dt=args.dt,
                dx=args.dx,
                solver=solver,
                chunk_steps=args.chunk_steps,
            )
            rec["command"] = cmd
            rec["commit"] = commit
            print(json.dumps(rec), flush=True)
            # re-read: a run side by side may have appended since (writing `records` would drop it)
            records = json.loads(OUT.read_text()) if OUT.exists() else []
            records.append(rec)
            OUT.write_text(json.dumps(records, indent=1))


if __name__ == "__main__":
    main()
