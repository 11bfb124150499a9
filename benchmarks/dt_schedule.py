"""A variable Δt for the validation case: fine steps over the impact, acoustic steps elsewhere.

    python benchmarks/dt_schedule.py --window 1.2 2.4 --factor 0.5 --margin 1.25 --seeds 0 1 2
    python benchmarks/dt_schedule.py --report          # ensemble table of the records

The speed issue asks for at least 8 × fewer steps than the paper's fixed Δt = 1e-6 s (at most
15,000 steps to T = 6) with d_max and d_min within 0.5 % of the fixed-Δt result. Constant steps
at 0.5, 1 and 1.5 × the automatic Δt did not meet it (results README, sessions 17–18). This
script tries the remaining policy, a Δt that changes per save interval (Δt T = 0.1):

* inside the window T ∈ [T₀, T₁) (impact, spreading, touchdown of the sheet): `factor` × the
  automatic Δt (the acoustic limit with the bound 4 × the impact speed);
* outside it: the acoustic limit 0.25 h / (c + `margin` × max|v|) with the fluid's current
  maximum speed at the interval's start (Morris et al. 1997's coefficient, as `timestep`), capped
  by the scene's other limits (viscous, polymer, body force).

An interval is in the window when its midpoint is. Each interval takes the whole number of steps that lands on the save grid (`timestep.
steps_per_interval`'s rule, evaluated inside the compiled chunk from the traced state), so the
saves are at the same times as the constant-Δt runs. The kick-drift-kick step takes its Δt per
step, so a change of Δt between intervals needs nothing else. The schedule is applied by
replacing `integrator.save_interval` in this process (a benchmark, not a solver option). Outside
the window the run's speed warning compares each interval's maximum speed with the speed its Δt
was sized for (margin × the start's); `warnings` in a record lists it. The `DropResult`'s
`n_steps` and `dt` are those of the constant automatic Δt: a record's `n_steps` is the state's
own step counter, and a failure's reported time assumes the constant Δt.

Each run is the validation case (Re = 5, Wi = 1, β = 0.1, Δx = 4e-4, T to 6, the drop defaults,
float64 unless --precision) with the initial lattice perturbed by N(0, (ε Δx)²) as in
`perturbation_sensitivity.py` (same seeds, same noise). One JSON record per run is appended to
`benchmarks/results/dt_schedule.json` (the steps actually taken, d_max, d_min, closest pair,
timing, the command and the commit).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent / "results" / "dt_schedule.json"
STEPS = {"paper": 120_000, "budget_8x": 15_000}


def install_schedule(window, factor, margin, counter):
    """Replace `integrator.save_interval` with the scheduled one (see the module docstring)
    and `Simulator.simulate` with one that records the steps taken in `counter`."""
    import jax.numpy as jnp

    from vesph_jax import integrator as it
    from vesph_jax.drop_run import RunOptions, choose_dt
    from vesph_jax.scenes.drop import DropImpact

    orig_interval = it.save_interval
    orig_simulate = it.Simulator.simulate

    def save_interval(
        st, nbrs, mon, prm, cfg, dt, v_bound, n_steps, *, static_steps, checkpoint=False
    ):
        if static_steps:
            raise ValueError("the Δt schedule needs the forward path (a traced trip count)")
        scene = DropImpact(dx=cfg.dx)
        dt_auto, info = choose_dt(RunOptions(dx=cfg.dx), scene, cfg.h)
        # the scene's limits other than the acoustic one do not depend on the velocity bound
        other = {k: v for k, v in info["limits"].items() if k != "acoustic"}
        dtype = st.x.dtype
        tau = dt * n_steps.astype(dtype)  # the save interval [s]
        # the interval's midpoint: its start, st.t, lies within round-off of a save time, on
        # either side (before session 19's fix the start was compared, so `--window 1.2 2.4`
        # refined the intervals starting at T = 1.3 … 2.4, i.e. ran the window [1.3, 2.5))
        T = (st.t + 0.5 * tau) / scene.time_scale
        fluid = jnp.arange(st.n) < cfg.n_fluid
        vmax = jnp.sqrt(jnp.max(jnp.where(fluid, st.vx * st.vx + st.vy * st.vy, 0.0)))
        dt_ac = jnp.minimum(0.25 * cfg.h / (scene.c + margin * vmax), min(other.values()))
        in_win = (T >= window[0]) & (T < window[1])
        dt_max = jnp.where(in_win, factor * dt_auto, dt_ac)
        n = jnp.maximum(1, jnp.ceil(tau / dt_max * (1.0 - 1e-12))).astype(jnp.int32)
        # the speed check (warning bit WARN_SPEED) against the speed the interval's Δt was
        # sized for: margin × the start's max|v| outside the window, the bound inside it
        vb = jnp.where(in_win, v_bound, margin * vmax)
        return orig_interval(
            st,
            nbrs,
            mon,
            prm,
            cfg,
            tau / n.astype(dtype),
            vb,
            n,
            static_steps=False,
            checkpoint=checkpoint,
        )

    def simulate(self, *a, **k):
        res = orig_simulate(self, *a, **k)
        counter["steps"] = int(res.final_state.step)
        return res

    it.save_interval = save_interval
    it.Simulator.simulate = simulate


def run(eps, seed, precision, counter):
    from drop_convergence import perturbed_lattice  # the sibling script (sys.path[0])

    from vesph_jax.drop_run import RunOptions, run_drop

    with perturbed_lattice(eps, seed):
        r = run_drop(RunOptions(precision=precision))
    s = r.summary
    return dict(
        eps=eps,
        seed=seed,
        precision=precision,
        n_steps=counter["steps"],
        d_max=s["d_max"],
        T_d_max=s["T_d_max"],
        d_min=s["d_min"],
        T_d_min=s["T_d_min"],
        min_pair_over_dx=s["min_pair_over_dx"],
        # the end of the save interval in which the closest pair occurred
        T_min_pair=float(r.T[1 + int(np.argmin(r.monitor["min_pair"]))]),
        max_mach=s["max_mach"],
        warnings=r.warnings,
        timing=r.timing,
    )


def window_ran(r: dict) -> list:
    """The window a record's run refined: `window_ran` where the record was corrected (runs
    before the midpoint test, see `install_schedule`), else the requested `window`."""
    return r.get("window_ran", r["window"])


def report(records) -> str:
    groups: dict = {}
    for r in records:
        key = (r["precision"], tuple(window_ran(r)), r["factor"], r["margin"], r["eps"])
        groups.setdefault(key, []).append(r)
    lines = [
        "| precision | window T | factor | margin | ε | n | steps (× fewer than the paper's) "
        "| d_max mean ± s.e. (s.d.) | d_min mean ± s.e. (s.d.) | closest pair [Δx] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    from perturbation_sensitivity import mean_se_sd

    for key, rs in sorted(groups.items()):
        cols = [mean_se_sd([r[q] for r in rs]) for q in ("d_max", "d_min")]
        steps = sorted({r["n_steps"] for r in rs})
        pairs = [r["min_pair_over_dx"] for r in rs]
        lines.append(
            f"| {key[0]} | {key[1][0]:g}–{key[1][1]:g} | {key[2]:g} | {key[3]:g} | {key[4]:g} "
            f"| {len(rs)} | {steps[0]:,}–{steps[-1]:,} ({STEPS['paper'] / steps[-1]:.1f}×) "
            f"| {cols[0]} | {cols[1]} | {min(pairs):.3f}–{max(pairs):.3f} |"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", action="store_true", help="no runs: the ensemble table")
    ap.add_argument("--window", type=float, nargs=2, default=[1.2, 2.4], metavar=("T0", "T1"))
    ap.add_argument("--factor", type=float, default=0.5, help="Δt in the window / automatic Δt")
    ap.add_argument("--margin", type=float, default=1.25, help="speed margin outside the window")
    ap.add_argument("--eps", type=float, default=1e-4)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--precision", default="float64", choices=["float32", "float64"])
    args = ap.parse_args(argv)
    if args.report:
        print(report(json.loads(OUT.read_text())))
        return
    if not (0 < args.factor <= 1 and args.margin >= 1 and args.window[0] < args.window[1]):
        ap.error("need 0 < factor <= 1 (a fraction of the automatic Δt), margin >= 1, T0 < T1")
    import jax

    if args.precision == "float64":
        jax.config.update("jax_enable_x64", True)
    from perturbation_sensitivity import code_version

    counter: dict = {}
    install_schedule(args.window, args.factor, args.margin, counter)
    cmd = " ".join(["dt_schedule.py"] + (argv or sys.argv[1:]))
    for seed in args.seeds:
        rec = run(args.eps, seed, args.precision, counter)
        rec.update(window=args.window, factor=args.factor, margin=args.margin)
        # the script's own hash: session 19's first records ran an uncommitted copy of it
        rec["script_sha256"] = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]
        rec["command"] = cmd
        rec["commit"] = code_version()
        print(json.dumps(rec), flush=True)
        records = json.loads(OUT.read_text()) if OUT.exists() else []
        records.append(rec)
        OUT.write_text(json.dumps(records, indent=1))


if __name__ == "__main__":
    main()
