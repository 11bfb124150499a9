"""`vesph run` input validation: refused before any compute, one line naming the parameter."""

from __future__ import annotations

import subprocess
import sys

import pytest

from vesph_jax.cli import main

BAD = [
    (["--re", "0"], "Re must be > 0"),
    (["--re", "-1"], "Re must be > 0"),
    (["--beta", "1.5"], "beta must lie in [0, 1]"),
    (["--beta", "-0.1"], "beta must lie in [0, 1]"),
    (["--wi", "-1"], "Wi must be >= 0"),
    (["--dx", "0.004"], "dx must lie in (0, d0/5"),
    (["--re", "nan"], "re"),
    (["--wi", "inf"], "wi"),
    (["--set", "shift_bnd=1"], "shift_band"),
    (["--set", "wall_continuity=sideways"], "wall_continuity"),
    (["--out", "/nonexistent-dir/x.h5"], "/nonexistent-dir"),
    (["--set", "viscous_eta2=-1"], "viscous_eta2 must be >= 0"),
    (["--set", "wall_slip_length=-1"], "wall_slip_length must be"),
    (["--set", "pair_repulsion=20"], "pair_repulsion must be in [0, 10]"),
    (["--set", "pair_repulsion_radius=0"], "pair_repulsion_radius must be in (0, 1]"),
    (["--set", "shift_speed_time=start"], "shift_speed_time must be one of"),
]


@pytest.mark.parametrize("args,needle", BAD)
def test_bad_input_refused(args, needle, capsys):
    code = main(["run", *args, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("vesph: error:")
    assert needle in err


def test_unknown_flag_one_line_no_traceback():
    p = subprocess.run(
        [sys.executable, "-m", "vesph_jax.cli", "run", "--bogus"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "--bogus" in p.stderr


def test_validation_does_not_import_jax():
    code = (
        "import sys; from vesph_jax.cli import main; rc = main(['run', '--re', '0', '--quiet']);"
        "assert rc == 2; assert 'jax' not in sys.modules, 'jax imported'"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
