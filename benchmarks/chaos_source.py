"""Where the drop's run-to-run scatter comes from: the growth of a tiny initial perturbation.

    python benchmarks/chaos_source.py --variants default no_anticlump --t-end 6
    python benchmarks/chaos_source.py --variants wendland_no_anticlump --eps 0 --dt-b paper
    python benchmarks/chaos_source.py --dt-a 2e-6 --dt-b 2e-6 --t-end 2
    python benchmarks/chaos_source.py --report

The validation case (Re = 5, Wi = 1, β = 0.1, Δx = 4e-4 unless `--dx`, the drop defaults,
float64, the automatic Δt) scatters from run to run: 1e-4 Δx of noise on the initial lattice moves d_min
by ±1.9 % (95 %, `perturbation_sensitivity.py`), so the issue's "within 0.5 % of the fixed-Δt
result" can only be judged on ensemble means. This script finds which part of the method
amplifies the noise. For each named variant (`VARIANTS`: solver overrides, or shifting off) it runs the exact lattice
and the lattice perturbed by N(0, (ε Δx)²), ε = 1e-9 by default (`perturbation_sensitivity.py`'s
noise, `--seed`), and records the RMS distance between the same particles of the two runs at the
save times, in units of Δx, with each run's d_max, d_min and closest pair. With `--eps 0
--dt-b paper` the second run is the exact lattice at the paper's Δt = 1e-6 s instead: the
distance and the diagnostics of the two then measure the time step's effect alone. With
`--dt-a X --dt-b X` both runs take the time step X: how the growth rate of the distance
changes with X tells a discrete instability of the step (it weakens as Δt → 0) from the
chaos of the equations in continuous time (it does not).

A run whose equations are smooth in the positions amplifies ε by a modest factor (the drift
of the two runs grows like the flow's own strain); a switch or a stiff repulsion that the
perturbation tips one way or the other makes the distance jump to a fraction of Δx (then
the two runs are different samples of one ensemble, and so are runs at two Δt).

Appends one record per variant to `benchmarks/results/chaos_source.json`.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "chaos_source.json"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from records import append_record  # noqa: E402

#: the variants: name -> (solver overrides, scene overrides, shifting on)
VARIANTS = {
    "default": ({}, {}, True),
    "no_shifting": ({}, {}, False),
    "no_anticlump": ({"shift_anticlump": 0.0}, {}, True),
    "anticlump_0.1": ({"shift_anticlump": 0.1}, {}, True),
    "no_band": ({"shift_band": False}, {}, True),
    "no_artificial_stress": ({"artificial_stress": False}, {}, True),
    # the suction and adhesion parts of the wall as is (not its mirrored normal ghost velocity)
    "wall_suction_adhesion": ({"wall_suction": True, "wall_adhesion": True}, {}, True),
    "shift_cap_1": ({"shift_cap": 1.0}, {}, True),
    "absolute_speed": ({"shift_velocity": "absolute"}, {}, True),
    "end_scheme": ({"time_scheme": "end"}, {}, True),
    "wendland": ({"kernel": "wendland_c2"}, {}, True),
    "wendland_no_anticlump": ({"kernel": "wendland_c2", "shift_anticlump": 0.0}, {}, True),
    "excess_anticlump": ({"shift_anticlump_form": "excess"}, {}, True),
    "wendland_excess_anticlump": (
        {"kernel": "wendland_c2", "shift_anticlump_form": "excess"},
        {},
        True,
    ),
    "wendland_excess_anticlump_0.3": (
        {"kernel": "wendland_c2", "shift_anticlump_form": "excess", "shift_anticlump": 0.3},
        {},
        True,
    ),
    # the shift's speed at the step's midpoint v^{n+½} (`SolverConfig.shift_speed_time`)
    "midpoint_speed": ({"shift_speed_time": "midpoint"}, {}, True),
    # the close-pair repulsion as a force (`SolverConfig.pair_repulsion`) instead of the
    # shift's anti-clumping term, or beside a weak one
    "repulsion_1": ({"shift_anticlump": 0.0, "pair_repulsion": 1.0}, {}, True),
    "repulsion_0.3": ({"shift_anticlump": 0.0, "pair_repulsion": 0.3}, {}, True),
    "repulsion_1_r0.5": (
        {"shift_anticlump": 0.0, "pair_repulsion": 1.0, "pair_repulsion_radius": 0.5},
        {},
        True,
    ),
    "repulsion_3_r0.65": (
        {"shift_anticlump": 0.0, "pair_repulsion": 3.0, "pair_repulsion_radius": 0.65},
        {},
        True,
    ),
    "repulsion_0.3_anticlump_0.05": ({"shift_anticlump": 0.05, "pair_repulsion": 0.3}, {}, True),
    "wendland_repulsion_1_r0.5": (
        {
            "kernel": "wendland_c2",
            "shift_anticlump": 0.0,
            "pair_repulsion": 1.0,
            "pair_repulsion_radius": 0.5,
        },
        {},
        True,
    ),
}
#: the times (units of d₀/V) at which the distance is reported (first contact is T ≈ 1.3)
REPORT_T = (1.4, 1.6, 1.8, 2.0, 2.4, 3.0, 4.0, 5.0, 6.0)


def run_pair(
    name: str,
    t_end: float,
    eps: float,
    save_every: float,
    dt_b: str | float = "auto",
    seed: int = 0,
    dx: float = 4e-4,
    dt_a: str | float = "auto",
) -> dict:
    """The exact lattice at `dt_a` against the lattice perturbed by `eps` at `dt_b` ("auto",
    "paper" or seconds; with dt_b ≠ dt_a, eps = 0 compares two Δt)."""
    from drop_convergence import perturbed_lattice
    from perturbation_sensitivity import code_version

    from vesph_jax.drop_run import RunOptions, run_drop

    solver, scene, shifting = VARIANTS[name]
    runs, fields = [], []
    for e, dt in ((0.0, dt_a), (eps, dt_b)):
        t0 = time.perf_counter()
        with perturbed_lattice(e, seed):
            r = run_drop(
                RunOptions(
                    dx=dx,
                    precision="float64",
                    t_end=t_end,
                    save_every=save_every,
                    dt=dt,
                    shifting=shifting,
                    solver=dict(solver),
                    scene=dict(scene),
                )
            )
        s = {
            k: (v if not isinstance(v, float) or np.isfinite(v) else None)
            for k, v in r.summary.items()
        }
        runs.append(
            dict(
                eps=e,
                dt_policy=dt,
                d_max=s["d_max"],
                T_d_max=s["T_d_max"],
                d_min=s.get("d_min"),
                T_d_min=s.get("T_d_min"),
                min_pair_over_dx=s["min_pair_over_dx"],
                n_steps=r.n_steps,
                dt=r.dt,
                wall_s=time.perf_counter() - t0,
            )
        )
        fields.append((np.asarray(r.T), np.asarray(r.fields["x"]), np.asarray(r.fields["y"])))
    (T, x0, y0), (T1, x1, y1) = fields
    if T.shape != T1.shape or not np.allclose(T, T1, rtol=0, atol=1e-9) or x0.shape != x1.shape:
        raise RuntimeError(f"{name}: the two runs saved at different times or particle counts")
    # over the real half and its images alike: an image's distance is its particle's
    rms = np.sqrt(np.mean((x0 - x1) ** 2 + (y0 - y1) ** 2, axis=1)) / dx
    return dict(
        variant=name,
        solver=solver,
        scene=scene,
        shifting=shifting,
        eps=eps,
        seed=seed,
        dt_a=dt_a,
        dt_b=dt_b,
        dx=dx,
        t_end=t_end,
        T=[float(t) for t in T],
        rms_over_dx=[float(v) if np.isfinite(v) else None for v in rms],
        runs=runs,
        commit=code_version(),
        script_sha256=hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16],
        command="python benchmarks/chaos_source.py " + " ".join(sys.argv[1:]),
    )


def _at(rec: dict, t: float) -> float:
    T = np.asarray(rec["T"])
    i = int(np.argmin(np.abs(T - t)))
    v = rec["rms_over_dx"][i] if abs(T[i] - t) < 1e-6 else None
    return float("nan") if v is None else v


def _dt_label(dt: str | float) -> str:
    return dt if isinstance(dt, str) else f"{dt:.4g} s"


def report(records: list[dict]) -> str:
    head = "| variant | " + " | ".join(f"T = {t:g}" for t in REPORT_T)
    head += " | d_max | d_min | closest pair (Δx) |"
    lines = [head, "| --- " * (len(REPORT_T) + 4) + "|"]
    for rec in records:
        label = rec["variant"]
        if rec.get("dx", 4e-4) != 4e-4:
            label += f", Δx = {rec['dx']:g}"
        if "error" in rec:
            lines.append(f"| {label} | failed: {rec['error']} |")
            continue
        dt_a = rec.get("dt_a", "auto")
        if rec.get("dt_b", "auto") != dt_a:
            label += f" ({_dt_label(dt_a)} vs {_dt_label(rec['dt_b'])}, ε = {rec['eps']:g})"
        elif dt_a != "auto":
            label += (
                f" (both at Δt = {_dt_label(dt_a)}, ε = {rec['eps']:g}, seed {rec.get('seed', 0)})"
            )
        elif rec["eps"] != 1e-9 or rec.get("seed", 0):
            label += f" (ε = {rec['eps']:g}, seed {rec.get('seed', 0)})"
        cells = [f"{_at(rec, t):.1e}" if np.isfinite(_at(rec, t)) else "" for t in REPORT_T]
        r0, r1 = rec["runs"]
        for k, fmt in (("d_max", ".4f"), ("d_min", ".4f"), ("min_pair_over_dx", ".3f")):
            a, b = r0.get(k), r1.get(k)
            cells.append("" if a is None or b is None else f"{a:{fmt}} / {b:{fmt}}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    from vesph_jax.cli import _dt_arg  # `vesph run --dt`'s parser (auto, paper or seconds)

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=["default"])
    ap.add_argument("--t-end", type=float, default=6.0)
    ap.add_argument("--eps", type=float, default=1e-9, help="noise in units of Δx")
    ap.add_argument(
        "--dt-b",
        type=_dt_arg,
        default="auto",
        help="Δt of the second run: auto, paper or seconds (with --eps 0 and --dt-b ≠ --dt-a: "
        "two Δt compared)",
    )
    ap.add_argument(
        "--dt-a",
        type=_dt_arg,
        default="auto",
        help="Δt of the first run (the exact lattice): auto, paper or seconds",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the noise")
    ap.add_argument("--dx", type=float, default=4e-4, help="particle spacing [m]")
    ap.add_argument("--save-every", type=float, default=0.1)
    ap.add_argument("--report", action="store_true", help="print the table of the records")
    args = ap.parse_args()
    if args.report:
        print(report(json.loads(OUT.read_text()) if OUT.exists() else []))
        return
    if not 0 <= args.eps < 0.1 or (args.eps == 0 and args.dt_b == args.dt_a):
        ap.error(
            f"--eps must be in (0, 0.1) (units of Δx; 0 only with --dt-b ≠ --dt-a), got {args.eps}"
        )
    for flag, v in (("--dt-a", args.dt_a), ("--dt-b", args.dt_b)):
        if isinstance(v, float) and not (math.isfinite(v) and v > 0):
            ap.error(f"{flag} must be auto, paper or a time step > 0 [s], got {v!r}")
    for name in args.variants:
        try:
            rec = run_pair(
                name,
                args.t_end,
                args.eps,
                args.save_every,
                args.dt_b,
                args.seed,
                args.dx,
                args.dt_a,
            )
        except Exception as exc:  # a detected failure is a result of the variant, not the end
            rec = dict(
                variant=name,
                eps=args.eps,
                seed=args.seed,
                dt_a=args.dt_a,
                dt_b=args.dt_b,
                error=str(exc),
            )
        append_record(OUT, rec)  # two processes may append to the same file
        print(report([rec]).splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
