"""Run files (TOML with the `vesph run` flag names): round trip, errors, precedence, and the
resolved configuration stored in a run's HDF5 file reloading to the same run."""

from __future__ import annotations

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import runfile
from vesph_jax.cli import _apply_config, build_parser, main, options_from_args
from vesph_jax.drop_run import DROP_SOLVER_DEFAULTS, RunOptions


def _built_config(opts: RunOptions):
    cfg, _ = opts.drop().build(
        jnp.float64, shifting=opts.shifting, **{**DROP_SOLVER_DEFAULTS, **opts.solver}
    )
    return cfg


def test_round_trip_resolves_to_the_same_run():
    opts = RunOptions(
        re=0.5,
        wi=2.0,
        beta=0.05,
        dx=8e-4,
        t_end=3.0,
        dt=2e-6,
        precision="float64",
        shifting=False,
        save_every=0.2,
        scene={"c": 25.0, "height": 1.5},
        solver={"shift_band": False, "wall_stress": "zero"},
    )
    text = runfile.to_text(*runfile.resolved(opts))
    back = runfile.options_from(*runfile.parse_text(text))
    back.validate()
    assert runfile.resolved(back) == runfile.resolved(opts)
    assert back.drop() == opts.drop()
    assert _built_config(back) == _built_config(opts)
    assert (back.dt, back.save_every, back.shifting) == (2e-6, 0.2, False)


@pytest.mark.parametrize(
    "text,needle",
    [
        ("t_end = 6", "did you mean 't-end'"),
        ("reynolds = 5", "unknown key 'reynolds'"),
        ("shift_a = 2", "put it under [set]"),
        ("[set]\nshift_aa = 2", "did you mean 'shift_a'"),
        ('re = "five"', "re: expected a number"),
        ("shifting = 1", "shifting: expected a boolean"),
        ("re = nan", "must be a finite number"),
        ("re = [", "not valid TOML"),
    ],
)
def test_bad_run_files(text, needle):
    with pytest.raises(runfile.RunFileError, match=None) as e:
        runfile.parse_text(text, "x.toml")
    assert needle in str(e.value)


def test_cli_refuses_a_bad_run_file_in_one_line(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("re = 5\nbeta_ = 0.1\n")
    assert main(["run", "--config", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "did you mean 'beta'" in err


def test_command_line_overrides_the_file(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text('re = 2.0\nwi = 0.5\nout = "%s"\n[set]\nshift_a = 2.0\n' % (tmp_path / "a.h5"))
    argv = ["run", "--config", str(p), "--re", "3", "--set", "shift_a=4"]
    parser = build_parser()
    args = _apply_config(parser, argv, str(p))
    opts, out, _ = options_from_args(args)
    assert (opts.re, opts.wi, opts.scene["shift_a"]) == (3.0, 0.5, 4.0)
    assert out == str(tmp_path / "a.h5")


def test_run_file_stored_in_hdf5_reloads_to_the_same_run(tmp_path, tiny_run_file):
    """A tiny real run through the CLI; its stored configuration reruns to identical series."""
    out1, out2 = tiny_run_file, tmp_path / "b.h5"
    flags, settings = runfile.load(str(out1))
    assert flags["dx"] == 1e-3 and settings["c"] == 20.0
    assert main(["run", "--config", str(out1), "--out", str(out2), "--no-png", "--quiet"]) == 0
    with h5py.File(out1) as f1, h5py.File(out2) as f2:
        assert f1.attrs["config_toml"] == f2.attrs["config_toml"]
        for name in ("T", "spread", "height"):
            np.testing.assert_array_equal(f1["series"][name][()], f2["series"][name][()])
        np.testing.assert_array_equal(f1["particles"]["x"][()], f2["particles"]["x"][()])


def test_file_values_are_checked_like_flags(tmp_path, capsys):
    """A file's values go through the flags' own types and choices: `field` (and its older
    name `stress`) must be a colour field, `precision` one of the two."""
    parser = build_parser()
    p = tmp_path / "f.toml"
    p.write_text('field = "p"\n')
    assert _apply_config(parser, ["run", "--config", str(p)], str(p)).field == "p"
    p.write_text('stress = "speed"\n')  # files written for the flag's name before session 10
    assert _apply_config(parser, ["run", "--config", str(p)], str(p)).field == "speed"
    for text in ('field = "bogus"\n', 'precision = "float16"\n', "quiet = 1\n"):
        p.write_text(text)
        assert main(["run", "--config", str(p), "--quiet"]) == 2, text
        assert capsys.readouterr().err.strip()


def test_sweep_and_fit_files_take_their_own_flags(tmp_path):
    from vesph_jax.cli import sweep_from_args

    parser = build_parser()
    p = tmp_path / "sweep.toml"
    p.write_text(
        're = 0.2\nwi = [0.1, 0.3, 1]\nbeta = "0.05,0.1"\nbatch-mode = "map"\n'
        "max-batch = 4\nparticles = true\nshifting = false\n[set]\nshift_a = 2.0\n"
    )
    argv = ["sweep", "--config", str(p), "--beta", "0.1"]
    args = _apply_config(parser, argv, str(p), parser.sweep_parser)
    opts, points, _, _ = sweep_from_args(args)
    assert sorted({pt[1] for pt in points}) == [0.1, 0.3, 1.0]
    assert {pt[2] for pt in points} == {0.1}  # the command line overrides the file
    assert (args.batch_mode, args.max_batch, args.particles) == ("map", 4, True)
    assert opts.shifting is False and opts.scene["shift_a"] == 2.0
    p.write_text("wi = [0.1, true]\n")
    assert main(["sweep", "--config", str(p), "--quiet"]) == 2
    p.write_text("batch_mode = 'map'\n")
    assert main(["sweep", "--config", str(p), "--quiet"]) == 2  # did you mean 'batch-mode'
    f = tmp_path / "fit.toml"
    f.write_text('observed = "obs.h5"\ninit = 0.5\nparam = "wi"\n')
    args = _apply_config(parser, ["fit", "--config", str(f)], str(f), parser.fit_parser)
    assert (args.observed, args.init, args.param) == ("obs.h5", [0.5], "wi")  # as --init 0.5


def test_file_values_with_a_leading_minus_and_a_fit_file_with_observed(tmp_path, capsys):
    parser = build_parser()
    f = tmp_path / "fit.toml"
    f.write_text('observed = "-obs.h5"\ninit = "-1e-3"\nt-min = -1e-5\n')
    args = _apply_config(parser, ["fit", "--config", str(f)], str(f), parser.fit_parser)
    assert (args.observed, args.init, args.t_min) == ("-obs.h5", [-1e-3], -1e-5)
    # `observed` from the file satisfies the fit's required input: the error is the missing file
    f.write_text('observed = "missing.h5"\n')
    assert main(["fit", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert "missing.h5" in err and "required" not in err
    assert main(["fit"]) == 2
    assert "--observed is required" in capsys.readouterr().err


def test_partial_names_and_abbreviated_flags_are_refused(tmp_path):
    out = str(tmp_path / "a.partial.h5")
    assert main(["run", "--out", out, "--quiet"]) == 2
    assert main(["run", "--resu", out]) == 2  # no abbreviations
    from vesph_jax.cli import final_path, partial_path

    for name in ("run.h5", "run", "dir.v2/run.h5"):
        assert final_path(partial_path(name)) == name
