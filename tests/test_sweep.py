"""Vmapped sweeps (`batch`, `sweep`): a batch equals its members run one by one with the batch's
Δt, the Newtonian corner is NaN-free inside a batch, and the rebuild is decided per batch."""

from __future__ import annotations

import numpy as np
import pytest

from vesph_jax.drop_run import RunOptions, run_drop
from vesph_jax.sweep import run_sweep, validate_members

# the drop starts 0.05 d0 above the wall, so these few steps include the impact
BASE = dict(
    dx=1e-3, t_end=0.3, save_every=0.1, precision="float64", scene={"height": 0.55, "c": 20.0}
)
# 8 members (issue 4: "vmap over 8 parameter points"): the validation case, the Newtonian corner
# (Wi = 0, β = 1), Wi = 0 with β < 1, and a spread of Re, Wi, β (Re ≥ 0.5 keeps the batch's
# viscous Δt, that of its smallest-Re member, near the acoustic one)
POINTS = [
    (5.0, 1.0, 0.1),
    (5.0, 0.0, 1.0),
    (1.0, 2.0, 0.05),
    (0.5, 0.5, 0.2),
    (2.0, 0.0, 0.3),
    (5.0, 3.0, 0.5),
    (1.0, 0.1, 0.9),
    (3.0, 1.0, 0.01),
]


def assert_round_off_equal(a, b, scale, what=""):
    """Equal up to round-off and its amplification. Vmapped XLA code sums in another order, and
    300 steps through an impact amplify that, most in the elastic members. Measured (error /
    field scale, over the 8 members, all 4 saves including the identical t0, and x, vy, τ_xx,
    ρ): median ≤ 1e-15, 90 % quantile ≤ 3.1e-10 and max ≤ 5.7e-7 (both in member Re=5, Wi=3,
    β=0.5; six members stay below 1e-10). Applied to every saved field and to d(T), h(T): 90 %
    of values within 1e-8 of scale and all within 1e-5 (members with other parameters differ
    by > 1e-3: `test_members_differ_beyond_the_tolerance`)."""
    err = np.abs(np.asarray(a) - np.asarray(b)) / scale
    assert np.all(np.isfinite(err)), what
    assert np.quantile(err, 0.9) <= 1e-8, (what, float(np.quantile(err, 0.9)))
    assert err.max() <= 1e-5, (what, float(err.max()))


@pytest.fixture(scope="module")
def sweep():
    return run_sweep(RunOptions(**BASE), points=POINTS, mode="vmap")


def test_batch_equals_single_runs(sweep):
    """Each member equals its single run with the batch's Δt (`assert_round_off_equal`)."""
    assert sweep.T.size == 4 and len(POINTS) == 8
    for k, (re, wi, beta) in enumerate(POINTS):
        single = run_drop(RunOptions(**BASE, re=re, wi=wi, beta=beta, dt=sweep.dt))
        assert single.dt == sweep.dt
        # the t0 snapshot is the initialised state in both, surface flags included; staircase
        # corners of the lattice sit within round-off of the scan test's threshold, so a few
        # may differ between the vmapped and the single initialisation
        f0b, f0s = sweep.fields["surface"][k][0], single.fields["surface"][0]
        assert f0s.sum() > 0 and np.sum(f0b != f0s) <= 4
        for name in ("x", "y", "vx", "vy", "rho", "txx", "txy", "tyy"):
            a, b = sweep.fields[name][k], single.fields[name]
            scale = np.abs(b).max() + 1e-30
            assert_round_off_equal(a, b, scale, f"{k} {name}")
        for name in ("spread", "height"):  # d(T), h(T) of spec §6
            a, b = getattr(sweep, name)[k], getattr(single, name)
            assert_round_off_equal(a, b, np.abs(b).max() + 1e-30, f"{k} {name}")
        # the batch rebuilds when any member needs it: at least as often as each member
        assert sweep.monitor["n_rebuild"][k].sum() >= single.monitor["n_rebuild"].sum()


def test_members_differ_beyond_the_tolerance(sweep):
    """The equality tests can fail: members with other parameters differ by far more than the
    1e-5 of `assert_round_off_equal`."""
    for name in ("x", "vy"):
        f = sweep.fields[name]
        scale = np.abs(f).max()
        assert np.abs(f[0, -1] - f[2, -1]).max() / scale > 1e-3


def test_newtonian_corner_in_a_batch(sweep):
    k = POINTS.index((5.0, 0.0, 1.0))
    for name in ("x", "vx", "rho", "txx"):
        assert np.all(np.isfinite(sweep.fields[name][k]))
    assert np.all(sweep.fields["txx"][k] == 0.0)


def test_one_dt_the_smallest_members(sweep):
    assert sweep.dt <= min(sweep.dt_members) * (1 + 1e-12)
    assert sweep.members["re"].tolist() == [p[0] for p in POINTS]


@pytest.mark.parametrize(
    "points,needle",
    [
        ([(0.0, 1.0, 0.1)], "Re must be > 0"),
        ([(1.0, -1, 0.1)], "Wi must be >= 0"),
        ([(1.0, 1.0, 1.5)], "beta must lie in [0, 1]"),
        ([], "no members"),
    ],
)
def test_bad_members_refused(points, needle):
    with pytest.raises(ValueError, match=None) as e:
        validate_members(points)
    assert needle in str(e.value)


def test_cli_sweep_file_layout(tmp_path, monkeypatch, capsys):
    import h5py

    from vesph_jax.cli import main

    sizes = _record_batch_sizes(monkeypatch)

    out = tmp_path / "sw.h5"
    args = ["--dx", "1e-3", "--t-end", "0.2", "--set", "save_every=0.1", "--set", "height=0.55"]
    sw = ["sweep", *args, "--wi", "1,0", "--beta", "0.1", "--out", str(out), "--quiet"]
    assert main([*sw, "--max-batch", "0"]) == 2  # usage error, before any run
    for bad in ("0", "-1", "2.5", "two"):
        assert main([*sw, "--cpu-devices", bad]) == 2
        assert "--cpu-devices must be a positive integer or 'auto'" in capsys.readouterr().err
    assert main([*sw, "--max-batch", "1", "--cpu-devices", "1"]) == 0
    assert sizes == [1, 1]  # two sub-batches of one member
    with h5py.File(out) as f:
        assert f.attrs["sharded_over_devices"] == 1  # one device (and one member per batch)
        n_t = f["series/T"].shape[0]
        assert n_t == 3
        assert f["series/spread"].shape == (2, n_t) and f["series/height"].shape == (2, n_t)
        assert f["members/wi"][()].tolist() == [1.0, 0.0]
        for k in ("re", "beta", "h_max", "spread_max"):
            assert f["members"][k].shape == (2,)
        assert np.all(np.isfinite(f["series/spread"][()]))
        assert "config_toml" in f.attrs
    assert out.with_suffix(".png").stat().st_size > 10_000


def _record_batch_sizes(monkeypatch):
    """Patch `BatchSimulator.simulate` to record the batch size of every call."""
    from vesph_jax.batch import BatchSimulator

    sizes = []
    real = BatchSimulator.simulate

    def recording(self, sts0, prms, **kw):
        sizes.append(int(sts0.x.shape[0]))
        return real(self, sts0, prms, **kw)

    monkeypatch.setattr(BatchSimulator, "simulate", recording)
    return sizes


def test_sub_batches_equal_one_batch(sweep, monkeypatch):
    """`max_batch=3` runs the 8 members as sub-batches of 3, 3 and 2 with the whole sweep's Δt:
    the same members as one batch (`assert_round_off_equal`); a bad `max_batch` is refused."""
    sizes = _record_batch_sizes(monkeypatch)
    sub = run_sweep(RunOptions(**BASE), points=POINTS, mode="vmap", max_batch=3)
    assert sizes == [3, 3, 2]
    assert sub.dt == sweep.dt and sub.T.tolist() == sweep.T.tolist()
    for name in ("x", "vy", "txx"):
        assert sub.fields[name].shape == sweep.fields[name].shape
        scale = np.abs(sweep.fields[name]).max() + 1e-30
        assert_round_off_equal(sub.fields[name], sweep.fields[name], scale, name)
    for name in ("spread", "height"):
        b = getattr(sweep, name)
        assert_round_off_equal(getattr(sub, name), b, np.abs(b).max() + 1e-30, name)
    assert sub.monitor["vmax"].shape == sweep.monitor["vmax"].shape
    assert len(sub.warnings) == len(POINTS)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="max_batch must be"):
            run_sweep(RunOptions(**BASE), points=POINTS[:2], max_batch=bad)


def test_map_mode_equals_vmap_mode(sweep):
    """`mode="map"` (members one after the other in one program) gives the same members."""
    mapped = run_sweep(RunOptions(**BASE), points=POINTS, mode="map")
    assert mapped.dt == sweep.dt
    for name in ("x", "vy", "txx"):
        scale = np.abs(sweep.fields[name]).max() + 1e-30
        assert_round_off_equal(mapped.fields[name], sweep.fields[name], scale, name)
    np.testing.assert_allclose(mapped.members["h_max"], sweep.members["h_max"], atol=1e-9)


SHARDED = """
import json, os
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from vesph_jax import batch, integrator
from vesph_jax.drop_run import RunOptions, run_drop
from vesph_jax.sweep import run_sweep
BASE = dict(dx=1e-3, t_end=0.3, save_every=0.1, precision="float64", scene={"height": 0.55, "c": 20.0})
pts = [(5.0, 1.0, 0.1), (1.0, 2.0, 0.05), (2.0, 0.5, 0.1), (5.0, 0.0, 1.0)]  # two per device
out = {"devices": jax.device_count(), "mesh": [getattr(batch.member_mesh(b), "size", None) for b in (1, 2, 3, 4)]}
# one save interval per chunk, and an overflow reported after the first chunk: the lists are
# reallocated and the chunk redone, then the next chunks run with the new lists
chunk = batch.BatchSimulator._chunk
calls = []
def faked_overflow(self, nbrs, n_intervals, args):
    fn, t = chunk(self, nbrs, n_intervals, args)
    def call(*a):
        s, arrays, m, ms, snaps = fn(*a)
        calls.append(1)
        if len(calls) == 1:
            m = m._replace(err=m.err | integrator.ERR_OVERFLOW)
        return s, arrays, m, ms, snaps
    return call, t
batch.BatchSimulator._chunk = faked_overflow
singles = None
for mode in ("vmap", "map"):
    calls.clear()
    res = run_sweep(RunOptions(**BASE, chunk_steps=1), points=pts, mode=mode)
    if singles is None:
        singles = [run_drop(RunOptions(**BASE, re=re, wi=wi, beta=beta, dt=res.dt)) for re, wi, beta in pts]
    err, q90 = 0.0, 0.0
    for k, one in enumerate(singles):
        for name in ("x", "vy", "txx"):
            b = one.fields[name]
            e = np.abs(res.fields[name][k] - b) / (np.abs(b).max() + 1e-30)
            err = max(err, float(e.max()))
            q90 = max(q90, float(np.quantile(e, 0.9)))
    out[mode] = {"sharded_over": res.devices, "err": err, "q90": q90, "chunk_calls": len(calls),
                 "n_saves": len(res.T) - 1}
print(json.dumps(out))
"""


@pytest.mark.slow
def test_batch_sharded_over_two_cpu_devices():
    """The batch axis sharded over 2 (forced host) devices gives the single runs' results, in
    both batch modes (each device runs its members as a batch of its own, two here), also
    across chunks after a reallocation for an (injected) neighbour overflow."""
    import json
    import subprocess
    import sys

    from conftest import subprocess_env

    # the single runs below are the programs `test_batch_equals_single_runs` compiled
    env = subprocess_env(XLA_FLAGS="--xla_force_host_platform_device_count=2")
    p = subprocess.run(
        [sys.executable, "-c", SHARDED], capture_output=True, text=True, env=env, timeout=900
    )
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    assert out["mesh"] == [None, 2, None, 2]  # batches of 1, 2, 3, 4: spread where 2 divides
    for mode in ("vmap", "map"):
        res = out[mode]
        assert res["sharded_over"] == 2, mode
        # one chunk per save interval, and the first one run again after the faked overflow
        assert res["chunk_calls"] == res["n_saves"] + 1 >= 4, (mode, res)
        # the tolerance of `assert_round_off_equal`
        assert res["err"] <= 1e-5 and res["q90"] <= 1e-8, (mode, res)


def test_member_rebuild_map_equals_vmap():
    """The two ways a batch step rebuilds its members' lists (`batch.default_member_rebuild`:
    `lax.map`, each member's own `cond`, or `vmap`, a select) give the same lists (indices and
    reference positions) and states at every step, at steps where only one member rebuilds too;
    an unknown choice is refused."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from vesph_jax import batch
    from vesph_jax.drop_run import DROP_SOLVER_DEFAULTS
    from vesph_jax.scenes.drop import DropImpact

    scene = DropImpact(dx=1e-3, height=0.55)
    cfg, st = scene.build(jnp.float64, **DROP_SOLVER_DEFAULTS)
    fluid = jnp.arange(st.n) < cfg.n_fluid
    prms = batch.stack([scene.params(jnp.float64, wi=w) for w in (0.5, 2.0)])
    # the members fall at different speeds, so they need their rebuilds at different steps
    sts = batch.stack([dataclasses.replace(st, vy=jnp.where(fluid, -v, 0.0)) for v in (0.3, 1.2)])
    nbs, _ = batch.BatchSimulator(cfg, st.n, 2).allocate(sts)
    dt = jnp.asarray(2e-4)
    steps = {
        rb: jax.jit(lambda s, nb, rb=rb: batch.batch_step(s, nb, prms, cfg, dt, rb)[:2])
        for rb in ("map", "vmap")
    }
    carry = {rb: (sts, nbs) for rb in steps}
    one_member_rebuilt = 0
    for _ in range(40):
        old_ref = np.asarray(carry["map"][1].reference_position)
        for rb, f in steps.items():
            carry[rb] = f(*carry[rb])
        (s_m, nb_m), (s_v, nb_v) = carry["map"], carry["vmap"]
        np.testing.assert_array_equal(np.asarray(nb_m.idx), np.asarray(nb_v.idx))
        ref_m = np.asarray(nb_m.reference_position)
        np.testing.assert_array_equal(ref_m, np.asarray(nb_v.reference_position))
        rebuilt = np.any(ref_m != old_ref, axis=(1, 2))  # per member
        one_member_rebuilt += int(rebuilt.sum() == 1)
        for name in ("x", "vy", "txx"):
            a, b = np.asarray(getattr(s_m, name)), np.asarray(getattr(s_v, name))
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.abs(b).max())
    assert one_member_rebuilt >= 2  # the case where the two strategies differ was exercised
    with pytest.raises(ValueError, match="rebuild must be"):
        batch.batch_step(sts, nbs, prms, cfg, dt, rebuild="select")


def test_second_sweep_in_another_precision():
    """Sweeps of the same size in float32 and then float64 in one process each compile their
    own program (the simulator cache is per precision), and agree to float32's accuracy."""
    a = run_sweep(RunOptions(**{**BASE, "precision": "float32"}), points=POINTS[:2])
    b = run_sweep(RunOptions(**BASE), points=POINTS[:2])
    assert a.fields["x"].dtype == np.float32 and b.fields["x"].dtype == np.float64
    np.testing.assert_allclose(a.spread, b.spread, rtol=0, atol=1e-3 * np.abs(b.spread).max())


def test_cpu_devices_choice(monkeypatch, tmp_path, capsys):
    """`--cpu-devices`: a positive integer, or auto (the usable cores, capped by a cgroup v2
    quota; left to XLA_FLAGS when it sets the host device count); asking for another count
    after jax has started leaves the devices as they are, with a note."""
    import jax

    from vesph_jax import cli

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    assert cli.cpu_devices("3") == 3
    assert cli.cpu_devices("auto") == cli.usable_cores() >= 1
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=4")
    assert cli.cpu_devices("auto") is None
    assert cli.cpu_devices("2") == 2  # an explicit count still decides
    for bad in ("0", "-2", "1.5", "", "auto2"):
        with pytest.raises(cli.UsageError, match="--cpu-devices must be a positive integer"):
            cli.cpu_devices(bad)
    quota = tmp_path / "cpu.max"
    quota.write_text("100000 100000\n")  # one core's worth of quota
    assert cli.usable_cores(str(quota)) == 1
    quota.write_text("max 100000\n")
    assert cli.usable_cores(str(quota)) == cli.usable_cores(str(tmp_path / "absent"))
    n = len(jax.devices("cpu"))  # jax has started in this process
    cli.use_cpu_devices(n + 1, explicit=True)
    assert len(jax.devices("cpu")) == n
    assert "has no effect" in capsys.readouterr().err
    cli.use_cpu_devices(n + 1, explicit=False)  # auto: quiet
    assert capsys.readouterr().err == ""
