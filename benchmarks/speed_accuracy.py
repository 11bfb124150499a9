"""The speed–accuracy chart of the drop impact, and the front `vesph run --accuracy` picks from.

    python benchmarks/speed_accuracy.py            # today's defaults (session 13 on)
    python benchmarks/speed_accuracy.py --legacy   # the chart of sessions 1–12's defaults

No runs of its own: it charts measured runs of the validation case (Re = 5, Wi = 1, β = 0.1, T to
6) with today's defaults (the released wall, the velocity bound 4 × the impact speed):

* the ensembles of `perturbation_sensitivity.py` (runs whose initial lattice is perturbed by
  ε = 1e-4 Δx, one record per run, grouped by Δx, precision, Δt policy and kernel; only the
  records of `TODAY_COMMITS`, the code of sessions 13 on) and of `drop_convergence.py
  --ensemble` at 2.5e-4 and 1.6e-4;
* the exact-lattice Δx ladders of `drop_convergence.py` (the cubic spline, the default, and the
  Wendland C2 kernel);
* session 12's single runs at other constant Δt (`contact_line.py`, the released wall with the
  bound 1.5: Δt 1.22×, 1.02× and 0.61× today's automatic one).

For each configuration it gives the signed error of the mean of d_max and d_min against a
reference, relative to it, with two standard errors, and the **single-run error bound**
|mean − reference| + 2 s.d. of single runs (for a configuration of fewer than three runs the
s.d. is borrowed from the ensemble of the same precision nearest in Δx, and the row says so).
The reference is the Richardson estimate of the exact-lattice cubic ladder where its finest
three runs converge monotonically with an observed order in [0.5, 3], else its finest run
(Δx = 1e-4 today: no order). That reference is one run, so it carries a single run's scatter:
the s.d. of the ensemble at the finest Δx that has one (1.6e-4), stated as the reference's
uncertainty. Wall time: for the automatic-Δt cubic ensembles that `front_timing.py` timed, its
median of `vesph run` end to end, alone on the machine in interleaved rounds; otherwise the
median rollout time of the configuration's runs plus the largest compile time among them (a fresh `vesph run`-like cost, imports excluded); most ensemble runs
shared the 2-core CPU with one other run, so they can be up to ~2× the time of a run alone (the
float64 validation run alone: 26–29 s of rollout, 47–50 s end to end, session 17).

The Pareto front of the single-run error bound (max over d_max and d_min) against wall time,
over the configurations `vesph run` can be told with `--dx` and `--precision` at the automatic
Δt and the default kernel, goes to `vesph_jax/data/accuracy_front.json`: `vesph run
--accuracy TOL` picks its cheapest row whose bound is ≤ TOL. The Re = 0.2 bounce gets the same
chart for h_max (its ladder and its ensembles at 8e-4 and 4e-4; reference by the same rule).

Writes ``benchmarks/results/speed_accuracy.json`` and ``.png`` (``--legacy``:
``speed_accuracy_s12.json`` / ``.png``, the chart of sessions 1–12's model, with the Adami wall
as is and the bound 1.5).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
FRONT = Path(__file__).resolve().parents[1] / "vesph_jax" / "data" / "accuracy_front.json"

#: the commits (prefixes) whose `perturbation_sensitivity.py` records ran today's defaults
#: (sessions 13–18; the first-order step, α = 0.1, the Adami wall as is or the bound 1.5 before
#: them). e2a5627's two float32 records repeat cd728ff's seeds 0 and 1 to the last digit and
#: 5659ef5's ran the Kahan position sums (an option, off by default): both left out.
TODAY_COMMITS = (
    "cd728ff",
    "1e95eb4",
    "640b345",
    "d26e374",
    "b85f035",
    "66cff24",
    "aecc099",
    "1eab17e",
)
QUANTITIES = ("d_max", "d_min")


def _reference(conv, q):
    e = conv.get("estimates", {}).get(q, {})
    # a scheme of at most second order: an observed order far outside (0.5, 3) says the three
    # runs are not in the asymptotic range, and a Richardson estimate from them would be chance
    if e.get("order") is not None and 0.5 <= e["order"] <= 3.0:
        return e["richardson"], f"Richardson estimate (order {e['order']:.2f})"
    finest = min(conv["runs"], key=lambda r: r["dx"])
    return finest["summary"][q], f"finest run, Δx = {finest['dx']:g}"


def _wall(timings: list[dict]) -> float:
    """Median rollout time plus the largest compile time of a configuration's runs [s]."""
    run = statistics.median(t["run"] for t in timings)
    return run + max(t.get("compile", 0.0) + t.get("allocate", 0.0) for t in timings)


def _dt_label(policy, dt) -> str:
    if policy in ("auto", "paper"):
        return {"auto": "auto Δt", "paper": "paper's Δt (1e-6 s)"}[policy]
    return f"Δt {float(dt):.3g} s"


def _group_records(records: list[dict]) -> dict:
    groups: dict = {}
    for r in records:
        key = (
            float(r.get("dx", 4e-4)),
            r["precision"],
            r["dt_policy"],
            r.get("solver", {}).get("kernel", "cubic_spline"),
        )
        groups.setdefault(key, []).append(r)
    return groups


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


def ensemble_configurations() -> list[dict]:
    """One row per (Δx, precision, Δt policy, kernel) of today's perturbed runs."""
    recs = [
        r
        for r in json.loads((RESULTS / "perturbation_sensitivity.json").read_text())
        if str(r.get("commit", ""))[:7] in TODAY_COMMITS
        and r["eps"] == 1e-4
        and r["mirror_x"]
        and set(r.get("solver", {})) <= {"kernel"}
    ]
    for name in ("drop_convergence_validation_ensemble.json",):
        for r in json.loads((RESULTS / name).read_text())["runs"]:
            if abs(r["dx"] - 4e-4) > 1e-12:  # 4e-4 runs: perturbation_sensitivity.py's records
                recs.append(dict(_ladder_run(r, name), solver={}, timing=r["timing"]))
    rows = []
    for (dx, prec, policy, kernel), rs in sorted(_group_records(recs).items(), key=str):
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
        for q in QUANTITIES:
            v = [r[q] for r in rs]
            row[q] = statistics.fmean(v)
            row[f"{q}_sd"] = statistics.stdev(v) if len(v) > 1 else None
        rows.append(row)
    return rows


def single_configurations() -> list[dict]:
    """Exact-lattice ladders and session 12's constant-Δt runs: one run per row."""
    rows = []
    for name, kernel in (
        ("drop_convergence_validation.json", "cubic_spline"),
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
        if not key.startswith("released dx=0.0004"):
            continue
        rows.append(
            dict(
                dx=r["dx"],
                precision="float64",
                dt_policy=f"{r['dt']:.4g}",
                dt=r["dt"],
                n_steps=r["steps"],
                kernel="cubic_spline",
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
    # the released_series run repeats `released dx=0.0004 div=1` (the same numbers)
    seen, out = set(), []
    for r in rows:
        k = (r["dx"], r["dt"], r["kernel"], r["d_max"])
        if k not in seen:
            seen.add(k)
            out.append(r)
    return out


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
    if row["dt_policy"] != "auto":
        s += ", " + _dt_label(row["dt_policy"], row["dt"])
    if row["kernel"] == "wendland_c2":
        s += ", W"
    return s + (" exact" if row.get("exact_lattice") else f" (n={row['n']})")


def attach_errors(rows, refs, ens_rows):
    """Signed relative error of the mean, 2 s.e., and the single-run bound |bias| + 2 s.d."""
    for row in rows:
        row["is_reference"] = bool(row.get("exact_lattice")) and all(
            row[q] == refs[q][0] for q in QUANTITIES
        )
        row["family"] = _family(row)
        row["label"] = _label(row)
        for q in QUANTITIES:
            ref = refs[q][0]
            row[f"rel_err_{q}"] = (row[q] - ref) / ref
            sd, borrowed = row.get(f"{q}_sd"), None
            if sd is None or row["n"] < 3:
                same = [
                    e
                    for e in ens_rows
                    if e["precision"] == row["precision"]
                    and e["kernel"] == row["kernel"]
                    and e["n"] >= 3
                ] or [e for e in ens_rows if e["precision"] == row["precision"] and e["n"] >= 3]
                near = min(same, key=lambda e: (abs(np.log(e["dx"] / row["dx"])), -e["n"]))
                sd, borrowed = near[f"{q}_sd"], _label(near)
            row[f"rel_se2_{q}"] = 2 * sd / np.sqrt(row["n"]) / ref
            row[f"single_run_bound_{q}"] = abs(row[q] - ref) / ref + 2 * sd / ref
            row[f"sd_borrowed_from_{q}"] = borrowed
        row["single_run_bound"] = max(row[f"single_run_bound_{q}"] for q in QUANTITIES)


def apply_front_timing(rows) -> bool:
    """Replace the wall time of the automatic-Δt cubic ensembles by `front_timing.py`'s median of
    `vesph run` end to end, measured alone in interleaved rounds, where it has one."""
    path = RESULTS / "front_timing.json"
    if not path.exists():
        return False
    timed = {(r["dx"], r["precision"]): r for r in json.loads(path.read_text())["rows"]}
    for row in rows:
        t = timed.get((row["dx"], row["precision"]))
        if (
            t is not None
            and not row.get("exact_lattice")
            and row["dt_policy"] == "auto"
            and row["kernel"] == "cubic_spline"
        ):
            row["wall_s_ensemble"] = row["wall_s"]
            row["wall_s"] = t["wall_s"]
            row["wall_source"] = "front_timing.json (vesph run end to end, alone, median)"
    return True


def pareto(rows, key):
    front, best = [], np.inf
    for p in sorted(rows, key=lambda p: p["wall_s"]):
        if p[key] < best:
            front.append(p)
            best = p[key]
    return front


def reference_uncertainty(ens_rows, refs) -> dict:
    """The s.d. of single runs at the finest Δx with an ensemble (cubic, float64): the scatter the
    single-run reference carries, relative to the reference."""
    cands = [
        e
        for e in ens_rows
        if e["kernel"] == "cubic_spline"
        and e["precision"] == "float64"
        and e["dt_policy"] == "auto"
        and e["n"] >= 3
    ]
    fin = min(cands, key=lambda e: e["dx"])
    return {
        "dx": fin["dx"],
        "n": fin["n"],
        **{f"rel_sd_{q}": fin[f"{q}_sd"] / refs[q][0] for q in QUANTITIES},
    }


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


def write_front(rows, refs, unc, command: str) -> list[dict]:
    """The CLI's table: the front over what `--dx` and `--precision` select (automatic Δt,
    cubic kernel), each row with its measured errors."""
    cli = [
        r
        for r in rows
        if r["dt_policy"] == "auto"
        and r["kernel"] == "cubic_spline"
        and not r.get("is_reference")  # its error is zero by construction
    ]
    # per (Δx, precision) the ensemble, else the exact-lattice run
    best: dict = {}
    for r in cli:
        k = (r["dx"], r["precision"])
        if k not in best or r["n"] > best[k]["n"]:
            best[k] = r
    front = pareto(list(best.values()), "single_run_bound")
    keep = (
        "dx",
        "precision",
        "n",
        "wall_s",
        "single_run_bound",
        "single_run_bound_d_max",
        "single_run_bound_d_min",
        "rel_err_d_max",
        "rel_err_d_min",
        "min_pair_over_dx",
        "source",
        "wall_source",
    )
    table = {
        "what": "the Pareto front of the single-run error bound |mean - reference| + 2 s.d. "
        "(relative; the larger of d_max and d_min) against wall time, for the validation case "
        "(Re = 5, Wi = 1, beta = 0.1, T to 6) at the automatic time step with the cubic spline",
        "command": command,
        "reference": {q: {"value": refs[q][0], "how": refs[q][1]} for q in QUANTITIES},
        "reference_uncertainty": unc,
        "wall_time": "per row (wall_source): vesph run end to end alone, the median of "
        "interleaved rounds (front_timing.json), or the median rollout + largest compile of "
        "the ensemble's runs, most of them beside one other run (up to ~2x the time alone); "
        "2-core CPU",
        "rows": [
            {
                k: r.get(k, "ensemble runs (median rollout + compile)")
                if k == "wall_source"
                else r[k]
                for k in keep
            }
            for r in front
        ],
    }
    FRONT.parent.mkdir(exist_ok=True)
    FRONT.write_text(json.dumps(table, indent=1) + "\n")
    return front


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=RESULTS,
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
    except OSError:
        return ""


def main_today():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    conv = json.loads((RESULTS / "drop_convergence_validation.json").read_text())
    refs = {q: _reference(conv, q) for q in QUANTITIES}
    ens = ensemble_configurations()
    rows = ens + single_configurations()
    attach_errors(rows, refs, ens)
    apply_front_timing(rows)
    unc = reference_uncertainty(ens, refs)
    command = "python benchmarks/speed_accuracy.py"
    front = write_front(rows, refs, unc, command)
    re02 = re02_points()
    out = {
        "command": command,
        "commit": _commit(),
        "case": "validation: Re 5, Wi 1, beta 0.1, T 0..6, today's defaults",
        "reference": refs,
        "reference_uncertainty": unc,
        "configurations": rows,
        "cli_front": [r["label"] for r in front],
        "re0.2": re02,
    }
    fig, axes = plt.subplots(2, 2, figsize=(15, 11.5))
    fams = sorted({r["family"] for r in rows})
    colours = dict(zip(fams, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    style = dict(zip(fams, "osd^v<>PX*hH8", strict=False))
    for ax, q in zip(axes[0], QUANTITIES, strict=True):
        for fam in fams:
            sel = [r for r in rows if r["family"] == fam]
            ax.errorbar(
                [r["wall_s"] for r in sel],
                [100 * r[f"rel_err_{q}"] for r in sel],
                yerr=[100 * r[f"rel_se2_{q}"] if r["n"] > 1 else 0 for r in sel],
                fmt=style[fam],
                color=colours[fam],
                capsize=2,
                label=fam,
            )
            for r in sel:
                ax.annotate(r["label"], (r["wall_s"], 100 * r[f"rel_err_{q}"]), fontsize=6)
        band = 100 * 2 * unc[f"rel_sd_{q}"]
        span = ax.axhspan(
            -band,
            band,
            color="0.9",
            label=f"±2 s.d. of a single run at Δx {unc['dx']:g}: the reference's own scatter",
        )
        ax.axhline(0, color="0.5", lw=0.6)
        ax.set(
            xscale="log",
            xlabel="wall time of a run [s] (2-core CPU)",
            ylabel=f"({q} − reference) / reference [%]",
            title=f"validation case, {q}: mean ± 2 s.e. (reference {refs[q][0]:.4f}, {refs[q][1]})",
        )
        ax.title.set_fontsize(8)
        ax.legend(handles=[span], fontsize=6, loc="lower right")
    ax = axes[1, 0]
    for fam in fams:
        sel = [r for r in rows if r["family"] == fam]
        ax.scatter(
            [r["wall_s"] for r in sel],
            [100 * r["single_run_bound"] for r in sel],
            marker=style[fam],
            color=colours[fam],
        )
        for r in sel:
            ax.annotate(r["label"], (r["wall_s"], 100 * r["single_run_bound"]), fontsize=6)
    ax.plot(
        [r["wall_s"] for r in front],
        [100 * r["single_run_bound"] for r in front],
        "k--",
        lw=0.8,
        label="Pareto front of `vesph run --accuracy` (auto Δt, cubic)",
    )
    floor = 100 * 2 * max(unc[f"rel_sd_{q}"] for q in QUANTITIES)
    ax.axhline(floor, color="0.5", ls=":", label="2 s.d. of the reference (below: not resolved)")
    ax.set(
        xscale="log",
        yscale="log",
        xlabel="wall time of a run [s] (2-core CPU)",
        ylabel="single-run error bound [%]: |mean − ref| + 2 s.d., max of d_max, d_min",
        title="validation case: what one run can promise",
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
            f"{q}: reference {refs[q][0]:.4f} ({refs[q][1]}); its scatter (1 s.d. at Δx "
            f"{unc['dx']:g}, n = {unc['n']}): {100 * unc[f'rel_sd_{q}']:.2f} %"
        )
    print(
        f"{'configuration':44s} {'n':>3s} {'wall s':>7s} {'d_max %':>16s} {'d_min %':>16s} "
        f"{'1-run bound %':>13s} {'pair/dx':>7s}"
    )
    for r in sorted(rows, key=lambda r: r["wall_s"]):
        cells = [
            f"{100 * r[f'rel_err_{q}']:+6.2f} ± {100 * r[f'rel_se2_{q}']:4.2f}"
            if r["n"] > 1
            else f"{100 * r[f'rel_err_{q}']:+6.2f}        "
            for q in QUANTITIES
        ]
        print(
            f"{r['label']:44s} {r['n']:3d} {r['wall_s']:7.1f} {cells[0]:>16s} {cells[1]:>16s} "
            f"{100 * r['single_run_bound']:13.2f} {r['min_pair_over_dx']:7.3f}"
        )
    print("vesph run --accuracy front:", [r["label"] for r in front], "->", FRONT)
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
    (main_legacy if ap.parse_args().legacy else main_today)()
