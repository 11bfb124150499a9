"""Order in Δt of the shifted drop's positions before and through first contact.

    python benchmarks/shift_time_order.py --variants default midpoint_speed no_shifting
    python benchmarks/shift_time_order.py --report

The validation case (Re = 5, Wi = 1, β = 0.1, Δx = 4e-4, float64, the half drop, the drop
defaults) from T = 0 to 1.4 (first contact is T ≈ 1.3) at Δt = Δt_auto, Δt_auto/2, Δt_auto/4,
1e-6 s and the reference 5e-7 s. For each variant it records the RMS distance (units of Δx) of
every particle from the reference run's at the save times (every 0.1 d₀/V), and the RMS
density difference (units of ρ₀). With the reference at 5e-7 s, the ratios of successive
errors over the ladder are 2.13 / 2.30 / 3.28 for order 1 and 4.0 / 4.2 / 5.8 for order 2.

Variants: `default` (the shift's speed at v^{n+1}), `midpoint_speed` (`--set
shift_speed_time=midpoint`: at v^{n+½}) and `no_shifting`. Writes
`benchmarks/results/shift_time_order.json` (one record per variant, appended under a lock).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "shift_time_order.json"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from records import append_record  # noqa: E402

#: name -> (solver overrides, shifting on)
VARIANTS = {
    "default": ({}, True),
    "midpoint_speed": ({"shift_speed_time": "midpoint"}, True),
    "no_shifting": ({}, False),
}
DT_AUTO = 8.547008547008548e-6  # the automatic Δt of the validation case at Δx = 4e-4 [s]
LADDER = (DT_AUTO, DT_AUTO / 2, DT_AUTO / 4, 1e-6)
REFERENCE = 5e-7
DX = 4e-4


def run_variant(name: str, t_end: float) -> dict:
    from perturbation_sensitivity import code_version

    from vesph_jax.drop_run import RunOptions, run_drop

    solver, shifting = VARIANTS[name]
    runs = {}
    for dt in LADDER + (REFERENCE,):
        t0 = time.perf_counter()
        r = run_drop(
            RunOptions(
                dx=DX,
                precision="float64",
                t_end=t_end,
                save_every=0.1,
                dt=dt,
                shifting=shifting,
                solver=dict(solver),
            )
        )
        runs[dt] = dict(
            T=np.asarray(r.T),
            x=np.asarray(r.fields["x"]),
            y=np.asarray(r.fields["y"]),
            rho=np.asarray(r.fields["rho"]),
            n_steps=r.n_steps,
            dt=r.dt,
            wall_s=time.perf_counter() - t0,
        )
    ref = runs[REFERENCE]
    rows = []
    for dt in LADDER:
        a = runs[dt]
        if a["x"].shape != ref["x"].shape or not np.allclose(a["T"], ref["T"], atol=1e-9):
            raise RuntimeError(f"{name}: runs at {dt} and {REFERENCE} s saved differently")
        pos = np.sqrt(np.mean((a["x"] - ref["x"]) ** 2 + (a["y"] - ref["y"]) ** 2, axis=1)) / DX
        rho = np.sqrt(np.mean((a["rho"] - ref["rho"]) ** 2, axis=1)) / 1000.0
        rows.append(
            dict(
                dt=a["dt"],
                n_steps=a["n_steps"],
                wall_s=a["wall_s"],
                rms_position_over_dx=[float(v) for v in pos],
                rms_density_over_rho0=[float(v) for v in rho],
            )
        )
    return dict(
        variant=name,
        solver=solver,
        shifting=shifting,
        t_end=t_end,
        T=[float(t) for t in ref["T"]],
        reference_dt=ref["dt"],
        reference_n_steps=ref["n_steps"],
        ladder=rows,
        commit=code_version(),
        command="python benchmarks/shift_time_order.py " + " ".join(sys.argv[1:]),
    )


def report(records: list[dict], times=(0.4, 0.8, 1.2, 1.3, 1.4)) -> str:
    lines = [
        "| variant | Δt [s] | " + " | ".join(f"T = {t:g}: x (Δx), ratio" for t in times) + " |",
        "| --- | --- | " + "--- | " * len(times),
    ]
    for rec in records:
        if "error" in rec:
            lines.append(f"| {rec['variant']} | failed: {rec['error']} |")
            continue
        T = np.asarray(rec["T"])
        idx = [int(np.argmin(np.abs(T - t))) for t in times]
        prev = None
        for row in rec["ladder"]:
            e = [row["rms_position_over_dx"][i] for i in idx]
            cells = [
                f"{v:.2e}" + ("" if prev is None else f", {p / v:.2f}")
                for v, p in zip(e, prev or e, strict=True)
            ]
            lines.append(f"| {rec['variant']} | {row['dt']:.3e} | " + " | ".join(cells) + " |")
            prev = e
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=["default"])
    ap.add_argument("--t-end", type=float, default=1.4)
    ap.add_argument("--report", action="store_true", help="print the table of the records")
    args = ap.parse_args()
    if args.report:
        print(report(json.loads(OUT.read_text()) if OUT.exists() else []))
        return
    if not 0 < args.t_end <= 6:
        ap.error(f"--t-end must be in (0, 6] (units of d₀/V), got {args.t_end}")
    for name in args.variants:
        try:
            rec = run_variant(name, args.t_end)
        except Exception as exc:  # a detected failure is a result of the variant, not the end
            rec = dict(variant=name, t_end=args.t_end, error=str(exc))
            append_record(OUT, rec)
            print(f"{name}: failed: {exc}", flush=True)
            continue
        append_record(OUT, rec)
        print(report([rec]), flush=True)


if __name__ == "__main__":
    main()
