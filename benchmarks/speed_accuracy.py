"""The speed–accuracy chart of the drop impact, and the front `vesph run --accuracy` picks from.

    python benchmarks/speed_accuracy.py                 # the chart of today's defaults
    python benchmarks/speed_accuracy.py --write-front   # ... and vesph_jax/data/accuracy_front.json
    python benchmarks/speed_accuracy.py --legacy        # the chart of sessions 1–12's defaults

No runs of its own: it charts measured runs of the validation case (Re = 5, Wi = 1, β = 0.1, T to
6) with today's defaults (session 13 on: the released wall, the velocity bound 4 × the impact
speed):

* the ensembles of `perturbation_sensitivity.py` (records of runs whose initial lattice is
  perturbed by ε = 1e-4 Δx; only those of `TODAY_COMMITS`; grouped by Δx, precision, Δt and
  kernel) and of `drop_convergence.py --eps 1e-4` at 2.5e-4 and 1.6e-4 m;
* the variable-Δt ensembles of `dt_schedule.py` (session 19: a fraction of the automatic Δt over
  a window of T, the acoustic limit of the current speed elsewhere);
* the exact-lattice Δx ladders of `drop_convergence.py` (the cubic spline, the default, and the
  Wendland C2 kernel);
* session 12's single runs at other constant Δt (`contact_line.py`, the released wall with the
  bound 1.5: Δt 1.22×, 1.01× and 0.61× today's automatic one).

The reference is the Richardson estimate of the exact-lattice cubic ladder where its finest three
runs converge monotonically with an observed order in [0.5, 3], else its finest run (Δx = 1e-4
today: no order). For each configuration the chart gives the signed error of the mean of d_max
and d_min relative to the reference with its 95 % confidence interval (Student t), and, for
ensembles, the single-run error of `vesph_jax.accuracy` (an approximate 95 % range of one run's
deviation from the reference, which includes the reference's own single-run scatter: the s.d.
pooled over the cubic float64 ensembles finer than 4e-4). Single runs have no s.d. and no
single-run error.

Two caveats of the inputs: `drop_convergence.py` saves every 0.05 (the reference, the ladders and
the 2.5e-4 / 1.6e-4 ensembles), `vesph run` and `perturbation_sensitivity.py` every 0.1; the
finer grid raises d_max by 0.04–0.10 % over the ladder (d_min unchanged) and makes the automatic
Δt 0.3 % and 0.2 % smaller at 2.5e-4 and 1.6e-4. And a record's commit ends in "-dirty" when an
earlier run of the same checkout had already appended to the results file (the only change).

Wall time: for the automatic-Δt cubic ensembles that `front_timing.py` timed, its median of
`vesph run` end to end, alone on the machine, in interleaved rounds; otherwise the median rollout
of the configuration's runs plus the largest compile and list allocation among them (most of
those runs shared the 2-core CPU with one other run: up to ~2× the time alone).

`--write-front` writes, per precision, the Pareto front of the single-run error against wall time
over the automatic-Δt cubic ensembles (what `vesph run --accuracy` can select with `--dx`) to
`vesph_jax/data/accuracy_front.json`, with its provenance. The Re = 0.2 bounce gets the same chart
for h_max (its ladder and its ensembles at 8e-4 and 4e-4; reference by the same rule; those runs
predate session 13's bound 4, which does not change their Δt from 4e-4 down, where the viscous
limit sets it; at 8e-4 today's Δt is 5 % smaller).

Writes ``benchmarks/results/speed_accuracy.json`` and ``.png`` (``--legacy``:
``speed_accuracy_s12.json`` / ``.png``, the chart of sessions 1–12's model, with the Adami wall
as is and the bound 1.5).
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import statistics
from pathlib import Path

import numpy as np
from dt_schedule import window_ran  # the sibling scripts (sys.path[0])
from perturbation_sensitivity import code_version

from vesph_jax import accuracy
from vesph_jax.accuracy import QUANTITIES, pareto, prediction_factor, single_run_error, t_quantile

RESULTS = Path(__file__).resolve().parent / "results"
FRONT = Path(__file__).resolve().parents[1] / "vesph_jax" / "data" / "accuracy_front.json"

#: the commits (prefixes) whose `perturbation_sensitivity.py` (and `dt_schedule.py`) records
#: ran today's defaults (sessions 13–19; the first-order step, α = 0.1, the Adami wall as is or the bound 1.5 before
#: them: at 4e-4 those have Δt = 1.04e-5 s, today's automatic Δt is 8.55e-6 s). e2a5627's two
#: float32 records repeat cd728ff's seeds 0 and 1 to the last digit, and 5659ef5's ran the
#: Kahan position sums (an option, off by default): both left out.
TODAY_COMMITS = (
    "cd728ff",
    "1e95eb4",
    "640b345",
    "d26e374",
    "b85f035",
    "66cff24",
    "aecc099",
    "1eab17e",
    "deae2e7",
    "4a03a2c",
    "7a8405b",
    "cf757d3",
)
#: SolverConfig's name of the default kernel (records without a kernel ran it)
CUBIC = "cubic"
INPUTS = (
    "perturbation_sensitivity.json",
    "drop_convergence_validation.json",
    "drop_convergence_validation_ensemble.json",
    "drop_convergence_validation_wendland.json",
    "contact_line_released.json",
    "drop_convergence_re0.2.json",
    "drop_convergence_re0.2_ensemble.json",
    "front_timing.json",
)


def _reference(conv, q):
    e = conv.get("estimates", {}).get(q, {})
    # a scheme of at most second order: an observed order far outside (0.5, 3) says the three
    # runs are not in the asymptotic range, and a Richardson estimate from them would be chance
    if e.get("order") is not None and 0.5 <= e["order"] <= 3.0:
        return e["richardson"], f"Richardson estimate (order {e['order']:.2f})"
    finest = min(conv["runs"], key=lambda r: r["dx"])
    return finest["summary"][q], f"finest run, Δx = {finest['dx']:g}"


def _wall(timings: list[dict]) -> float:
    """Median rollout plus the largest compile + list allocation of a configuration's runs [s]."""
    run = statistics.median(t["run"] for t in timings)
    return run + max(t.get("compile", 0.0) + t.get("allocate", 0.0) for t in timings)


def _kernel(r: dict) -> str:
    return (r.get("solver") or {}).get("kernel", CUBIC)


def _ladder_run(r: dict, name: str) -> dict:
    """A `drop_convergence.py` run (float64, automatic Δt) as a flat record."""
    return dict(
        dx=r["dx"],
        precision="float64",
        dt_policy="auto",
        dt=r["dt"],
        n_steps=r["n_steps"],
        d_max=r["summary"]["d_max"],
        d_min=r["summary"]["d_min"],
        min_pair_over_dx=r["summary"]["min_pair_over_dx"],
        source=name,
    )


def _with_stats(row: dict, rs: list[dict]) -> dict:
    """`row` with the mean and s.d. (None for one run) of each quantity over the runs `rs`."""
    for q in QUANTITIES:
        v = [r[q] for r in rs]
        row[q] = statistics.fmean(v)
        row[f"{q}_sd"] = statistics.stdev(v) if len(v) > 1 else None
    return row


def ensemble_configurations() -> list[dict]:
    """One row per (Δx, precision, Δt policy, kernel) of today's perturbed runs."""
    recs = [
        r
        for r in json.loads((RESULTS / "perturbation_sensitivity.json").read_text())
        if str(r.get("commit", ""))[:7] in TODAY_COMMITS
        and r["eps"] == 1e-4
        and r["mirror_x"]
        and set(r.get("solver") or {}) <= {"kernel"}
        # session 19's runs with one save interval per chunk (to test that the chunking does
        # not matter) are left out: the same Δt as the default chunks' ensemble
        and r.get("chunk_steps", 2000) == 2000
    ]
    name = "drop_convergence_validation_ensemble.json"
    for r in json.loads((RESULTS / name).read_text())["runs"]:
        # its four 4e-4 runs (session 13) are left to perturbation_sensitivity.py's 4e-4
        # ensembles, which hold more runs of the same configuration
        if abs(r["dx"] - 4e-4) > 1e-12:
            recs.append(dict(_ladder_run(r, name), solver={}, timing=r["timing"]))
    groups: dict = {}
    for r in recs:
        key = (float(r.get("dx", 4e-4)), r["precision"], str(r["dt_policy"]), _kernel(r))
        groups.setdefault(key, []).append(r)
    rows = []
    for (dx, prec, policy, kernel), rs in sorted(groups.items(), key=str):
        dts = {round(r["dt"], 15) for r in rs}
        if len(dts) != 1:
            raise ValueError(f"records of {dx, prec, policy, kernel} ran different Δt: {dts}")
        row = dict(
            dx=dx,
            precision=prec,
            dt_policy=policy,
            dt=rs[0]["dt"],
            n_steps=rs[0]["n_steps"],
            kernel=kernel,
            n=len(rs),
            wall_s=_wall([r["timing"] for r in rs]),
            min_pair_over_dx=min(r["min_pair_over_dx"] for r in rs),
            source=rs[0].get("source", "perturbation_sensitivity.json"),
        )
        rows.append(_with_stats(row, rs))
    return rows


def schedule_configurations() -> list[dict]:
    """One row per variable-Δt schedule of `dt_schedule.py` (today's records only)."""
    groups: dict = {}
    for r in json.loads((RESULTS / "dt_schedule.json").read_text()):
        if str(r.get("commit", ""))[:7] in TODAY_COMMITS and r["eps"] == 1e-4:
            w0, w1 = window_ran(r)
            policy = (
                f"{r['factor']:g} × auto over T {w0:g}–{w1:g}, "
                f"{r['margin']:g} × the speed's acoustic limit elsewhere"
            )
            groups.setdefault((r["precision"], policy), []).append(r)
    rows = []
    for (prec, policy), rs in sorted(groups.items()):
        row = dict(
            dx=4e-4,  # dt_schedule.py runs the validation case at the default Δx
            precision=prec,
            dt_policy=policy,
            dt=None,
            n_steps=max(r["n_steps"] for r in rs),
            kernel=CUBIC,
            n=len(rs),
            wall_s=_wall([r["timing"] for r in rs]),
            min_pair_over_dx=min(r["min_pair_over_dx"] for r in rs),
            source="dt_schedule.json",
        )
        rows.append(_with_stats(row, rs))
    return rows


def single_configurations() -> list[dict]:
    """Exact-lattice ladders and session 12's constant-Δt runs: one run per row."""
    rows = []
    for name, kernel in (
        ("drop_convergence_validation.json", CUBIC),
        ("drop_convergence_validation_wendland.json", "wendland_c2"),
    ):
        for r in json.loads((RESULTS / name).read_text())["runs"]:
            rows.append(
                dict(
                    _ladder_run(r, name),
                    kernel=kernel,
                    n=1,
                    exact_lattice=True,
                    wall_s=_wall([r["timing"]]),
                )
            )
    runs = json.loads((RESULTS / "contact_line_released.json").read_text())["runs"]
    for key, r in runs.items():
        # `released dx=0.0004 div=…` (the `released_series` run repeats div=1)
        if not key.startswith("released dx=0.0004"):
            continue
        rows.append(
            dict(
                dx=r["dx"],
                precision="float64",
                dt_policy=f"{r['dt']:.4g}",
                dt=r["dt"],
                n_steps=r["steps"],
                kernel=CUBIC,
                n=1,
                exact_lattice=True,
                # session 12's code, saves every 0.05: its wall time is not today's
                wall_s=r["wall_s"],
                min_pair_over_dx=r["min_pair_over_dx"],
                d_max=r["d_max"],
                d_min=r["d_min"],
                source=f"contact_line_released.json ({key}; session 12, bound 1.5)",
            )
        )
    return rows


def _family(row) -> str:
    k = "Wendland C2" if row["kernel"] == "wendland_c2" else "cubic"
    if not row.get("exact_lattice"):
        if row["dt_policy"] == "auto":
            return f"ensembles over Δx, {row['precision']}, {k}"
        return f"ensembles over Δt, {row['precision']}, {k}, Δx {row['dx']:g}"
    if row["source"].startswith("contact_line"):
        return "constant Δt, exact lattice (session 12)"
    return f"Δx ladder, exact lattice, {row['precision']}, {k}"


def _label(row) -> str:
    s = f"{row['dx'] * 1e4:g}e-4"
    if row["precision"] == "float32":
        s += " f32"
    if row["dt_policy"] == "paper":
        s += ", paper's Δt"
    elif row["dt"] is None:
        s += f", variable Δt ({row['dt_policy'].split(',')[0]})"
    elif row["dt_policy"] != "auto":
        s += f", Δt {row['dt']:.3g} s"
    if row["kernel"] == "wendland_c2":
        s += ", W"
    return s + (" exact" if row.get("exact_lattice") else f" (n={row['n']})")


def reference_uncertainty(ens_rows, refs) -> dict:
    """The single-run scatter of the reference (one run at the finest Δx): the s.d. pooled over
    the cubic float64 automatic-Δt ensembles finer than 4e-4 (relative), and k_r = t₀.₉₇₅ at the
    pooled degrees of freedom."""
    fine = [
        e
        for e in ens_rows
        if e["kernel"] == CUBIC
        and e["precision"] == "float64"
        and e["dt_policy"] == "auto"
        and e["dx"] < 4e-4 - 1e-12
        and e["n"] >= 2
    ]
    df = sum(e["n"] - 1 for e in fine)
    sd = {
        q: float(np.sqrt(sum((e["n"] - 1) * e[f"{q}_sd"] ** 2 for e in fine) / df)) / refs[q][0]
        for q in QUANTITIES
    }
    k = t_quantile(df)
    return {
        "from": [f"Δx {e['dx']:g}, n = {e['n']}" for e in fine],
        "df": df,
        "k": k,
        "sd": sd,
        "halfwidth": {q: k * sd[q] for q in QUANTITIES},
    }


def attach_errors(rows, refs, unc):
    """Signed relative error of the mean, its 95 % CI, and (ensembles) the single-run error."""
    for row in rows:
        row["family"] = _family(row)
        row["label"] = _label(row)
        row["is_reference"] = bool(row.get("exact_lattice")) and all(
            row[q] == refs[q][0] for q in QUANTITIES
        )
        n = row["n"]
        for q in QUANTITIES:
            ref = refs[q][0]
            row[f"rel_err_{q}"] = (row[q] - ref) / ref
            sd = row.get(f"{q}_sd")
            row[f"rel_sd_{q}"] = None if sd is None else sd / ref
            row[f"rel_ci95_{q}"] = None if sd is None else t_quantile(n - 1) * sd / np.sqrt(n) / ref
            row[f"single_run_error_{q}"] = (
                None
                if sd is None
                else single_run_error(row[f"rel_err_{q}"], sd / ref, n, unc["halfwidth"][q])
            )
        errs = [row[f"single_run_error_{q}"] for q in QUANTITIES]
        row["single_run_error"] = None if None in errs else max(errs)
        row["prediction_factor"] = prediction_factor(n) if n >= 2 else None


def apply_front_timing(rows) -> None:
    """Replace the wall time of the automatic-Δt cubic ensembles by `front_timing.py`'s median of
    `vesph run` end to end, measured alone in interleaved rounds, where it has one."""
    path = RESULTS / "front_timing.json"
    if not path.exists():
        return
    timed = {(r["dx"], r["precision"]): r for r in json.loads(path.read_text())["rows"]}
    for row in rows:
        t = timed.get((row["dx"], row["precision"]))
        if (
            t is not None
            and not row.get("exact_lattice")
            and row["dt_policy"] == "auto"
            and row["kernel"] == CUBIC
        ):
            row["wall_s_ensemble"] = row["wall_s"]
            row["wall_s"] = t["wall_s"]
            row["wall_source"] = "front_timing.json: vesph run end to end, alone, median"


def re02_points():
    conv = json.loads((RESULTS / "drop_convergence_re0.2.json").read_text())
    ref, how = _reference(conv, "h_max")
    rows = []
    for r in conv["runs"]:
        rows.append(
            dict(
                label=f"{r['dx'] * 1e4:g}e-4",
                n=1,
                wall_s=_wall([r["timing"]]),
                h_max=r["summary"]["h_max"],
            )
        )
    ens = json.loads((RESULTS / "drop_convergence_re0.2_ensemble.json").read_text())["runs"]
    for dx in sorted({r["dx"] for r in ens}):
        rs = [r for r in ens if r["dx"] == dx]
        v = [r["summary"]["h_max"] for r in rs]
        rows.append(
            dict(
                label=f"{dx * 1e4:g}e-4 (n={len(rs)})",
                n=len(rs),
                wall_s=_wall([r["timing"] for r in rs]),
                h_max=statistics.fmean(v),
                h_max_sd=statistics.stdev(v),
            )
        )
    for r in rows:
        r["rel_err_h_max"] = (r["h_max"] - ref) / ref
    return {"reference": [ref, how], "points": rows}


def cli_front(rows) -> dict[str, list[dict]]:
    """Per precision, the front over what `vesph run --accuracy` selects with `--dx`: the
    automatic-Δt cubic ensembles."""
    cands = [
        r
        for r in rows
        if r["single_run_error"] is not None
        and r["dt_policy"] == "auto"
        and r["kernel"] == CUBIC
        and not r.get("exact_lattice")
    ]
    return accuracy.build_front(cands)


FRONT_KEYS = (
    "dx",
    "precision",
    "n",
    "wall_s",
    "wall_source",
    "single_run_error",
    "single_run_error_d_max",
    "single_run_error_d_min",
    "rel_err_d_max",
    "rel_err_d_min",
    "rel_sd_d_max",
    "rel_sd_d_min",
    "prediction_factor",
    "min_pair_over_dx",
    "dt",
    "n_steps",
    "source",
)


def write_front(fronts, refs, unc, commit: str) -> None:
    default = "ensemble runs: median rollout + largest compile (often beside another run)"
    table = {
        "what": "per precision, the Pareto front of the single-run error (an approximate 95 % "
        "range of one run's deviation from the reference, relative; the larger of d_max and "
        "d_min; vesph_jax/accuracy.py) against wall time, for the validation case (Re = 5, "
        "Wi = 1, beta = 0.1, T to 6, the drop's defaults, the automatic time step)",
        "command": "python benchmarks/speed_accuracy.py --write-front",
        "commit": commit,
        "date": datetime.date.today().isoformat(),
        "record_commits": list(TODAY_COMMITS),
        "inputs_sha256": {
            n: hashlib.sha256((RESULTS / n).read_bytes()).hexdigest()[:16]
            for n in INPUTS
            if (RESULTS / n).exists()
        },
        "reference": {q: {"value": refs[q][0], "how": refs[q][1]} for q in QUANTITIES},
        "reference_uncertainty": unc,
        "fronts": {
            p: [
                {k: r.get(k, default if k == "wall_source" else None) for k in FRONT_KEYS}
                for r in rs
            ]
            for p, rs in fronts.items()
        },
    }
    FRONT.parent.mkdir(exist_ok=True)
    FRONT.write_text(json.dumps(table, indent=1) + "\n")


def main_today(write: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    conv = json.loads((RESULTS / "drop_convergence_validation.json").read_text())
    refs = {q: _reference(conv, q) for q in QUANTITIES}
    ens = ensemble_configurations()
    rows = ens + schedule_configurations() + single_configurations()
    unc = reference_uncertainty(ens, refs)
    attach_errors(rows, refs, unc)
    apply_front_timing(rows)
    fronts = cli_front(rows)
    commit = code_version()  # before anything is written (a written file makes the tree dirty)
    if write:
        write_front(fronts, refs, unc, commit)
    re02 = re02_points()
    out = {
        "command": "python benchmarks/speed_accuracy.py" + (" --write-front" if write else ""),
        "commit": commit,
        "case": "validation: Re 5, Wi 1, beta 0.1, T 0..6, today's defaults",
        "reference": refs,
        "reference_uncertainty": unc,
        "configurations": rows,
        "cli_fronts": {p: [r["label"] for r in rs] for p, rs in fronts.items()},
        "re0.2": re02,
    }
    fig, axes = plt.subplots(2, 2, figsize=(15, 11.5))
    fams = sorted({r["family"] for r in rows})
    style = dict(zip(fams, "osd^v<>PX*hH8", strict=False))
    colours = dict(zip(fams, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    for ax, q in zip(axes[0], QUANTITIES, strict=True):
        for fam in fams:
            sel = [r for r in rows if r["family"] == fam]
            ax.errorbar(
                [r["wall_s"] for r in sel],
                [100 * r[f"rel_err_{q}"] for r in sel],
                yerr=[100 * (r[f"rel_ci95_{q}"] or 0.0) for r in sel],
                fmt=style[fam],
                color=colours[fam],
                capsize=2,
                label=fam,
            )
            for r in sel:
                ax.annotate(r["label"], (r["wall_s"], 100 * r[f"rel_err_{q}"]), fontsize=6)
        band = 100 * unc["halfwidth"][q]
        span = ax.axhspan(
            -band,
            band,
            color="0.9",
            label=f"±{band:.2g} %: 95 % of the reference's own single-run scatter "
            f"(s.d. pooled over {', '.join(unc['from'])})",
        )
        ax.axhline(0, color="0.5", lw=0.6)
        ax.set(
            xscale="log",
            xlabel="wall time of a run [s] (2-core CPU)",
            ylabel=f"({q} − reference) / reference [%]",
            title=f"validation case, {q}: mean and 95 % CI (reference {refs[q][0]:.4f}, "
            f"{refs[q][1]})",
        )
        ax.title.set_fontsize(8)
        ax.legend(handles=[span], fontsize=6, loc="lower right")
    ax = axes[1, 0]
    for fam in fams:
        sel = [r for r in rows if r["family"] == fam and r["single_run_error"] is not None]
        if not sel:
            continue
        ax.scatter(
            [r["wall_s"] for r in sel],
            [100 * r["single_run_error"] for r in sel],
            marker=style[fam],
            color=colours[fam],
        )
        for r in sel:
            ax.annotate(r["label"], (r["wall_s"], 100 * r["single_run_error"]), fontsize=6)
    for (p, rs), ls in zip(fronts.items(), ("k--", "k:"), strict=False):
        ax.plot(
            [r["wall_s"] for r in rs],
            [100 * r["single_run_error"] for r in rs],
            ls,
            lw=0.8,
            label=f"front of `vesph run --accuracy`, {p}",
        )
    ax.axhline(
        100 * max(unc["halfwidth"].values()),
        color="0.5",
        ls="-.",
        lw=0.6,
        label="the reference's own scatter (95 %): no configuration can be shown below it",
    )
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="wall time of a run [s] (2-core CPU; front rows alone, the others beside another run)",
        ylabel="single-run error [%] (95 %, max of d_max and d_min, reference scatter included)",
        title="validation case: what one run can promise (ensembles only)",
    )
    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    ax.title.set_fontsize(8)
    ax.legend(fontsize=6, loc="lower left")
    ax = axes[1, 1]
    pts = re02["points"]
    for n1, m, lab in ((True, "o-", "exact-lattice ladder"), (False, "s", "ensembles (ε 1e-4 Δx)")):
        sel = [p for p in pts if (p["n"] == 1) == n1]
        ax.plot([p["wall_s"] for p in sel], [100 * p["rel_err_h_max"] for p in sel], m, label=lab)
        for p in sel:
            ax.annotate(p["label"], (p["wall_s"], 100 * p["rel_err_h_max"]), fontsize=7)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set(
        xscale="log",
        xlabel="wall time of a run [s] (2-core CPU)",
        ylabel="(h_max − reference) / reference [%]",
        title=f"Re = 0.2 bounce: h_max (reference {re02['reference'][0]:.4f}, "
        f"{re02['reference'][1]})",
    )
    ax.title.set_fontsize(8)
    ax.legend(fontsize=7)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if lab in fams]
    fig.legend(*zip(*keep, strict=True), loc="lower center", ncol=4, fontsize=7)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(RESULTS / "speed_accuracy.png", dpi=110)
    (RESULTS / "speed_accuracy.json").write_text(json.dumps(out, indent=1))
    for q in QUANTITIES:
        print(
            f"{q}: reference {refs[q][0]:.4f} ({refs[q][1]}); its single-run scatter: s.d. "
            f"{100 * unc['sd'][q]:.2f} % (pooled over {', '.join(unc['from'])}), 95 % "
            f"±{100 * unc['halfwidth'][q]:.2f} %"
        )
    print(
        f"{'configuration':36s} {'n':>3s} {'steps':>6s} {'wall s':>7s} {'d_max % (95 % CI)':>17s} "
        f"{'d_min % (95 % CI)':>17s} {'1-run err %':>11s} {'pair/dx':>7s}"
    )
    for r in sorted(rows, key=lambda r: r["wall_s"]):
        cells = [
            f"{100 * r[f'rel_err_{q}']:+6.2f} ± {100 * r[f'rel_ci95_{q}']:4.2f}"
            if r[f"rel_ci95_{q}"] is not None
            else f"{100 * r[f'rel_err_{q}']:+6.2f}       "
            for q in QUANTITIES
        ]
        e = "" if r["single_run_error"] is None else f"{100 * r['single_run_error']:.2f}"
        print(
            f"{r['label']:36s} {r['n']:3d} {r['n_steps']:6d} {r['wall_s']:7.1f} {cells[0]:>17s} "
            f"{cells[1]:>17s} {e:>11s} {r['min_pair_over_dx']:7.3f}"
        )
    for p, rs in fronts.items():
        print(f"vesph run --accuracy front, {p}:", [r["label"] for r in rs])
    if write:
        print("wrote", FRONT)
    print(f"Re = 0.2 h_max: reference {re02['reference'][0]:.4f} ({re02['reference'][1]})")
    for p in re02["points"]:
        print(f"   {p['label']:16s} {p['wall_s']:8.1f} s  {100 * p['rel_err_h_max']:+6.2f} %")


# ------------------------------------------------------------------------------------------------
# the chart of sessions 1–12's defaults (the Adami wall as is, the bound 1.5)
# ------------------------------------------------------------------------------------------------

#: Δx ladders of the validation case with sessions 1–12's defaults: the half drop with mirror
#: images (the reference) with the second-order step of session 9 and α = 0.3, with session 8's
#: first-order step and α = 0.1, with session 7's code (a slower step, the same solution as
#: session 8 to round-off), and the whole drop of session 4 (all float64, stable Δt)
LEGACY_LADDERS = (
    ("drop_convergence_validation_adami.json", "Δx, half drop (Adami wall as is, sessions 9–12)"),
    (
        "drop_convergence_validation_s8_half.json",
        "Δx, half drop (session 8: first-order step, α = 0.1)",
    ),
    (
        "drop_convergence_validation_s7_half.json",
        "Δx, half drop (session 7 code: slower step)",
    ),
    ("drop_convergence_validation_s4_whole.json", "Δx, whole drop (session 4)"),
)
#: single validation runs at Δx = 4e-4 (`validation.py`): float32 against float64
LEGACY_SINGLE_RUNS = (
    ("validation_dx0.0004_s9_f64.json", "precision, half drop, Δx 4e-4", "float64"),
    ("validation_dx0.0004_s9_f32.json", "precision, half drop, Δx 4e-4", "float32"),
)


def legacy_points():
    conv = json.loads((RESULTS / LEGACY_LADDERS[0][0]).read_text())
    pts = []
    for name, family in LEGACY_LADDERS:
        for r in json.loads((RESULTS / name).read_text())["runs"]:
            pts.append(
                {
                    "label": f"Δx {r['dx']:g}",
                    "family": family,
                    "wall_s": r["wall_s"],
                    "d_max": r["summary"]["d_max"],
                    "d_min": r["summary"]["d_min"],
                }
            )
    for name, family, label in LEGACY_SINGLE_RUNS:
        r = json.loads((RESULTS / name).read_text())["runs"][0]
        if r["ok"]:
            pts.append(
                {
                    "label": label,
                    "family": family,
                    "wall_s": r["wall_total"],
                    "d_max": r["summary"]["d_max"],
                    "d_min": r["summary"]["d_min"],
                }
            )
    for c in json.loads((RESULTS / "stability_map_dx0.0008.json").read_text())["cells"]:
        if not c["name"].startswith("Re=5") or c["status"] != "ok":
            continue
        # wall times of session 4's code (the step was slower then)
        fam = {"dt": "Δt policy, Δx 8e-4", "c": "sound speed, Δx 8e-4"}.get(
            c["group"], "shifting / art. stress, Δx 8e-4"
        ) + " (session 4)"
        pts.append(
            {
                "label": c["name"].replace("Re=5 ", ""),
                "family": fam,
                "wall_s": c["wall_s"],
                "d_max": c["summary"]["d_max"],
                "d_min": c["summary"]["d_min"],
            }
        )
    refs = {q: _reference(conv, q) for q in QUANTITIES}
    for p in pts:
        for q in QUANTITIES:
            p[f"err_{q}"] = abs(p[q] - refs[q][0])
    return pts, refs


def legacy_scatter():
    """Half the spread of d_max and d_min over sessions 9–12's validation runs at Δx = 4e-4
    (float64, stable Δt, half drop, the bound 1.5) perturbed by at most 1e-4 Δx."""
    runs = [
        r
        for r in json.loads((RESULTS / "perturbation_sensitivity.json").read_text())
        if r["eps"] <= 1e-4
        and abs(r.get("dx", 4e-4) - 4e-4) < 1e-12
        and r["mirror_x"]
        and r["precision"] == "float64"
        and r["dt_policy"] == "auto"
        and r.get("solver") == {}
        and abs(r.get("dt", 0.0) - 1.0416666666666666e-05) < 1e-12  # the bound 1.5
    ]
    out = {"n_runs": len(runs)}
    for q in QUANTITIES:
        v = [r[q] for r in runs]
        out[q] = 0.5 * (max(v) - min(v))
    return out


def main_legacy():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts, refs = legacy_points()
    scatter = legacy_scatter()
    out = {"validation": {"reference": refs, "points": pts, "single_run_scatter": scatter}}
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    markers = dict(zip(sorted({p["family"] for p in pts}), "osd^v<>PX*hH8", strict=False))
    for ax, q in zip(axes, QUANTITIES, strict=True):
        key = f"err_{q}"
        for fam, m in markers.items():
            sel = [p for p in pts if p["family"] == fam]
            ax.scatter([p["wall_s"] for p in sel], [p[key] for p in sel], marker=m, label=fam)
            for p in sel:
                ax.annotate(p["label"], (p["wall_s"], p[key]), fontsize=6)
        ax.axhline(
            scatter[q],
            color="0.5",
            ls=":",
            label=f"single-run scatter at Δx 4e-4 (±{scatter[q]:.3f}, {scatter['n_runs']} runs)",
        )
        front = pareto(pts, key)
        ax.plot([p["wall_s"] for p in front], [p[key] for p in front], "k--", lw=0.8)
        out["validation"][f"pareto_{q}"] = [p["label"] for p in front]
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="wall time of the run [s]",
            ylabel=f"|{q} − reference|",
            title=f"sessions 1–12's defaults: {q} (reference {refs[q][0]:.4f}, {refs[q][1]})",
        )
        ax.title.set_fontsize(8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(RESULTS / "speed_accuracy_s12.png", dpi=110)
    (RESULTS / "speed_accuracy_s12.json").write_text(json.dumps(out, indent=1))
    for q in QUANTITIES:
        print(f"{q}: reference {refs[q][0]:.4f} ({refs[q][1]})")
        for p in sorted(pts, key=lambda p: p["wall_s"]):
            print(f"   {p['label']:40s} {p['wall_s']:8.1f} s  error {p[f'err_{q}']:.4f}")
        print("   Pareto front:", out["validation"][f"pareto_{q}"])


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--legacy", action="store_true", help="the chart of sessions 1–12's defaults")
    ap.add_argument(
        "--write-front",
        action="store_true",
        help="also write vesph_jax/data/accuracy_front.json (what vesph run --accuracy reads)",
    )
    a = ap.parse_args()
    if a.legacy:
        main_legacy()
    else:
        main_today(a.write_front)
