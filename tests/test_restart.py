"""Restart: a run resumed from a chunk end equals the uninterrupted run, and a killed `vesph run`
leaves a readable file with every finished chunk that `--resume` completes."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import TINY_RUN_ARGS, subprocess_env

from vesph_jax.drop_run import RunOptions, run_drop

# one save interval (0.1 d0/V, ~77 steps) per chunk
# the drop starts 0.06 d0 above the wall: it hits it in the first chunk, so the interruption
# (after two chunks) falls in the impact, where round-off differences grow fast
OPTS = dict(dx=1e-3, t_end=0.4, save_every=0.1, chunk_steps=80, scene={"c": 20.0, "height": 0.56})


class _Stop(KeyboardInterrupt):
    pass


def test_resume_equals_uninterrupted(tmp_path):
    full = run_drop(RunOptions(**OPTS), checkpoint=str(tmp_path / "a.h5"))
    path = tmp_path / "b.h5"

    def interrupt(done, total, t):
        if done == 2:
            raise _Stop

    with pytest.raises(_Stop):
        run_drop(RunOptions(**OPTS), progress=interrupt, checkpoint=str(path))
    with h5py.File(path) as f:
        assert f.attrs["status"] == "running"
        assert f["restart"].attrs["saves_done"] == 2
        assert f["particles/x"].shape[0] == 3
    resumed = run_drop(None, resume=str(path))
    assert resumed.n_steps == full.n_steps
    np.testing.assert_allclose(resumed.T, full.T, rtol=0, atol=1e-12)
    for name in ("x", "y", "vx", "vy", "rho", "txx", "txy", "tyy", "surface"):
        a, b = resumed.fields[name], full.fields[name]
        # same compiled step; the list is rebuilt at every chunk start in both runs
        np.testing.assert_allclose(
            a, b, rtol=0, atol=1e-12 * (np.abs(b).max() + 1e-30), err_msg=name
        )
    np.testing.assert_allclose(resumed.spread, full.spread, rtol=1e-12)
    for k in full.monitor:
        assert resumed.monitor[k].shape == full.monitor[k].shape


def test_killed_run_is_readable_and_resumable(tmp_path, tiny_run_file):
    """SIGKILL after two reported chunks: the run in progress (k.partial.h5) holds both, an
    earlier finished k.h5 is untouched, and `--resume k.h5` completes the run into k.h5."""
    import shutil

    out = tmp_path / "k.h5"
    partial = tmp_path / "k.partial.h5"
    shutil.copyfile(tiny_run_file, out)  # an earlier finished run under the same name
    before = out.read_bytes()
    args = [
        *TINY_RUN_ARGS,
        "--t-end",
        "3",
        "--set",
        "chunk_steps=80",
        "--no-png",
        "--out",
        str(out),
    ]
    # the resume below runs the program this child compiles (shared persistent cache)
    env = subprocess_env(PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "vesph_jax.cli", "run", *args],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        env=env,
    )
    seen = 0
    deadline = time.time() + 600
    while seen < 3 and time.time() < deadline:  # the start line and two finished chunks
        line = proc.stderr.readline()
        if not line:
            break
        if line.startswith("vesph:") or "[" in line:
            seen += 1
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert seen >= 3, "the run did not report two chunks"
    assert out.read_bytes() == before
    with open(tmp_path / "k.partial.xdmf") as fh:  # ParaView's view of the run in progress
        n_times = fh.read().count("<Time Value=")
    with h5py.File(partial) as f:
        assert f.attrs["status"] == "running"
        done = int(f["restart"].attrs["saves_done"])
        assert done >= 2  # both reported chunks are in the file
        assert f["particles/x"].shape[0] >= done + 1
        assert n_times in (done, done + 1)  # rewritten with each chunk (a kill may fall between)
        assert np.all(np.isfinite(f["series/spread"][: done + 1]))
    from vesph_jax.cli import main

    # the run in progress can be looked at; its plot (which needs the diagnostics) is refused
    assert main(["shapes", str(partial), "--times", "0,0.2", "--out", str(tmp_path / "s.png")]) == 0
    assert main(["animate", str(partial), "--out", str(tmp_path / "a.gif")]) == 0
    assert main(["plot", str(partial), "--out", str(tmp_path / "p.png")]) == 2
    assert main(["run", "--resume", str(out), "--t-end", "4"]) == 2  # stored configuration
    assert main(["run", "--resume", str(out), "--no-png", "--quiet"]) == 0
    with h5py.File(out) as f:
        assert f["series/T"].shape[0] == 31
        assert "summary" in f and "status" not in f.attrs
    assert not partial.exists() and not (tmp_path / "k.partial.xdmf").exists()


def _interrupted(path, opts):
    def interrupt(done, total, t):
        if done == 2:
            raise _Stop

    with pytest.raises(_Stop):
        run_drop(opts, progress=interrupt, checkpoint=str(path))


def _make_pre_session9(path):
    """Turn an interrupted run file into one as a version before session 9 wrote it: no
    `drho` in the restart state and no `time_scheme` in the stored configuration."""
    with h5py.File(path, "r+") as f:
        del f["restart/state/drho"]
        text = f.attrs["config_toml"]
        text = text.decode() if isinstance(text, bytes) else str(text)
        lines = [ln for ln in text.splitlines() if not ln.startswith("time_scheme")]
        assert len(lines) == len(text.splitlines()) - 1
        f.attrs["config_toml"] = "\n".join(lines) + "\n"


def test_resume_of_a_pre_session9_file(tmp_path):
    """An old file ran the first-order step: it resumes with it (its state needs no dρ/dt) and
    equals the uninterrupted first-order run; a midpoint-step file without dρ/dt is refused."""
    opts = dict(OPTS, solver={"time_scheme": "end"})
    full = run_drop(RunOptions(**opts))
    path = tmp_path / "old.h5"
    _interrupted(path, RunOptions(**opts))
    _make_pre_session9(path)
    resumed = run_drop(None, resume=str(path))
    assert resumed.solver_config.time_scheme == "end"
    for name in ("x", "vy", "rho", "txx"):
        a, b = resumed.fields[name], full.fields[name]
        np.testing.assert_allclose(
            a, b, rtol=0, atol=1e-12 * (np.abs(b).max() + 1e-30), err_msg=name
        )
    mid = tmp_path / "mid.h5"
    _interrupted(mid, RunOptions(**OPTS))
    with h5py.File(mid, "r+") as f:
        del f["restart/state/drho"]
    with pytest.raises(ValueError, match=r"lacks \['drho'\]"):
        run_drop(None, resume=str(mid))


def test_resume_of_a_pre_session15_file(tmp_path):
    """A file written before session 15 has no Kahan terms (`xc`, `yc`, `tc`) in its restart
    state: it resumes with them at zero. The fields equal the uninterrupted run's (the terms
    enter no rate, and xc, yc are unused by default); the times agree to float32 round-off."""
    full = run_drop(RunOptions(**OPTS))
    path = tmp_path / "pre15.h5"
    _interrupted(path, RunOptions(**OPTS))
    with h5py.File(path, "r+") as f:
        assert float(np.abs(f["restart/state/tc"][()])) > 0  # the float32 sum left a remainder
        for k in ("xc", "yc", "tc"):
            del f[f"restart/state/{k}"]
    resumed = run_drop(None, resume=str(path))
    np.testing.assert_allclose(resumed.T, full.T, rtol=1e-6)
    for name in ("x", "y", "vx", "vy", "rho", "txx"):
        a, b = resumed.fields[name], full.fields[name]
        np.testing.assert_allclose(
            a, b, rtol=0, atol=1e-12 * (np.abs(b).max() + 1e-30), err_msg=name
        )
