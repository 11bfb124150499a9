"""Order of accuracy in time of the drop-impact step, and the cost of each time scheme.

    python benchmarks/time_order.py order [--dx 8e-4] [--t-end 1.6] [--factors 1 2 4 8 32]
        [--schemes end midpoint] [--shifting | --no-shifting]
    python benchmarks/time_order.py cost [--precision float64] [--rounds 9]

`order`: the validation case (Re = 5, Wi = 1, β = 0.1; half drop, float64) from T = 0 to T_end
(the default 1.6 is 0.3 d₀/V after first contact, in the impact), at Δt = Δt_auto / f for each
factor f. The fields at T_end (x, y, v, τ_xx, ρ of every particle, same particle ids) are
compared with the run of the largest factor: RMS differences and the observed order
log₂(e_f / e_2f) between successive factors. The reference's own error makes the last order
read low (for order p the error against it is ∝ f^−p − f_ref^−p). Shifting off by default: the
shift is a first-order operator splitting with thresholds (surface flags, the cap), so with it
the difference between two Δt is not a smooth function of Δt.

`cost`: ms per step of both schemes on the spreading half drop of `step_speed.py` (Δx = 4e-4,
200 steps of `integrator.step`, rebuilds included), compiled into the same loop and timed in
interleaved rounds (medians).

Appends one JSON record per invocation to `benchmarks/results/time_order.json`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "results" / "time_order.json"
FIELDS = ("x", "y", "vx", "vy", "txx", "rho")


def order_study(dx, t_end, factors, scheme, shifting):
    from vesph_jax.drop_run import RunOptions, run_drop

    base, res, runs = None, {}, []
    for f in factors:
        kw = dict(
            dx=dx,
            precision="float64",
            t_end=t_end,
            save_every=t_end,
            shifting=shifting,
            solver={"mirror_x": True, "time_scheme": scheme},
        )
        if base is not None:
            kw["dt"] = base / f
        t0 = time.perf_counter()
        r = run_drop(RunOptions(**kw))
        if base is None:
            if f != 1:
                raise ValueError("the first factor must be 1 (it sets the automatic Δt)")
            base = r.dt
        res[f] = {k: np.asarray(r.fields[k][-1]) for k in FIELDS}
        runs.append(dict(factor=f, dt=r.dt, steps=r.n_steps, wall_s=time.perf_counter() - t0))
    ref = res[factors[-1]]
    errs = []
    for f in factors[:-1]:
        errs.append({k: float(np.sqrt(np.mean((res[f][k] - ref[k]) ** 2))) for k in FIELDS})
    for a, b in zip(errs[:-1], errs[1:], strict=True):
        b["order"] = {k: float(np.log2(a[k] / b[k])) for k in FIELDS if b[k] > 0}
    return dict(runs=runs, errors=dict(zip(map(str, factors[:-1]), errs, strict=True)))


def cost_study(precision, rounds):
    import jax
    import jax.numpy as jnp

    if precision == "float64":
        jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, str(Path(__file__).parent))
    import dataclasses

    from step_speed import drop_case, step_loop

    dtype = jnp.float64 if precision == "float64" else jnp.float32
    r = drop_case(4e-4, dtype, 200, 600, 1, parts=False, solver={"mirror_x": True})
    _, _, cfg0, prm, dt = r["_state"]
    _, (s0, nb0, _) = r["_timer"]
    fns = {}
    for scheme in ("end", "midpoint"):
        cfg = dataclasses.replace(cfg0, time_scheme=scheme)
        fns[scheme] = jax.jit(step_loop(prm, cfg, dt)).lower(s0, nb0, 200).compile()
    outs = {k: f(s0, nb0, 200) for k, f in fns.items()}
    ts = {k: [] for k in fns}
    for _ in range(rounds):
        for k, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(s0, nb0, 200))
            ts[k].append(time.perf_counter() - t0)
    return {
        k: dict(ms_per_step=1e3 * statistics.median(ts[k]) / 200, rebuilds=int(outs[k][-1]))
        for k in fns
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    o = sub.add_parser("order")
    o.add_argument("--dx", type=float, default=8e-4)
    o.add_argument("--t-end", type=float, default=1.6)
    o.add_argument("--factors", type=int, nargs="+", default=[1, 2, 4, 8, 32])
    o.add_argument("--schemes", nargs="+", default=["end", "midpoint"])
    o.add_argument("--shifting", action=argparse.BooleanOptionalAction, default=False)
    c = sub.add_parser("cost")
    c.add_argument("--precision", default="float64", choices=["float64", "float32"])
    c.add_argument("--rounds", type=int, default=9)
    args = ap.parse_args(argv)
    records = json.loads(OUT.read_text()) if OUT.exists() else []
    cmd = " ".join(["time_order.py"] + (argv or sys.argv[1:]))
    if args.what == "order":
        import jax

        jax.config.update("jax_enable_x64", True)
        for scheme in args.schemes:
            rec = dict(
                command=cmd,
                study="order",
                scheme=scheme,
                dx=args.dx,
                t_end=args.t_end,
                shifting=args.shifting,
                **order_study(args.dx, args.t_end, args.factors, scheme, args.shifting),
            )
            print(f"scheme {scheme}, shifting {args.shifting}:")
            for f, e in rec["errors"].items():
                orders = e.get("order", {})
                print(
                    f"  Δt_auto/{f:>3s}: "
                    + ", ".join(f"{k} {e[k]:.2e}" for k in FIELDS)
                    + ("  order " + ", ".join(f"{k} {v:.2f}" for k, v in orders.items()))
                    * bool(orders),
                    flush=True,
                )
            records.append(rec)
            OUT.write_text(json.dumps(records, indent=1))
    else:
        res = cost_study(args.precision, args.rounds)
        rec = dict(command=cmd, study="cost", precision=args.precision, **res)
        for k, v in res.items():
            print(f"  {k:9s} {v['ms_per_step']:.3f} ms/step, rebuilds {v['rebuilds']}")
        records.append(rec)
        OUT.write_text(json.dumps(records, indent=1))


if __name__ == "__main__":
    main()
