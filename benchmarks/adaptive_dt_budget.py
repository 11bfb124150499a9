"""Steps an adaptive acoustic Δt would take, from a finished run's per-interval maximum speed.

    vesph run --out run.h5 --no-png                   # the validation case (or any drop run)
    python benchmarks/adaptive_dt_budget.py run.h5 [--finer 1.8:3.2 1.8:4.5 --factor 2]

No simulation: it reads `/monitor/vmax` (the maximum fluid speed over each save interval) and
the run's `dt_info` attribute, and counts the steps of an acoustic limit 0.25 h / (c + v_k)
taken per save interval k from that interval's own maximum speed v_k (the other limits of the
run as they were), rounded up to whole steps per interval as `vesph run` does. It is a count of
what a variable-Δt policy could save, not a run: such a policy would have to predict v_k before
the interval. `--finer A:B` adds the count with the step divided by `--factor` for the save
intervals that start in [A, B) (units of d₀/V), and the ratio to the paper's 1e-6 s steps.
Prints a table and writes JSON next to the run (`RUN_adaptive_dt.json`) unless `--out` says
where.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np


def budget(path: str, windows: list[tuple[float, float]], factor: float) -> dict:
    with h5py.File(path, "r") as f:
        vmax = np.asarray(f["/monitor/vmax"][:], float)
        T = np.asarray(f["/series/T"][:], float)
        info = json.loads(f.attrs["dt_info"])
        c = float(f.attrs["c"])
        dt = float(f.attrs["dt"])
        h = float(f.attrs["h"]) if "h" in f.attrs else None
    lim = info["limits"]
    # h from the run's own acoustic limit 0.25 h / (c + v_bound)
    h = h if h is not None else 4.0 * lim["acoustic"] * (c + info["v_bound"])
    interval = dt * info["steps_per_save"]  # seconds per save interval
    others = min(v for k, v in lim.items() if k != "acoustic")
    dt_k = np.minimum(0.25 * h / (c + vmax), others)
    n_k = np.ceil(interval / dt_k * (1.0 - 1e-12))
    t0 = T[:-1]  # each interval's start
    paper = round(T[-1] * interval / (T[1] - T[0]) / 1e-6)
    out = {
        "run": str(path),
        "h": h,
        "c": c,
        "interval_s": interval,
        "vmax_per_interval": vmax.tolist(),
        "fixed_steps": int(info["steps_per_save"] * len(vmax)),
        "adaptive_steps": int(n_k.sum()),
        "paper_steps": int(paper),
        "windows": [],
    }
    for a, b in windows:
        sel = (t0 >= a - 1e-9) & (t0 < b - 1e-9)
        tot = int(n_k[~sel].sum() + np.ceil(factor * n_k[sel]).sum())
        out["windows"].append(
            {"T": [a, b], "factor": factor, "steps": tot, "paper_over": paper / tot}
        )
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="HDF5 file of `vesph run`")
    ap.add_argument("--finer", nargs="*", default=["1.8:3.2", "1.8:4.5"], metavar="A:B")
    ap.add_argument("--factor", type=float, default=2.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    windows = [tuple(float(x) for x in w.split(":")) for w in a.finer]
    r = budget(a.run, windows, a.factor)
    print(f"max speed per save interval [m/s]: {min(r['vmax_per_interval']):.2f}–"
          f"{max(r['vmax_per_interval']):.2f}")  # fmt: skip
    p = r["paper_steps"]
    print(f"fixed Δt of the run: {r['fixed_steps']} steps ({p / r['fixed_steps']:.2f} × fewer "
          f"than the paper's {p})")  # fmt: skip
    print(f"adaptive acoustic Δt per interval: {r['adaptive_steps']} steps "
          f"({p / r['adaptive_steps']:.2f} ×)")  # fmt: skip
    for w in r["windows"]:
        print(f"  ... with Δt / {w['factor']:g} over T in [{w['T'][0]:g}, {w['T'][1]:g}): "
              f"{w['steps']} steps ({w['paper_over']:.2f} ×)")  # fmt: skip
    out = Path(a.out) if a.out else Path(a.run).with_name(Path(a.run).stem + "_adaptive_dt.json")
    out.write_text(json.dumps(r, indent=1) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main()
