"""Wall time of `vesph run` end to end for the configurations of the speed–accuracy front.

    python benchmarks/front_timing.py [--rounds 3] [--dx 8e-4 4e-4] [--precision float32 float64]

Each configuration is one fresh `vesph run --dx DX --precision P --no-png --quiet` process (the
validation case, T to 6, the automatic Δt; imports, compile and the HDF5 file included, the JAX
persistent compilation cache off), timed in interleaved rounds so that every configuration
sees the same machine; the median over rounds is written to
`benchmarks/results/front_timing.json`. `speed_accuracy.py` takes these medians as the wall time
of the front's rows (the ensembles' own times were measured beside other runs). Run it alone on
the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from perturbation_sensitivity import code_version  # the sibling script (sys.path[0])

OUT = Path(__file__).resolve().parent / "results" / "front_timing.json"


def one(dx: float, precision: str, tmp: str) -> float:
    out = os.path.join(tmp, f"run_{dx:g}_{precision}.h5")
    cmd = [sys.executable, "-m", "vesph_jax.cli", "run", "--dx", repr(dx), "--precision",
           precision, "--no-png", "--quiet", "--out", out]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--dx", type=float, nargs="+", default=[8e-4, 4e-4])
    ap.add_argument("--precision", nargs="+", default=["float32", "float64"])
    a = ap.parse_args(argv)
    configs = [(dx, p) for dx in a.dx for p in a.precision]
    times: dict = {f"{dx:g} {p}": [] for dx, p in configs}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(a.rounds):
            for dx, p in configs:
                t = one(dx, p, tmp)
                times[f"{dx:g} {p}"].append(t)
                print(f"round {k}: dx {dx:g} {p}: {t:.1f} s", flush=True)
    rows = [
        {
            "dx": dx,
            "precision": p,
            "wall_s": statistics.median(times[f"{dx:g} {p}"]),
            "rounds": times[f"{dx:g} {p}"],
        }  # fmt: skip
        for dx, p in configs
    ]
    OUT.write_text(
        json.dumps(
            {
                "command": "python benchmarks/front_timing.py " + " ".join(argv or sys.argv[1:]),
                "commit": code_version(),
                "jax": subprocess.run(
                    [sys.executable, "-c", "import jax; print(jax.__version__)"],
                    capture_output=True,
                    text=True,
                    check=False,
                ).stdout.strip(),
                "machine": platform.platform(),
                "cpus": os.cpu_count(),
                "what": "vesph run end to end (imports, compile, run, HDF5), the validation case "
                "at the automatic dt, median over interleaved rounds",
                "rows": rows,
            },
            indent=1,
        )
        + "\n"
    )
    for r in rows:
        print(f"dx {r['dx']:g} {r['precision']}: median {r['wall_s']:.1f} s over {a.rounds}")


if __name__ == "__main__":
    main()
