"""When the spreading sheet's edge touches down on the wall again, and what moves it.

    python benchmarks/touchdown.py --seed 1 [--precision float32] [--dt paper]
    python benchmarks/touchdown.py --seed 1 --round x,y        # float64, x, y rounded to float32
    python benchmarks/touchdown.py --report                    # table of the stored runs

Each run is the validation case at Δx = 4e-4 (the drop defaults, the half drop) with Gaussian
noise of 1e-4 Δx on the initial lattice (`drop_convergence.perturbed_lattice`, as
`perturbation_sensitivity.py`), saved every 0.05 d₀/V. After the impact the sheet's edge leaves
the released wall while the drop spreads: the contact width w (`/series/contact_width`, the
wetted footprint) falls while the spread d grows. Later the edge touches down again and w jumps
by 0.3–0.4 d₀ between two saves. The touchdown is the first save after T = 1.6 where w grows by
more than 0.25 d₀.

`--round FIELDS` (float64 only) rounds the named state fields (comma list of `ParticleState`
fields, or `all`: x, y, vx, vy, rho, txx, txy, tyy, ax, ay, drho) to float32 after every step,
to find which storage rounding makes float32 differ from float64 (benchmarks/results/README.md,
session 15). Appends one record per run (series, touchdown, diagnostics, command, commit) to
``benchmarks/results/touchdown.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path

OUT = Path(__file__).parent / "results" / "touchdown.json"
ALL_FIELDS = ["x", "y", "vx", "vy", "rho", "txx", "txy", "tyy", "ax", "ay", "drho"]
JUMP = 0.25  # d₀: a touchdown jump of w between two saves (observed 0.29–0.42)
AFTER = 1.6  # the edge leaves the wall after T ≈ 1.6; earlier jumps are the first spreading


def touchdown(T, w) -> dict | None:
    """The first save after T = 1.6 where w grows by more than 0.25 d₀ (None: none)."""
    for i in range(1, len(T)):
        a, b = w[i - 1], w[i]
        if T[i] >= AFTER and a == a and b == b and b - a > JUMP:
            return {"T": T[i], "w_before": a, "w_after": b}
    return None


@contextlib.contextmanager
def _rounding(fields: list[str]):
    """A context in which `integrator.advance` rounds `fields` to float32 after every step."""
    import jax.numpy as jnp

    from vesph_jax import drop_run, integrator

    orig = integrator.advance
    # compiled chunks are cached per (config, size): drop them so that the patched step is
    # traced here, and so that later runs in this process do not reuse the patched one
    drop_run._SIMULATORS.clear()

    def advance(st, s, idx, prm, cfg, dt):
        s2, rates = orig(st, s, idx, prm, cfg, dt)
        rnd = {k: getattr(s2, k).astype(jnp.float32).astype(getattr(s2, k).dtype) for k in fields}
        return dataclasses.replace(s2, **rnd), rates

    integrator.advance = advance  # `integrator.step` looks it up when it is traced
    try:
        yield
    finally:
        integrator.advance = orig
        drop_run._SIMULATORS.clear()


def run(seed: int, precision: str, dt: str, round_fields: list[str]) -> dict:
    from drop_convergence import perturbed_lattice  # the sibling script (sys.path[0])

    from vesph_jax.drop_run import RunOptions, run_drop

    dt_opt = dt if dt in ("auto", "paper") else float(dt)
    rounding = _rounding(round_fields) if round_fields else contextlib.nullcontext()
    with rounding, perturbed_lattice(1e-4, seed):
        r = run_drop(RunOptions(dx=4e-4, precision=precision, dt=dt_opt, save_every=0.05))
    T = [float(t) for t in r.T]
    w = [float(v) for v in r.contact_width]
    d = [float(v) for v in r.spread]
    s = r.summary
    return dict(
        seed=seed,
        precision=precision,
        dt_policy=dt,
        dt=r.dt,
        round=round_fields,
        touchdown=touchdown(T, w),
        d_max=s["d_max"],
        T_d_max=s["T_d_max"],
        d_min=s["d_min"],
        min_pair_over_dx=s["min_pair_over_dx"],
        T=T,
        spread=d,
        contact_width=w,
        timing=r.timing,
    )


def report(records: list) -> str:
    lines = [
        "| precision | Δt | rounded to float32 | seed | touchdown T (w before → after) | d_max (T) | d_min |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in records:
        td = r["touchdown"]
        tds = f"{td['T']:.2f} ({td['w_before']:.3f} → {td['w_after']:.3f})" if td else "none"
        lines.append(
            f"| {r['precision']} | {r['dt_policy']} | {','.join(r['round']) or '—'} | "
            f"{r['seed']} | {tds} | {r['d_max']:.4f} ({r['T_d_max']:.2f}) | {r['d_min']:.4f} |"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, nargs="+", default=[1])
    ap.add_argument("--precision", default="float64", choices=["float32", "float64"])
    ap.add_argument("--dt", default="auto", help="auto, paper or seconds")
    ap.add_argument("--round", default="", help="float64 state fields rounded to float32")
    ap.add_argument("--report", action="store_true", help="no runs: the table only")
    args = ap.parse_args(argv)
    records = json.loads(OUT.read_text()) if OUT.exists() else []
    if args.report:
        print(report(records))
        return
    fields = ALL_FIELDS if args.round == "all" else [f for f in args.round.split(",") if f]
    unknown = sorted(set(fields) - set(ALL_FIELDS))
    if unknown:
        ap.error(f"--round takes fields of {ALL_FIELDS} or 'all', got {unknown}")
    if fields and args.precision != "float64":
        ap.error("--round rounds a float64 run's state: it needs --precision float64")
    import jax

    if args.precision == "float64":
        jax.config.update("jax_enable_x64", True)
    cmd = " ".join(["touchdown.py"] + (sys.argv[1:] if argv is None else argv))
    from perturbation_sensitivity import code_version  # the sibling script (sys.path[0])

    commit = code_version()
    for seed in args.seed:
        rec = run(seed, args.precision, args.dt, fields)
        rec["command"] = cmd
        rec["commit"] = commit
        print(report([rec]).splitlines()[-1], flush=True)
        # re-read: a run side by side may have appended since
        records = json.loads(OUT.read_text()) if OUT.exists() else []
        records.append(rec)
        OUT.write_text(json.dumps(records, indent=1))


if __name__ == "__main__":
    main()
