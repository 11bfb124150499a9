"""The speed–accuracy chart of the drop impact: error of d_max, d_min (and h_max) against wall time.

    python benchmarks/speed_accuracy.py

No runs of its own: it reads the measured runs of `drop_convergence.py` (Δx ladders, float64,
Δt from the stability limits: the half drop with mirror images, the default, run with today's
code and with session 7's slower step, and the whole drop of session 4), of `validation.py` (float32 and float64 at Δx = 4e-4) and of `stability_map.py`
(Δx = 8e-4, whole drop: multiples of the stable Δt,
the paper's fixed 1e-6 s, the sound speed, shifting and artificial-stress variants), and charts,
for the validation case (Re = 5, Wi = 1, β = 0.1), |d_max − d_max,ref| and |d_min − d_min,ref|
against the wall time of the run (imports excluded, compile included). The reference is the
Richardson estimate of the half drop's ladder where its three runs converge monotonically with
an observed order in [0.5, 3], else its finest run (said in the JSON). The Pareto front (no other point both faster and more
accurate) is drawn, and the scatter of single runs at Δx = 4e-4 (±half the spread over runs whose
initial positions differ by ≤ 1e-4 Δx, `perturbation_sensitivity.py`): errors below it are chance.
For Re = 0.2 the same for h_max from the Δx ladder with the released wall.
Writes ``benchmarks/results/speed_accuracy.json`` and ``.png``.

Wall times were measured on the 2-core CPU with other jobs sometimes running beside them: read
them as ±30 %.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def _reference(conv, q):
    e = conv.get("estimates", {}).get(q, {})
    # a scheme of at most second order: an observed order far outside (0.5, 3) says the three
    # runs are not in the asymptotic range (d_min scatters by ±5 % between single runs), and a
    # Richardson estimate from them would be chance
    if e.get("order") is not None and 0.5 <= e["order"] <= 3.0:
        return e["richardson"], f"Richardson estimate (order {e['order']:.2f})"
    finest = min(conv["runs"], key=lambda r: r["dx"])
    return finest["summary"][q], f"finest run, Δx = {finest['dx']:g}"


#: Δx ladders of the validation case: the half drop with mirror images (the default since
#: session 6; the reference) with today's code (the second-order step of session 9, α = 0.3), the
#: same ladder with session 8's first-order step and α = 0.1, with session 7's code (before the
#: fused row sums of session 8: the same solution as session 8 to round-off, a slower step), and
#: the whole drop of session 4 (all float64, stable Δt)
LADDERS = (
    # the wall as is and the bound 1.5 (the defaults of sessions 1–12; session 13's defaults
    # have no converged reference yet: their ladder is not monotone)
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
SINGLE_RUNS = (
    ("validation_dx0.0004_s9_f64.json", "precision, half drop, Δx 4e-4", "float64"),
    ("validation_dx0.0004_s9_f32.json", "precision, half drop, Δx 4e-4", "float32"),
)


def points_validation():
    conv = json.loads((RESULTS / LADDERS[0][0]).read_text())
    pts = []
    for name, family in LADDERS:
        path = RESULTS / name
        if not path.exists():
            continue
        for r in json.loads(path.read_text())["runs"]:
            pts.append(
                {
                    "label": f"Δx {r['dx']:g}",
                    "family": family,
                    "wall_s": r["wall_s"],
                    "d_max": r["summary"]["d_max"],
                    "d_min": r["summary"]["d_min"],
                }
            )
    for name, family, label in SINGLE_RUNS:
        path = RESULTS / name
        if not path.exists():
            continue
        r = json.loads(path.read_text())["runs"][0]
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
    smap = RESULTS / "stability_map_dx0.0008.json"
    if smap.exists():
        for c in json.loads(smap.read_text())["cells"]:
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
    refs = {q: _reference(conv, q) for q in ("d_max", "d_min")}
    for p in pts:
        for q in ("d_max", "d_min"):
            p[f"err_{q}"] = abs(p[q] - refs[q][0])
    return pts, refs


def single_run_scatter():
    """Half the spread of d_max and d_min over the validation runs at Δx = 4e-4 (float64,
    stable Δt, half drop) whose initial positions differ by at most 1e-4 Δx
    (`perturbation_sensitivity.py`): errors below it cannot be told from one run's chance."""
    path = RESULTS / "perturbation_sensitivity.json"
    if not path.exists():
        return None
    runs = [
        r
        for r in json.loads(path.read_text())
        if r["eps"] <= 1e-4
        and abs(r.get("dx", 4e-4) - 4e-4) < 1e-12
        and r["mirror_x"]
        and r["precision"] == "float64"
        and r["dt_policy"] == "auto"
        # today's model: the records of session 9 on (which carry the solver overrides) with
        # none (earlier records ran the first-order step and α = 0.1)
        and r.get("solver") == {}
    ]
    if len(runs) < 2:
        return None
    out = {"n_runs": len(runs)}
    for q in ("d_max", "d_min"):
        v = [r[q] for r in runs]
        out[q] = 0.5 * (max(v) - min(v))
    return out


def pareto(pts, key):
    front, best = [], np.inf
    for p in sorted(pts, key=lambda p: p["wall_s"]):
        if p[key] < best:
            front.append(p)
            best = p[key]
    return front


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts, refs = points_validation()
    scatter = single_run_scatter()
    out = {"validation": {"reference": refs, "points": pts, "single_run_scatter": scatter}}
    fig, axes = plt.subplots(1, 3, figsize=(17, 5))
    markers = dict(zip(sorted({p["family"] for p in pts}), "osd^v<>PX*hH8", strict=False))
    for ax, q in zip(axes[:2], ("d_max", "d_min"), strict=True):
        key = f"err_{q}"
        for fam, m in markers.items():
            sel = [p for p in pts if p["family"] == fam]
            ax.scatter([p["wall_s"] for p in sel], [p[key] for p in sel], marker=m, label=fam)
            for p in sel:
                ax.annotate(p["label"], (p["wall_s"], p[key]), fontsize=6)
        if scatter is not None:
            ax.axhline(
                scatter[q],
                color="0.5",
                ls=":",
                label=f"single-run scatter at Δx 4e-4 (±{scatter[q]:.3f}, "
                f"{scatter['n_runs']} runs, ≤ 1e-4 Δx perturbations)",
            )
        front = pareto(pts, key)
        ax.plot([p["wall_s"] for p in front], [p[key] for p in front], "k--", lw=0.8)
        out["validation"][f"pareto_{q}"] = [p["label"] for p in front]
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="wall time of the run [s]",
            ylabel=f"|{q} − reference|",
            title=f"validation case: {q} (reference {refs[q][0]:.4f}, {refs[q][1]})",
        )
        ax.title.set_fontsize(8)
        ax.legend(fontsize=7)
    ax = axes[2]
    cpath = RESULTS / "drop_convergence_re0.2.json"
    if cpath.exists():
        conv = json.loads(cpath.read_text())
        ref, how = _reference(conv, "h_max")
        rows = []
        for r in conv["runs"]:
            rows.append(
                {
                    "label": f"Δx {r['dx']:g}",
                    "wall_s": r["wall_s"],
                    "h_max": r["summary"]["h_max"],
                    "err_h_max": abs(r["summary"]["h_max"] - ref),
                }
            )
        out["re0.2"] = {"reference": [ref, how], "points": rows}
        ax.plot([r["wall_s"] for r in rows], [r["err_h_max"] for r in rows], "o-")
        for r in rows:
            ax.annotate(r["label"], (r["wall_s"], r["err_h_max"]), fontsize=7)
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="wall time of the run [s]",
            ylabel="|h_max − reference|",
            title=f"Re = 0.2 bounce (released wall): reference {ref:.4f}, {how}",
        )
        ax.title.set_fontsize(8)
    else:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(RESULTS / "speed_accuracy.png", dpi=110)
    (RESULTS / "speed_accuracy.json").write_text(json.dumps(out, indent=1))
    for q in ("d_max", "d_min"):
        print(f"{q}: reference {refs[q][0]:.4f} ({refs[q][1]})")
        if scatter is not None:
            print(f"   single-run scatter at Δx 4e-4: ±{scatter[q]:.4f} ({scatter['n_runs']} runs)")
        for p in sorted(pts, key=lambda p: p["wall_s"]):
            print(f"   {p['label']:40s} {p['wall_s']:8.1f} s  error {p[f'err_{q}']:.4f}")
        print("   Pareto front:", out["validation"][f"pareto_{q}"])


if __name__ == "__main__":
    main()
