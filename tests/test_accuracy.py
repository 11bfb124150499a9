"""`vesph run --accuracy`: the pick from the measured front, and its refusals.

The selection is tested on a synthetic front (so the test does not restate the measured
numbers); the committed front is checked for the properties a Pareto front has and for rows
that `vesph run` accepts.
"""

from __future__ import annotations

import pytest

from vesph_jax import accuracy
from vesph_jax.cli import build_parser, main, options_from_args

SYNTHETIC = {
    "reference_uncertainty": {"rel_sd_d_max": 0.002, "rel_sd_d_min": 0.005},  # floor 0.01
    "rows": [
        {"dx": 1.6e-4, "precision": "float64", "n": 3, "wall_s": 1000.0, "single_run_bound": 0.012},
        {"dx": 8e-4, "precision": "float32", "n": 6, "wall_s": 10.0, "single_run_bound": 0.08},
        {"dx": 4e-4, "precision": "float64", "n": 24, "wall_s": 70.0, "single_run_bound": 0.025},
    ],
}


@pytest.mark.parametrize(
    "tol,dx",
    [(0.5, 8e-4), (0.08, 8e-4), (0.079, 4e-4), (0.025, 4e-4), (0.02, 1.6e-4), (0.012, 1.6e-4)],
)
def test_pick_is_the_cheapest_row_within_the_tolerance(tol, dx):
    assert accuracy.pick(tol, SYNTHETIC)["dx"] == dx


@pytest.mark.parametrize(
    "tol,needle",
    [
        (0.011, "no measured configuration promises it"),
        (0.005, "below what the reference resolves"),
        (0.0, "in (0, 1)"),
        (1.0, "in (0, 1)"),
        (float("nan"), "finite"),
    ],
)
def test_pick_refuses(tol, needle):
    with pytest.raises(ValueError, match="--accuracy") as e:
        accuracy.pick(tol, SYNTHETIC)
    assert needle in str(e.value)


def test_committed_front_is_a_pareto_front_of_valid_runs():
    front = accuracy.load_front()
    rows = sorted(front["rows"], key=lambda r: r["wall_s"])
    assert rows
    bounds = [r["single_run_bound"] for r in rows]
    # slower rows on a front are strictly more accurate
    assert all(a > b for a, b in zip(bounds, bounds[1:], strict=False)), bounds
    for r in rows:
        # the bound is |bias| + 2 s.d. >= |bias| of each quantity
        assert r["single_run_bound"] >= abs(r["rel_err_d_max"])
        assert r["single_run_bound"] >= abs(r["rel_err_d_min"])
        assert r["single_run_bound"] >= accuracy.floor(front)
    # every row is a run `vesph run` accepts, and the loosest tolerance picks the fastest row
    r = accuracy.pick(0.99, front)
    assert r == rows[0]
    args = build_parser().parse_args(["run", "--accuracy", "0.99", "--quiet"])
    args.given_tokens = ["run", "--accuracy", "0.99", "--quiet"]
    opts, _, _ = options_from_args(args)
    assert (opts.dx, opts.precision) == (r["dx"], r["precision"])


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--dx", "4e-4"], "drop --dx"),
        (["--precision=float64"], "drop --precision"),
        (["--dt", "paper"], "--dt auto"),
        (["--accuracy", "1e-4"], "below what the reference resolves"),
    ],
)
def test_cli_accuracy_conflicts_refused(extra, needle, capsys):
    code = main(["run", "--accuracy", "0.5", *extra, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert needle in err
