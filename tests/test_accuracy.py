"""`vesph run --accuracy`: the statistics of the front, the pick, and its refusals.

The statistics are checked against textbook Student-t values, the pick and the Pareto rule on
synthetic fronts (so the tests do not restate the measured numbers), the committed front for
the properties its construction guarantees and against its inputs' hashes, and the command line
at the level of `options_from_args` and `main()`; one short run (a synthetic front at
Δx = 1e-3, T to 0.1) checks that the run file records the pick.
"""

from __future__ import annotations

import hashlib
import math
import pathlib
import subprocess
import sys

import h5py
import pytest

from vesph_jax import accuracy, runfile
from vesph_jax.cli import UsageError, _apply_config, build_parser, main, options_from_args
from vesph_jax.drop_run import RunOptions


def test_prediction_factor_against_t_tables():
    # t_0.975 at 1, 5 and 23 degrees of freedom (any Student-t table): 12.706, 2.571, 2.069
    assert accuracy.prediction_factor(2) == pytest.approx(12.706 * math.sqrt(1.5), rel=1e-4)
    assert accuracy.prediction_factor(6) == pytest.approx(2.571 * math.sqrt(7 / 6), rel=1e-3)
    assert accuracy.prediction_factor(24) == pytest.approx(2.069 * math.sqrt(25 / 24), rel=1e-3)
    with pytest.raises(ValueError, match="n >= 2"):
        accuracy.prediction_factor(1)


def test_single_run_error_adds_the_bias_to_the_scatter_in_quadrature():
    k = 2.5706 * math.sqrt(7 / 6)  # t_0.975 at 5 degrees of freedom (t tables)
    e = accuracy.single_run_error(-0.01, 0.003, 6, 0.004)
    assert e == pytest.approx(0.01 + math.sqrt((k * 0.003) ** 2 + 0.004**2), rel=1e-4)


def _row(dx, p, wall, err, n=6):
    return {"dx": dx, "precision": p, "wall_s": wall, "single_run_error": err, "n": n}


def test_pareto_drops_dominated_rows_and_splits_by_precision():
    rows = [
        _row(8e-4, "float32", 10.0, 0.08),
        _row(6e-4, "float32", 30.0, 0.09),  # slower and worse: dominated
        _row(4e-4, "float32", 50.0, 0.03),
        _row(4e-4, "float32", 50.0, 0.04),  # a tie in time, worse: dominated
        _row(8e-4, "float64", 12.0, 0.07),
        _row(4e-4, "float64", 45.0, 0.035),
    ]
    fronts = accuracy.build_front(rows)
    assert [r["dx"] for r in fronts["float32"]] == [8e-4, 4e-4]
    assert [r["single_run_error"] for r in fronts["float32"]] == [0.08, 0.03]
    assert [r["dx"] for r in fronts["float64"]] == [8e-4, 4e-4]


SYNTHETIC = {
    "reference_uncertainty": {"halfwidth": {"d_max": 0.004, "d_min": 0.015}},
    "fronts": {
        "float32": [
            _row(4e-4, "float32", 60.0, 0.03),
            _row(8e-4, "float32", 15.0, 0.08),
            _row(2.5e-4, "float32", 300.0, 0.025),
        ],
        "float64": [_row(8e-4, "float64", 17.0, 0.077)],
    },
}


@pytest.mark.parametrize(
    "tol,precision,dx",
    [
        (0.5, "float32", 8e-4),
        (0.08, "float32", 8e-4),
        (0.079, "float32", 4e-4),
        (0.03, "float32", 4e-4),
        (0.029, "float32", 2.5e-4),
        (0.08, "float64", 8e-4),
    ],
)
def test_pick_is_the_cheapest_row_of_the_precision_within_the_tolerance(tol, precision, dx):
    assert accuracy.pick(tol, precision, SYNTHETIC)["dx"] == dx


@pytest.mark.parametrize(
    "tol,precision,needle",
    [
        (0.02, "float32", "use --accuracy >= 0.025"),
        (0.05, "float64", "use --accuracy >= 0.077"),
        (0.05, "float16", "no measured front for --precision float16"),
        (0.0, "float32", "in (0, 1)"),
        (1.0, "float32", "in (0, 1)"),
        (float("nan"), "float32", "finite"),
    ],
)
def test_pick_refuses(tol, precision, needle):
    with pytest.raises(ValueError, match="--accuracy") as e:
        accuracy.pick(tol, precision, SYNTHETIC)
    assert needle in str(e.value)


def test_committed_front_has_the_properties_of_its_construction():
    front = accuracy.load_front()
    half = front["reference_uncertainty"]["halfwidth"]
    assert set(front["fronts"]) == {"float32", "float64"}
    for p, rows in front["fronts"].items():
        rows = sorted(rows, key=lambda r: r["wall_s"])
        errs = [r["single_run_error"] for r in rows]
        assert all(a > b for a, b in zip(errs, errs[1:], strict=False)), (p, errs)
        for r in rows:
            assert r["precision"] == p and r["n"] >= 2
            for q in ("d_max", "d_min"):
                # |bias| + hypot(k s, k_r s_r) >= both |bias| and k_r s_r
                assert r[f"single_run_error_{q}"] >= abs(r[f"rel_err_{q}"])
                assert r[f"single_run_error_{q}"] >= half[q] * (1 - 1e-12)
            RunOptions(dx=r["dx"], precision=p).validate()


def test_committed_front_is_that_of_the_committed_measurements():
    # `speed_accuracy.py --write-front` hashes its inputs: a results file changed since means
    # the front is stale (rerun it)
    results = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "results"
    front = accuracy.load_front()
    assert front["inputs_sha256"], "the front records no inputs"
    for name, digest in front["inputs_sha256"].items():
        now = hashlib.sha256((results / name).read_bytes()).hexdigest()[:16]
        assert now == digest, f"{name} changed since the front was written"


def _options(argv, config=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    args.cli_tokens = list(argv)
    if config is not None:
        args = _apply_config(parser, argv, config)
    return options_from_args(args)


def test_accuracy_sets_dx_for_the_runs_precision(tmp_path):
    front = accuracy.load_front()
    out = str(tmp_path / "x.h5")
    for p in ("float32", "float64"):
        fastest = min(front["fronts"][p], key=lambda r: r["wall_s"])
        opts, _, _ = _options(["run", "--accuracy", "0.99", "--precision", p, "--out", out])
        assert (opts.dx, opts.precision) == (fastest["dx"], p)
    # choices that change neither the model nor the diagnostics are allowed
    opts, _, _ = _options(["run", "--accuracy", "0.99", "--set", "chunk_steps=500", "--out", out])
    assert opts.chunk_steps == 500
    opts, _, _ = _options(["run", "--accuracy", "0.99", "--set", "wall_row_window=0", "--out", out])
    assert opts.solver["wall_row_window"] == 0.0


@pytest.mark.parametrize(
    "extra,needle",
    [
        (["--dx", "4e-4"], "drop --dx"),
        (["--dx=4e-4"], "drop --dx"),
        (["--dt", "paper"], "--dt auto"),
        (["--no-shifting"], "shifting on"),
        (["--set", "save_every=0.05"], "save_every=0.05"),
        (["--set", "kernel=wendland_c2"], "kernel='wendland_c2'"),
        (["--set", "v_bound_factor=1.5"], "v_bound_factor=1.5"),
        (["--set", "c=25"], "c=25.0"),
        (["--accuracy", "1e-4"], "use --accuracy >="),
    ],
)
def test_accuracy_conflicts_refused(extra, needle, tmp_path):
    with pytest.raises(UsageError) as e:
        _options(["run", "--accuracy", "0.99", *extra, "--out", str(tmp_path / "x.h5")])
    assert needle in str(e.value)


def test_accuracy_with_run_files(tmp_path):
    out = str(tmp_path / "x.h5")
    fastest = min(accuracy.load_front()["fronts"]["float32"], key=lambda r: r["wall_s"])
    # a run file's dx gives way to --accuracy on the command line
    toml = tmp_path / "run.toml"
    toml.write_text("dx = 2.5e-4\n")
    opts, _, _ = _options(["run", "--config", str(toml), "--accuracy", "0.99", "--out", out], toml)
    assert opts.dx == fastest["dx"]
    # a file with both is refused
    toml.write_text("dx = 2.5e-4\naccuracy = 0.99\n")
    with pytest.raises(UsageError, match="both dx and accuracy"):
        _options(["run", "--config", str(toml), "--out", out], toml)
    # a run's stored configuration (every choice explicit, at the defaults) is accepted
    h5 = tmp_path / "stored.h5"
    with h5py.File(h5, "w") as f:
        f.attrs["config_toml"] = runfile.to_text(*runfile.resolved(RunOptions(dx=2.5e-4)))
    opts, _, _ = _options(["run", "--config", str(h5), "--accuracy", "0.99", "--out", out], h5)
    assert opts.dx == fastest["dx"]


def test_accuracy_conflict_through_main_one_line_exit_2(tmp_path, capsys):
    code = main(["run", "--dx", "4e-4", "--accuracy", "0.99", "--out", str(tmp_path / "x.h5")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "drop --dx" in err, err
    code = main(["run", "--resume", str(tmp_path / "x.h5"), "--accuracy", "0.99"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--accuracy cannot go with --resume" in err, err


def test_refused_accuracy_does_not_import_jax():
    code = (
        "import sys; from vesph_jax.cli import main; "
        "rc = main(['run', '--accuracy', '1e-4', '--quiet']); assert rc == 2; "
        "assert 'jax' not in sys.modules, 'jax imported'"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr


def test_the_pick_is_recorded_in_the_run_file(tmp_path, monkeypatch, capsys):
    # a synthetic front at the tiny resolution of the file-format tests, so the run is short
    front = {
        "commit": "test",
        "date": "2026-12-20",
        "reference_uncertainty": {"halfwidth": {"d_max": 0.004, "d_min": 0.015}},
        "fronts": {"float32": [_row(1e-3, "float32", 5.0, 0.5)]},
    }
    monkeypatch.setattr(accuracy, "load_front", lambda: front)
    out = tmp_path / "acc.h5"
    argv = ["run", "--accuracy", "0.9", "--t-end", "0.1", "--quiet", "--no-png", "--out", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "dx = 0.001 m" in err and "a guide, not a measurement" in err  # T_end 0.1, not 6
    from vesph_jax.io import read_run

    attrs = read_run(out, particles=False)["attrs"]
    assert attrs["dx"] == 1e-3
    assert attrs["accuracy_pick"]["tolerance"] == 0.9
    assert attrs["accuracy_pick"]["row"]["dx"] == 1e-3
    assert attrs["accuracy_pick"]["front_commit"] == "test"
