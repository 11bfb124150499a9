"""`vesph run --accuracy`: the measured speed–accuracy front of the drop impact.

The front is `data/accuracy_front.json`, written by `benchmarks/speed_accuracy.py` from measured
runs of the validation case (Re = 5, Wi = 1, β = 0.1, T to 6, today's defaults, the automatic Δt,
the cubic spline): for each particle spacing and precision measured, the **single-run error
bound** |mean − reference| / reference + 2 s.d. / reference of d_max and d_min (the larger of the
two), from ensembles of runs whose initial lattices differ by 1e-4 Δx, and the wall time of a run
on the project's 2-core CPU. The reference is the finest run (Δx = 1e-4 m: the Δx ladder shows no
observed order), itself one run, whose scatter is stated as `reference_uncertainty` (the s.d. of
single runs at the finest Δx with an ensemble). A requested tolerance below twice that scatter
cannot be told from chance and is refused, as is one that no measured configuration meets.

Measured for the validation case only: for other Re, Wi, β the pick is a guide, not a
measurement (at Re = 0.2 h_max moves by 6 % from Δx = 8e-4 to 4e-4 and by 1.3 % beyond,
`benchmarks/results/speed_accuracy.json`, "re0.2").
"""

from __future__ import annotations

import json
import math
from importlib import resources


def load_front() -> dict:
    """The front table (`data/accuracy_front.json`): reference, its uncertainty, rows by wall time."""
    text = resources.files("vesph_jax").joinpath("data/accuracy_front.json").read_text()
    return json.loads(text)


def floor(front: dict) -> float:
    """The smallest tolerance the reference can resolve: 2 × its relative single-run s.d. (the
    larger of d_max and d_min)."""
    unc = front["reference_uncertainty"]
    return 2.0 * max(unc["rel_sd_d_max"], unc["rel_sd_d_min"])


def pick(tolerance: float, front: dict | None = None) -> dict:
    """The cheapest measured configuration whose single-run error bound is ≤ `tolerance`.

    Args:
        tolerance: relative error of d_max and d_min of one run, e.g. 0.03 for 3 %; in (0, 1).
        front: the table (default: `load_front()`).

    Returns:
        The row: `dx` [m], `precision`, `single_run_bound`, `wall_s`, `n` (runs measured), ...

    Raises:
        ValueError: naming `--accuracy` and the attainable range, for a tolerance outside (0, 1),
            below the reference's resolution, or below every measured bound.
    """
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance)):
        raise ValueError(f"--accuracy must be a finite number in (0, 1), got {tolerance!r}")
    if not 0.0 < tolerance < 1.0:
        raise ValueError(
            f"--accuracy is a relative error in (0, 1) (e.g. 0.03 for 3 %), got {tolerance!r}"
        )
    front = load_front() if front is None else front
    rows = sorted(front["rows"], key=lambda r: r["wall_s"])
    best = min(r["single_run_bound"] for r in rows)
    lo = floor(front)
    if tolerance < lo:
        raise ValueError(
            f"--accuracy {tolerance:g} is below what the reference resolves: the converged "
            f"d_max and d_min of the validation case are known to ±{lo:.3g} only (2 s.d. of a "
            f"single run at the finest measured ensemble); the measured front reaches "
            f"{best:.3g}: use --accuracy >= {best:.3g}"
        )
    for r in rows:
        if r["single_run_bound"] <= tolerance:
            return r
    raise ValueError(
        f"--accuracy {tolerance:g}: no measured configuration promises it; the measured front "
        f"reaches {best:.3g}: use --accuracy >= {best:.3g}"
    )


def describe(row: dict) -> str:
    """One line for the user: what `pick` chose and what was measured for it."""
    return (
        f"dx = {row['dx']:g} m, {row['precision']} (validation case, {row['n']} runs measured: "
        f"single-run error bound {100 * row['single_run_bound']:.2g} %, about "
        f"{row['wall_s']:.0f} s a run on a 2-core CPU)"
    )
