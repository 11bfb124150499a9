"""The paper's bouncing study (spec §7): β sweep and Weissenberg sweep, tables and figures.

The sweeps themselves are `vesph sweep` runs (Re = 0.2, Wi = 1 / β lists, the bouncing wall,
float64, T to 8):

    W="--set wall_suction=false --set wall_adhesion=false --set wall_normal_ghost=free"
    vesph sweep --re 0.2 --wi 1 --beta 0,0.01,0.02,0.05,0.1,0.2,0.4 --dx 8e-4 --t-end 8 \\
        --precision float64 $W --out beta_sweep_dx8e-4.h5
    vesph sweep --re 0.2 --wi 0.01,0.02,0.05,0.1,0.2,0.3,0.5,1,2,3,4,6,8,10 \\
        --beta 0.01,0.05,0.1 --dx 8e-4 --t-end 8 --precision float64 $W --out wi_sweep_dx8e-4.h5

then

    python benchmarks/paper_sweeps.py --beta beta_sweep_dx8e-4.h5 --wi wi_sweep_dx8e-4.h5 \\
        --out benchmarks/results/paper_sweeps_dx8e-4

writes PREFIX.json (h_max, d_max, d_min of every member, the paper's values, the commands and
wall times) and PREFIX.png (h_max against β and against Wi, the paper's β values marked).
`--beta` and `--wi` take several files (sweeps split into groups of members that share a Δt,
e.g. at Δx = 4e-4 where β = 0.4's viscous limit would set a 6× smaller Δt for every member);
their members are merged, and `--wi` may be left out.
"""

from __future__ import annotations

import argparse
import json

import h5py
import numpy as np

#: spec §7 (the paper, Fig. 6): Re = 0.2, Wi = 1, h_max against β (0 = no bounce)
PAPER_BETA = {0.4: 0.0, 0.2: 0.027, 0.1: 0.161, 0.05: 0.356, 0.02: 0.595, 0.01: 0.734, 0.0: 0.872}


def read(path):
    with h5py.File(path, "r") as f:
        m = {k: f["members"][k][()] for k in f["members"]}
        attrs = dict(f.attrs)
        out = {
            "file": path,
            "command_line": str(attrs.get("command_line", "")),
            "dt": float(attrs["dt"]),
            "n_steps": int(attrs["n_steps"]),
            "timing": json.loads(attrs["timing"]) if "timing" in attrs else None,
            "members": {k: np.asarray(v).tolist() for k, v in m.items()},
            "T": f["series"]["T"][()].tolist(),
            "height": f["series"]["height"][()].tolist(),
        }
    return out


def merge(paths):
    """Members of several sweep files (each with its own Δt, steps and timing) as one sweep."""
    parts = [read(p) for p in paths]
    members = {k: sum((q["members"][k] for q in parts), []) for k in parts[0]["members"]}
    return {"files": parts, "members": members}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--beta", nargs="+", required=True, help="β-sweep file(s) (Wi = 1)")
    ap.add_argument("--wi", nargs="*", default=[], help="Wi-sweep file(s)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--dx", type=float, default=8e-4, help="Δx of the runs [m] (labels)")
    a = ap.parse_args()
    b = merge(a.beta)
    w = merge(a.wi) if a.wi else None
    rows = []
    order = np.argsort(b["members"]["beta"])
    for k in order:
        beta, h = b["members"]["beta"][k], b["members"]["h_max"][k]
        ref = PAPER_BETA.get(round(beta, 6))
        rows.append(
            {
                "beta": beta,
                "h_max": h,
                "d_max": b["members"]["spread_max"][k],
                "paper": ref,
                "rel_diff": None if not ref else (h - ref) / ref,
            }
        )
    doc = {"beta_sweep": b, "beta_table": rows, "wi_sweep": w, "paper_beta": PAPER_BETA}
    with open(a.out + ".json", "w") as fh:
        json.dump(doc, fh, indent=1, default=float)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2 if w else 1, figsize=(11 if w else 5.5, 4), squeeze=False)
    ax = ax[0]
    ax[0].plot(
        [r["beta"] for r in rows],
        [r["h_max"] for r in rows],
        "o-",
        label=f"vesph_jax, dx = {a.dx:g} m",
    )
    ax[0].plot(list(PAPER_BETA), list(PAPER_BETA.values()), "ks", mfc="none", label="paper")
    ax[0].set_xlabel("beta")
    ax[0].set_ylabel("h_max / d0")
    ax[0].set_title("Re = 0.2, Wi = 1")
    ax[0].legend()
    if w:
        wm = w["members"]
        for beta in sorted(set(wm["beta"])):
            k = [i for i, v in enumerate(wm["beta"]) if v == beta]
            if len(k) < 2:  # e.g. the Wi = 1 members of β-sweep files given to --wi as well
                continue
            kk = np.array(k)[np.argsort(np.array(wm["wi"])[k])]
            ax[1].semilogx(
                np.array(wm["wi"])[kk], np.array(wm["h_max"])[kk], "o-", label=f"beta = {beta:g}"
            )
        ax[1].axhline(0.5 * a.dx / 0.02, color="0.6", ls=":", label="bounce threshold")
        ax[1].set_xlabel("Wi")
        ax[1].set_ylabel("h_max / d0")
        ax[1].set_title("Re = 0.2: h_max against Wi (cf. paper Fig. 7)")
        ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out + ".png", dpi=110)
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
