"""`vesph run --accuracy`: the measured speed–accuracy front of the drop impact.

The front (`data/accuracy_front.json`) is written by `benchmarks/speed_accuracy.py
--write-front` from measured runs of the validation case (Re = 5, Wi = 1, β = 0.1, T to 6, the
drop's defaults, the automatic Δt): per precision and particle spacing, an ensemble of runs whose
initial lattices differ by 1e-4 Δx gives the mean and the single-run s.d. of d_max and d_min.

**What a row promises** (`single_run_error`, relative, the larger over d_max and d_min): an
approximate 95 % range of one run's deviation from the reference,

    e = |mean − ref| / ref + √((k_n s)² + (k_r s_r)²) / ref,

with s the configuration's single-run s.d. over n runs and k_n = t₀.₉₇₅,ₙ₋₁ √(1 + 1/n) its
prediction-interval factor (normal approximation, Student t), and s_r, k_r the same for the
reference: the reference is one run (the finest of the Δx ladder, 1e-4 m; the ladder shows no
observed order, so no Richardson estimate), so it carries a single run's scatter, taken as the
s.d. pooled over the ensembles at the finer spacings (2.5e-4 and 1.6e-4 m) with k_r = t₀.₉₇₅ at
their pooled degrees of freedom. The reference's own discretisation error is not in e: the
ladder does not converge monotonically, so it is unknown (its finest step moved d_max by 0.6 %).
"Within e of the reference" thus means: of the result one run at Δx = 1e-4 would give. e is the
larger of two separate 95 % ranges, so both quantities hold at once with at least 90 %. The
reference's scatter is a rough estimate: it rests on six runs, the exact-lattice run at 1.6e-4
lies 3.8 of those s.d. from its ensemble's mean in d_max, and the single-run s.d. at 4e-4 is
1.5–2 times the pooled one; and the 4e-4 float32 d_min sample is bimodal (ten runs 0.35–1.2 %
below the reference, two 1.4 % above), which the normal approximation does not describe.

The pick is the cheapest row of the run's precision whose e is ≤ the tolerance. A tolerance
below every measured e is refused with the attainable value; below k_r s_r the reference itself
cannot tell configurations apart. Measured for the validation case with the defaults only: with
other Re, Wi, β or T_end the pick is a guide, not a measurement, and changed scene or solver
choices are refused (`cli`).
"""

from __future__ import annotations

import json
import math
from importlib import resources

QUANTITIES = ("d_max", "d_min")


class FrontError(ValueError):
    """The front file is missing or malformed."""


def t_quantile(df: int, p: float = 0.975) -> float:
    """Student-t quantile (scipy)."""
    from scipy.stats import t

    return float(t.ppf(p, df))


def prediction_factor(n: int) -> float:
    """k_n = t₀.₉₇₅,ₙ₋₁ √(1 + 1/n): a 95 % prediction interval of one more run is mean ± k_n s
    for a normal sample of n runs with s.d. s."""
    if n < 2:
        raise ValueError(f"a prediction interval needs n >= 2 runs, got {n}")
    return t_quantile(n - 1) * math.sqrt(1.0 + 1.0 / n)


def single_run_error(bias: float, sd: float, n: int, ref_halfwidth: float) -> float:
    """|bias| + √((k_n sd)² + ref_halfwidth²), all relative to the reference (module docstring)."""
    return abs(bias) + math.hypot(prediction_factor(n) * sd, ref_halfwidth)


def pareto(rows: list[dict], key: str = "single_run_error") -> list[dict]:
    """Rows no other row beats in both wall time and `key` (ties in wall time: the smaller key)."""
    front, best = [], math.inf
    for r in sorted(rows, key=lambda r: (r["wall_s"], r[key])):
        if r[key] < best:
            front.append(r)
            best = r[key]
    return front


def build_front(rows: list[dict]) -> dict[str, list[dict]]:
    """Per precision, the Pareto front of `single_run_error` against `wall_s`."""
    return {
        p: pareto([r for r in rows if r["precision"] == p])
        for p in sorted({r["precision"] for r in rows})
    }


def load_front() -> dict:
    """The front table (`data/accuracy_front.json`)."""
    try:
        text = resources.files("vesph_jax").joinpath("data/accuracy_front.json").read_text()
        front = json.loads(text)
        _ = front["reference_uncertainty"]["halfwidth"]
        for rows in front["fronts"].values():
            for r in rows:
                _ = float(r["dx"]), float(r["wall_s"]), float(r["single_run_error"]), int(r["n"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise FrontError(
            f"--accuracy: the measured front vesph_jax/data/accuracy_front.json is missing or "
            f"malformed ({e!r}); reinstall the package or run "
            "`python benchmarks/speed_accuracy.py --write-front`"
        ) from None
    return front


def pick(tolerance: float, precision: str, front: dict | None = None) -> dict:
    """The cheapest measured row of `precision` whose `single_run_error` is ≤ `tolerance`.

    Args:
        tolerance: relative error of one run's d_max and d_min, e.g. 0.05 for 5 %; in (0, 1).
        precision: "float32" or "float64" (the run's).
        front: the table (default: `load_front()`).

    Returns:
        The row: `dx` [m], `precision`, `single_run_error`, `wall_s`, `n` (runs measured), ...

    Raises:
        ValueError: naming `--accuracy` and the attainable value, for a tolerance outside
            (0, 1) or below every measured row of that precision.
    """
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance)):
        raise ValueError(f"--accuracy must be a finite number in (0, 1), got {tolerance!r}")
    if not 0.0 < tolerance < 1.0:
        raise ValueError(
            f"--accuracy is a relative error in (0, 1) (e.g. 0.05 for 5 %), got {tolerance!r}"
        )
    front = load_front() if front is None else front
    rows = sorted(front["fronts"].get(precision, []), key=lambda r: r["wall_s"])
    if not rows:
        raise ValueError(f"--accuracy: no measured front for --precision {precision}")
    best = min(rows, key=lambda r: r["single_run_error"])
    for r in rows:
        if r["single_run_error"] <= tolerance:
            return r
    ref = max(front["reference_uncertainty"]["halfwidth"].values())
    raise ValueError(
        f"--accuracy {tolerance:g}: no measured {precision} configuration is known to be "
        f"within it; the best is {best['single_run_error']:.3g} (dx = {best['dx']:g} m): use "
        f"--accuracy >= {best['single_run_error']:.3g} (the reference itself is known to "
        f"+-{ref:.2g} only)"
    )


def describe(row: dict) -> str:
    """One line for the user: what `pick` chose and what was measured for it."""
    return (
        f"dx = {row['dx']:g} m ({row['precision']}; measured for the validation case over "
        f"{row['n']} runs: one run's d_max and d_min each within "
        f"{100 * row['single_run_error']:.3g} % of the Δx = 1e-4 result (95 %), about "
        f"{row['wall_s']:.0f} s end to end without the PNG on a 2-core CPU)"
    )
