"""Convergence of the drop impact in Δx: d(T), h(T), observed order and Richardson estimates.

    python benchmarks/drop_convergence.py --case validation --dx 4e-4 2.5e-4 1.6e-4
    python benchmarks/drop_convergence.py --case re0.2 --dx 8e-4 4e-4 2.5e-4
    python benchmarks/drop_convergence.py --case validation --report    # table + figure only

Each run is the spec's scene (§6) with the drop defaults (`vesph run` as is, float64, Δt from
the stability limits): the validation case Re = 5, Wi = 1, β = 0.1 to T = 6 (`validation`: today's
defaults, the released wall and v_bound_factor 4 of session 13; `validation_adami`: the Adami
wall as is and v_bound_factor 1.5, the ladder of sessions 4–12), or Re = 0.2 (same Wi, β) to
T = 8 with the released wall of the bouncing studies (`wall_suction = false`, `wall_adhesion =
false`, `wall_normal_ghost = free`) and v_bound_factor 1.5 as when it ran. Runs already in the JSON
file are kept (the script is restartable per resolution).

For a quantity f at three resolutions h₁ > h₂ > h₃ (every three of the runs are reported; the
finest three are the JSON's `estimates`, all of them `estimates_by_triplet`) the observed order p solves
(f₁ − f₂)/(f₂ − f₃) = (h₁ᵖ − h₂ᵖ)/(h₂ᵖ − h₃ᵖ) (bisection on p ∈ (0, 8]); where the differences
change sign the convergence is oscillatory and no order is given; where they keep their sign
but no p ∈ (0, 8] fits, the report says "monotone, not converging" (the finer step too large)
or "monotone, observed order above 8". The Richardson estimate is
f₃ + (f₃ − f₂)/((h₂/h₃)ᵖ − 1), and its error bar Roache's grid convergence index
GCI = 1.25 |f₃ − f₂| / ((h₂/h₃)ᵖ − 1) (Roache, J. Fluids Eng. 116 (1994) 405).
Writes ``benchmarks/results/drop_convergence_<case>.json`` and ``.png``.

Ensembles (is a non-monotone ladder a real oscillation, or within the run-to-run scatter?):

    python benchmarks/drop_convergence.py --case validation --dx 2.5e-4 --eps 1e-4 --seeds 0 1 2 3

runs the same case with Gaussian noise of standard deviation ε Δx on every fluid particle's
initial x and y (seeded, mirror-symmetric as in `perturbation_sensitivity.py`) and appends to
``drop_convergence_<case>_ensemble.json``. The report gives, per Δx, the ensemble mean ± standard
error of d_max, d_min and h_max, whether consecutive means differ by more than twice their
combined standard error, and the observed order of the means where they are monotone.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
RELEASED_WALL = {"wall_suction": False, "wall_adhesion": False, "wall_normal_ghost": "free"}
CASES = {
    # the drop defaults (the released wall and v_bound_factor 4 since session 13)
    "validation": {"re": 5.0, "wi": 1.0, "beta": 0.1, "t_end": 6.0, "solver": {}},
    # session 14: the defaults with one shift velocity scale for every particle, max |v_j − v̄|
    "validation_rmax": {
        "re": 5.0,
        "wi": 1.0,
        "beta": 0.1,
        "t_end": 6.0,
        "solver": {"shift_velocity": "relative_max"},
    },
    # session 16: the defaults with the Wendland C2 kernel (no pairing instability)
    "validation_wendland": {
        "re": 5.0,
        "wi": 1.0,
        "beta": 0.1,
        "t_end": 6.0,
        "solver": {"kernel": "wendland_c2"},
    },
    # sessions 4–12's validation ladder: the Adami wall as is, the bound 1.5 × the impact speed
    "validation_adami": {
        "re": 5.0,
        "wi": 1.0,
        "beta": 0.1,
        "t_end": 6.0,
        "solver": {"wall_suction": True, "wall_adhesion": True, "wall_normal_ghost": "mirror"},
        "v_bound_factor": 1.5,
    },
    # the bound pinned at its value when the ladder ran (8e-4 is acoustic-limited at 4)
    "re0.2": {
        "re": 0.2,
        "wi": 1.0,
        "beta": 0.1,
        "t_end": 8.0,
        "solver": dict(RELEASED_WALL),
        "v_bound_factor": 1.5,
    },
}
QUANTITIES = ("d_max", "d_min", "h_max")


P_RANGE = (1e-6, 8.0)  # the orders p the bisection of `observed_order` searches


def _step_ratio(h, p):
    """(h₁ᵖ − h₂ᵖ)/(h₂ᵖ − h₃ᵖ): the ratio of consecutive steps that an order p predicts."""
    h1, h2, h3 = h
    return (h1**p - h2**p) / (h2**p - h3**p)


def observed_order(h, f):
    """(p, Richardson estimate, GCI) from three (h, f) pairs, h decreasing; None where the
    convergence is not monotone."""
    (_, h2, h3), (f1, f2, f3) = h, f
    e21, e32 = f1 - f2, f2 - f3
    if e32 == 0 or e21 == 0 or (e21 > 0) != (e32 > 0):
        return None
    target = e21 / e32

    def g(p):
        return _step_ratio(h, p) - target

    lo, hi = P_RANGE
    if g(lo) * g(hi) > 0:
        return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(lo) * g(mid) <= 0:
            hi = mid
        else:
            lo = mid
    p = 0.5 * (lo + hi)
    r = h2 / h3
    ext = f3 + (f3 - f2) / (r**p - 1)
    gci = 1.25 * abs(f3 - f2) / (r**p - 1)
    return p, ext, gci


def order_estimate(h, f) -> tuple[dict, str]:
    """`observed_order` of three (h, f) pairs as a JSON entry and a report line."""
    o = observed_order(h, f)
    vals = np.round(f, 4).tolist()
    if o is None:
        if len(set(f)) == 1:
            note = "the same at every Δx"
        elif f[0] == f[1] or f[1] == f[2]:
            note = "unchanged between two Δx"
        elif (f[0] - f[1] > 0) == (f[1] - f[2] > 0):
            # monotone, but no p ∈ (0, 8] fits: the ratio of the steps lies beyond the p → 0
            # limit ln(h₁/h₂)/ln(h₂/h₃) (the finer step too large) or beyond p = 8
            if (f[0] - f[1]) / (f[1] - f[2]) < _step_ratio(h, P_RANGE[0]):
                note = "monotone, not converging (the finer step is too large for any order > 0)"
            else:
                note = "monotone, observed order above 8"
        else:
            note = "not monotone"
        return {"order": None, "note": note, "f": f, "dx": h}, f"{note}: {vals}"
    p, ext, gci = o
    entry = {"order": p, "richardson": ext, "gci": gci, "f": f, "dx": h}
    return entry, f"{vals}, observed order {p:.2f}, Richardson {ext:.4f} ± {gci:.4f}"


def load(out: Path, case: str) -> dict:
    """The results file as it is now, with the case and the list of commands. Read again just
    before a run is appended: another process may have added runs since (two ensembles side by
    side), and writing an older copy back would drop them."""
    data = json.loads(out.read_text()) if out.exists() else {"runs": []}
    data["case"] = CASES[case]
    # every invocation that added a run, oldest first (files before the list had one command)
    data.setdefault("commands", [data["command"]] if "command" in data else [])
    return data


@contextlib.contextmanager
def perturbed_lattice(eps: float, seed: int):
    """Patch the drop's initial lattice with N(0, (ε Δx)²) noise on the fluid x, y; ε = 0 leaves
    it exact. Under mirror symmetry the scene keeps the (perturbed) particles at x > 0 and adds
    their images, so the noise is symmetric; ε must be ≪ 0.5 so that no particle crosses x = 0."""
    if not 0 <= eps < 0.1:
        raise ValueError(f"eps must be in [0, 0.1) (noise in units of Δx), got {eps!r}")
    from vesph_jax.scenes import drop as drop_scene

    lattice = drop_scene.DropImpact.lattice

    def perturbed(self):
        (fx, fy), wall = lattice(self)
        rng = np.random.default_rng(seed)
        if eps > 0:
            fx = fx + eps * self.dx * rng.standard_normal(fx.size)
            fy = fy + eps * self.dx * rng.standard_normal(fy.size)
        return (fx, fy), wall

    drop_scene.DropImpact.lattice = perturbed
    try:
        yield
    finally:
        drop_scene.DropImpact.lattice = lattice


def run(case, dx, eps: float = 0.0, seed: int = 0):
    from vesph_jax.drop_run import RunOptions, run_drop

    c = CASES[case]
    opts = RunOptions(
        re=c["re"],
        wi=c["wi"],
        beta=c["beta"],
        dx=dx,
        t_end=c["t_end"],
        precision="float64",
        save_every=0.05,
        solver=dict(c["solver"]),
        v_bound_factor=c.get("v_bound_factor", RunOptions.v_bound_factor),
    )
    t0 = time.perf_counter()
    with perturbed_lattice(eps, seed):
        r = run_drop(opts)
    return {
        "dx": dx,
        "eps": eps,
        "seed": seed,
        "n_fluid": int(r.fields["x"].shape[1]),
        "summary": {k: r.summary[k] for k in QUANTITIES + ("min_pair_over_dx", "bounce")},
        "dt": r.dt,
        "n_steps": r.n_steps,
        "timing": r.timing,
        "wall_s": time.perf_counter() - t0,
        "T": r.T.tolist(),
        "spread": r.spread.tolist(),
        "height": r.height.tolist(),
    }


def report(case, data):
    runs = sorted(data["runs"], key=lambda r: -r["dx"])
    lines = [f"case {case}: " + json.dumps({k: v for k, v in CASES[case].items()})]
    lines.append(
        f"{'dx [m]':>9s} {'N_fluid':>7s} {'steps':>7s} {'wall s':>7s} "
        + " ".join(f"{q:>8s}" for q in QUANTITIES)
    )
    for r in runs:
        lines.append(
            f"{r['dx']:9.2e} {r['n_fluid']:7d} {r['n_steps']:7d} {r['wall_s']:7.0f} "
            + " ".join(f"{r['summary'][q]:8.4f}" for q in QUANTITIES)
        )
    by_triplet = {}
    # every three resolutions (the finest three last: they give `estimates`)
    for three in sorted(itertools.combinations(runs, 3), key=lambda t: [-r["dx"] for r in t]):
        h = [r["dx"] for r in three]
        key = ", ".join(f"{v:g}" for v in h)
        lines.append(f"Δx = {key}:")
        est = {}
        for q in QUANTITIES:
            est[q], text = order_estimate(h, [r["summary"][q] for r in three])
            lines.append(f"  {q}: {text}")
        by_triplet[key] = est
    return "\n".join(lines), by_triplet


def ensemble_report(case, data, eps):
    """Per Δx: mean ± standard error over the ensemble of noise level `eps`; consecutive
    differences against twice their combined standard error (not judged where a Δx has a single
    run); the observed order of the means for every three Δx."""
    by_dx: dict[float, list] = {}
    for r in data["runs"]:
        if r["eps"] == eps:
            by_dx.setdefault(r["dx"], []).append(r)
    dxs = sorted(by_dx, reverse=True)
    lines = [f"case {case}, ensembles at eps = {eps:g}: " + json.dumps(CASES[case])]
    lines.append(
        f"{'dx [m]':>9s} {'n':>2s} "
        + " ".join(f"{q + ' mean ± s.e. (s.d.)':>30s}" for q in QUANTITIES)
    )
    stats = {}
    for dx in dxs:
        rs = by_dx[dx]
        n = len(rs)
        st = {"n": n, "seeds": [r["seed"] for r in rs]}
        cells = []
        for q in QUANTITIES:
            f = np.array([r["summary"][q] for r in rs], dtype=float)
            sd = float(f.std(ddof=1)) if n > 1 else None
            se = None if sd is None else sd / math.sqrt(n)
            st[q] = {"mean": float(f.mean()), "sd": sd, "se": se, "values": f.tolist()}
            cells.append(f"{f.mean():.4f}" + ("" if sd is None else f" ± {se:.4f} ({sd:.4f})"))
        stats[f"{dx:g}"] = st
        lines.append(f"{dx:9.2e} {n:2d} " + " ".join(f"{c:>30s}" for c in cells))
    steps = {}
    for a, b in zip(dxs[:-1], dxs[1:], strict=True):
        key = f"{a:g} -> {b:g}"
        steps[key] = {}
        parts = []
        for q in QUANTITIES:
            sa, sb = stats[f"{a:g}"][q], stats[f"{b:g}"][q]
            d = sb["mean"] - sa["mean"]
            if sa["se"] is None or sb["se"] is None:  # a single run at a Δx: no scatter
                steps[key][q] = {"difference": d, "combined_se": None, "beyond_2se": None}
                parts.append(f"{q} {d:+.4f} (a single run at a Δx: not judged)")
                continue
            se = math.hypot(sa["se"], sb["se"])
            sig = bool(abs(d) > 2 * se)
            steps[key][q] = {"difference": d, "combined_se": se, "beyond_2se": sig}
            parts.append(f"{q} {d:+.4f} (2 s.e. {2 * se:.4f}: {'beyond' if sig else 'within'})")
        lines.append(f"Δx {key}: " + "; ".join(parts))
    orders = {}
    for three in itertools.combinations(dxs, 3):
        key = ", ".join(f"{v:g}" for v in three)
        orders[key] = {}
        for q in QUANTITIES:
            f = [stats[f"{v:g}"][q]["mean"] for v in three]
            orders[key][q], text = order_estimate(list(three), f)
            lines.append(f"  {key}: {q} means {text}")
    return "\n".join(lines), {"stats": stats, "steps": steps, "orders": orders}


def plot(case, data):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = sorted(data["runs"], key=lambda r: -r["dx"])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for r in runs:
        lab = f"Δx = {r['dx']:.2g} m"
        axes[0].plot(r["T"], r["spread"], label=lab)
        axes[1].plot(r["T"], r["height"], label=lab)
    axes[0].set(xlabel="T", ylabel="d(T)", title=f"{case}: spreading")
    axes[1].set(xlabel="T", ylabel="h(T)", title=f"{case}: height above the wall")
    axes[0].legend()
    ax = axes[2]
    hs = np.array([r["dx"] for r in runs])
    for q, m in zip(QUANTITIES, "osd", strict=True):
        f = np.array([r["summary"][q] for r in runs])
        ax.plot(hs, f, m + "-", label=q)
        e = data.get("estimates", {}).get(q, {})
        if e.get("order") is not None:
            ax.errorbar([0], [e["richardson"]], yerr=[e["gci"]], fmt=m, capsize=4, color="k")
    ax.set(xlabel="Δx [m] (Richardson estimates at 0)", title="diagnostics against Δx")
    ax.legend()
    fig.tight_layout()
    fig.savefig(RESULTS / f"drop_convergence_{case}.png", dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), default="validation")
    ap.add_argument("--dx", type=float, nargs="*", default=[4e-4, 2.5e-4, 1.6e-4])
    ap.add_argument("--report", action="store_true", help="no runs: table and figure only")
    ap.add_argument(
        "--eps",
        type=float,
        default=None,
        help="ensemble mode: initial noise ε Δx (runs go to drop_convergence_<case>_ensemble.json)",
    )
    ap.add_argument("--seeds", type=int, nargs="*", default=[0], help="ensemble seeds")
    args = ap.parse_args(argv)
    if args.eps is not None:
        return ensemble_main(args, argv)
    out = RESULTS / f"drop_convergence_{args.case}.json"
    data = load(out, args.case)
    command = "python benchmarks/drop_convergence.py " + " ".join(argv or [])
    if not args.report:
        for dx in args.dx:
            if any(math.isclose(r["dx"], dx) for r in data["runs"]):
                continue
            rec = run(args.case, dx)
            data = load(out, args.case)
            data["runs"].append(rec)
            if data["commands"][-1:] != [command]:
                data["commands"].append(command)
            data["command"] = command
            data["date"] = time.strftime("%Y-%m-%d %H:%M:%S")
            out.write_text(json.dumps(data))
            print(f"dx {dx:g}: {rec['summary']} ({rec['wall_s']:.0f} s)", flush=True)
    text, by_triplet = report(args.case, data)
    # the finest three (the figure's Richardson points), and every triplet
    data["estimates"] = by_triplet[list(by_triplet)[-1]] if by_triplet else {}
    data["estimates_by_triplet"] = by_triplet
    out.write_text(json.dumps(data))
    print(text)
    plot(args.case, data)


def ensemble_main(args, argv):
    if not (math.isfinite(args.eps) and args.eps >= 0):
        raise SystemExit(f"--eps must be a finite number >= 0, got {args.eps}")
    out = RESULTS / f"drop_convergence_{args.case}_ensemble.json"
    data = load(out, args.case)
    command = "python benchmarks/drop_convergence.py " + " ".join(argv or [])
    if not args.report:
        for dx in args.dx:
            for seed in args.seeds:
                done = any(
                    math.isclose(r["dx"], dx) and r["eps"] == args.eps and r["seed"] == seed
                    for r in data["runs"]
                )
                if done:
                    continue
                rec = run(args.case, dx, args.eps, seed)
                data = load(out, args.case)
                data["runs"].append(rec)
                if data["commands"][-1:] != [command]:
                    data["commands"].append(command)
                data["date"] = time.strftime("%Y-%m-%d %H:%M:%S")
                out.write_text(json.dumps(data))
                print(
                    f"dx {dx:g} seed {seed}: {rec['summary']} ({rec['wall_s']:.0f} s)", flush=True
                )
    text, rep = ensemble_report(args.case, data, args.eps)
    data.setdefault("reports", {})[f"{args.eps:g}"] = rep
    data.pop("report", None)
    out.write_text(json.dumps(data))
    print(text)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
