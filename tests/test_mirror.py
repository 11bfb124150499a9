"""Mirror symmetry about x = 0 (`SolverConfig.mirror_x`): a half drop with mirror images gives
the full drop's solution (which is symmetric to round-off: tests/test_drop.py), unfolded in the
outputs; bad combinations are refused."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from vesph_jax.config import SolverConfig
from vesph_jax.drop_run import RunOptions, run_drop
from vesph_jax.symmetry import unfold

# small drop touching the wall almost at once (as tests/test_drop.py), drop defaults of `vesph run`
SCENE = dict(wall_half_width=1.2, height=0.56, top=2.0)


def _opts(mirror: bool) -> RunOptions:
    return RunOptions(
        re=5,
        wi=1,
        beta=0.1,
        dx=1e-3,
        t_end=0.3,
        save_every=0.05,
        precision="float64",
        scene=SCENE,
        solver={"mirror_x": mirror},
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("mirror") / "half.h5"
    full = run_drop(_opts(False))
    half = run_drop(_opts(True), checkpoint=str(out))
    return full, half, out


def _order(x, y, dx):
    return np.lexsort((np.round(x / dx, 3), np.round(y / dx, 3)))


def test_half_drop_equals_full_drop(runs):
    full, half, _ = runs
    cf, ch = full.solver_config, half.solver_config
    assert ch.mirror_x and not cf.mirror_x
    assert 2 * ch.n_fluid == cf.n_fluid and 2 * ch.n_wall == cf.n_wall
    assert full.n_steps == half.n_steps > 0
    # the drop has reached the wall and spread within the window
    assert full.spread[-1] > full.spread[0] + 0.05
    # unfolded: the half run's files and diagnostics see the whole drop
    assert half.fields["x"].shape == full.fields["x"].shape
    np.testing.assert_allclose(half.spread, full.spread, rtol=0, atol=1e-9)
    np.testing.assert_allclose(half.height, full.height, rtol=0, atol=1e-9)
    dx = 1e-3
    of = _order(full.fields["x"][0], full.fields["y"][0], dx)
    oh = _order(half.fields["x"][0], half.fields["y"][0], dx)
    # The two runs sum the same pair terms in different orders, so they differ at round-off,
    # and in the impact the switching parts (surface flags, the shift's tangential law, the
    # rebuild decisions) amplify that: with the second-order step the x difference grows from
    # 6e-17 m to 6e-12 m within one save interval of the impact, and to 1.1e-10 m = 1e-7 Δx
    # at T = 0.3 (first-order step: 3e-13 m). Through T = 0.15 (saves 0–3; contact at T ≈ 0.06)
    # the runs agree to 1e-12, to the end to 1e-7 of each field's scale (a parity bug is O(1)).
    for k in ("x", "y", "vx", "vy", "rho", "txx", "txy", "tyy", "surface"):
        a, b = full.fields[k][:, of], half.fields[k][:, oh]
        scale = max(np.abs(a).max(), 1e-30)
        assert np.abs(a - b)[:4].max() <= 1e-12 * scale, k
        assert np.abs(a - b).max() <= 1e-7 * scale, k
    # the x-odd fields are not trivially zero, so the comparison above tests their parity
    for k in ("vx", "txy"):
        assert np.abs(full.fields[k][-1]).max() > 1e-3 * np.abs(full.fields["vy"][-1]).max(), k


def test_half_drop_file_holds_the_whole_drop(runs):
    full, half, path = runs
    with h5py.File(path) as f:
        assert f["particles/x"].shape == full.fields["x"].shape
        assert f["particles/id"].shape == (full.fields["x"].shape[1],)
        np.testing.assert_allclose(f["series/spread"][:], half.spread, atol=1e-12)


def test_unfold_parity():
    f = {"x": np.array([[1.0, 2.0]]), "vx": np.array([[3.0, 4.0]]), "txy": np.array([[5.0, 6.0]])}
    f.update(y=f["x"] + 10, txx=f["txy"] + 1, t=np.array([0.5]))
    u = unfold(f)
    np.testing.assert_array_equal(u["x"], [[1, 2, -1, -2]])
    np.testing.assert_array_equal(u["vx"], [[3, 4, -3, -4]])
    np.testing.assert_array_equal(u["txy"], [[5, 6, -5, -6]])
    np.testing.assert_array_equal(u["y"], [[11, 12, 11, 12]])
    np.testing.assert_array_equal(u["txx"], [[6, 7, 6, 7]])
    np.testing.assert_array_equal(u["t"], [0.5])


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(neighbour_format="ordered_sparse"), "neighbour_format='dense'"),
        (dict(periodic_x=True), "periodic_x"),
        (dict(origin=(-0.01, 0.0)), "symmetric about x = 0"),
    ],
)
def test_mirror_refuses_what_it_cannot_do(kw, match):
    base = dict(dx=1e-3, n_fluid=10, n_wall=4, box=(0.04, 0.02), origin=(-0.02, 0.0))
    base.update(kw)
    with pytest.raises(ValueError, match=match):
        SolverConfig(mirror_x=True, **base)
    SolverConfig(mirror_x=False, **base)  # the same without the mirror is fine


def test_mirror_key_on_the_command_line():
    from vesph_jax.cli import parse_settings

    _, solver, _ = parse_settings(["mirror_x=true"])
    assert solver == {"mirror_x": True}


def test_whole_state_with_mirror_images_is_refused():
    """A whole drop given to a mirrored solver would meet its own images (double density)."""
    import jax.numpy as jnp

    from vesph_jax.integrator import Simulator
    from vesph_jax.scenes.drop import DropImpact

    sc = DropImpact(dx=1e-3, **SCENE)
    cfg, _ = sc.build(jnp.float64, mirror_x=True)
    _, whole = sc.build(jnp.float64)
    sim = Simulator(cfg, whole.n)
    with pytest.raises(ValueError, match="x > 0"):
        sim.simulate(
            whole, sc.params(jnp.float64), dt=1e-5, steps_per_save=1, n_saves=1, v_bound=2.0
        )


def _touching_states(**options):
    """Whole and half drop touching the wall, with x-odd v_x and τ_xy (so every parity matters)."""
    import dataclasses

    import jax.numpy as jnp

    from vesph_jax.scenes.drop import DropImpact

    sc = DropImpact(dx=1e-3, wall_half_width=1.2, height=0.5 + 1.2e-3 / 0.02, top=2.0)
    out = []
    for mirror in (False, True):
        cfg, st = sc.build(jnp.float64, mirror_x=mirror, **options)
        fl = jnp.arange(st.n) < cfg.n_fluid
        x, y = st.x / sc.d0, (st.y - st.y[: cfg.n_fluid].min()) / sc.d0
        z = jnp.zeros_like(x)
        st = dataclasses.replace(
            st,
            vx=jnp.where(fl, 0.4 * x * (1 + y), z),
            vy=jnp.where(fl, -1.0 + 0.3 * x * x + 0.1 * y, z),
            rho=jnp.where(fl, sc.rho0 * (1 + 0.01 * jnp.cos(3 * x) * (1 + y)), sc.rho0),
            txx=jnp.where(fl, 5.0 * (1 + x * x), z),
            txy=jnp.where(fl, 3.0 * x * (1 + y), z),
            tyy=jnp.where(fl, 2.0 * (1 + y), z),
        )
        out.append((cfg, st))
    return sc, out


@pytest.mark.parametrize(
    "options",
    [
        {},
        dict(gradient_correction=True, wall_stress="zero", wall_continuity="wall"),
        dict(wall_normal_ghost="unilateral", artificial_stress=True, artificial_viscosity=0.1),
        dict(wall_normal_ghost="free", wall_slip=True, wall_adhesion=False, wall_suction=False),
        dict(constitutive="log", shift_velocity="relative", shift_anticlump=0.2),
        dict(shift_velocity="relative", shift_speed_time="midpoint"),
    ],
)
def test_half_rates_equal_whole_rates(options):
    """One evaluation and shift of the half drop equals the whole drop's on its particles, for
    the solver options whose terms gather x-odd fields (wall ghosts, stresses, normals)."""
    import jax
    import jax.numpy as jnp

    from vesph_jax import integrator as it

    sc, ((cw, sw), (ch, sh)) = _touching_states(**options)
    prm = sc.params(jnp.float64)
    dt = jnp.asarray(1e-5)
    got = []
    for cfg, st in ((cw, sw), (ch, sh)):
        nbrs = it.Simulator(cfg, st.n).allocate(st)
        fl = jnp.arange(st.n) < cfg.n_fluid

        def f(s, idx, cfg=cfg, fl=fl):
            r = it.evaluate(s, idx, prm, cfg, dt)
            # half the state's velocity stands in for v^{n+½} (used by shift_speed_time="midpoint",
            # so that the midpoint case differs from the end case)
            s2 = it.shift(s, r, prm, cfg, dt, fl, (0.5 * s.vx, 0.5 * s.vy))
            return dict(
                drho=r.p1.drho,
                ax=r.p2.ax,
                ay=r.p2.ay,
                surface=r.surface * 1.0,
                rho=r.rho,
                txx=r.tau[0],
                txy=r.tau[1],
                tyy=r.tau[2],
                sx=s2.x,
                sy=s2.y,
                svx=s2.vx,
            )

        got.append(jax.jit(f)(st, nbrs.idx))
    whole, half = got
    xw = np.asarray(sw.x)
    keep = np.concatenate([xw[: cw.n_fluid] > 0, xw[cw.n_fluid :] > 0])
    # the drop touches the wall: fluid–wall pairs and surface flags take part
    assert np.asarray(half["surface"]).sum() > 10
    for k in whole:
        a = np.asarray(whole[k])[keep]
        b = np.asarray(half[k])
        np.testing.assert_allclose(
            b, a, rtol=0, atol=1e-10 * max(np.abs(a).max(), 1e-30), err_msg=k
        )


def test_stored_configuration_without_mirror_key_runs_the_whole_drop():
    """Run files written before mirror_x existed ran the whole drop: reading one keeps it."""
    from vesph_jax import runfile
    from vesph_jax.drop_run import RunOptions

    flags, settings = runfile.resolved(RunOptions())
    assert settings["mirror_x"] is True  # today's default is stored explicitly
    del settings["mirror_x"]
    text = runfile.to_text(flags, settings)
    _, back = runfile.stored_configuration(text, "old.h5")
    assert back["mirror_x"] is False
    assert runfile.options_from(flags, back).solver["mirror_x"] is False


def test_stored_configuration_keeps_the_anticlump_form():
    """`shift_anticlump_form` is stored with the run, and a file from before it (session 20)
    reads as Lind's form, the one it ran."""
    from vesph_jax import runfile
    from vesph_jax.drop_run import RunOptions

    flags, settings = runfile.resolved(RunOptions(solver={"shift_anticlump_form": "excess"}))
    _, back = runfile.stored_configuration(runfile.to_text(flags, settings), "new.h5")
    assert runfile.options_from(flags, back).solver["shift_anticlump_form"] == "excess"
    del settings["shift_anticlump_form"]
    _, back = runfile.stored_configuration(runfile.to_text(flags, settings), "old.h5")
    assert runfile.options_from(flags, back).solver["shift_anticlump_form"] == "lind"


def test_stored_configuration_keeps_the_session_21_choices():
    """`pair_repulsion` and `shift_speed_time` are stored with the run; a file from before them
    reads as the run it was: no repulsion, the end-of-step shift speed."""
    from vesph_jax import runfile
    from vesph_jax.drop_run import RunOptions

    new = {"pair_repulsion": 3.0, "shift_speed_time": "midpoint"}
    flags, settings = runfile.resolved(RunOptions(solver=dict(new)))
    _, back = runfile.stored_configuration(runfile.to_text(flags, settings), "new.h5")
    solver = runfile.options_from(flags, back).solver
    assert {k: solver[k] for k in new} == new
    for k in new:
        del settings[k]
    _, back = runfile.stored_configuration(runfile.to_text(flags, settings), "old.h5")
    solver = runfile.options_from(flags, back).solver
    assert solver["pair_repulsion"] == 0.0 and solver["shift_speed_time"] == "end"


def test_stored_configuration_without_wall_row_window_reads_every_row():
    """A file from before `wall_row_window` (session 24) reads as the program that wrote it,
    every wall row (0); a stored window is kept."""
    from vesph_jax import runfile
    from vesph_jax.drop_run import RunOptions

    flags, settings = runfile.resolved(RunOptions(solver={"wall_row_window": 0.25}))
    _, back = runfile.stored_configuration(runfile.to_text(flags, settings), "new.h5")
    assert runfile.options_from(flags, back).solver["wall_row_window"] == 0.25
    del settings["wall_row_window"]
    _, back = runfile.stored_configuration(runfile.to_text(flags, settings), "old.h5")
    assert runfile.options_from(flags, back).solver["wall_row_window"] == 0.0


def test_asymmetric_gravity_and_whole_wall_are_refused():
    import dataclasses

    import jax.numpy as jnp

    from vesph_jax.scenes.drop import DropImpact
    from vesph_jax.symmetry import check_half_state

    sc = DropImpact(dx=1e-3, **SCENE)
    cfg, half = sc.build(jnp.float64, mirror_x=True)
    check_half_state(half.x, cfg, fresh=True, gx=0.0)  # the scene's own half state passes
    with pytest.raises(ValueError, match="g_x"):
        check_half_state(half.x, cfg, gx=0.1)
    wall_whole = half.x.at[cfg.n_fluid].set(-0.01)
    with pytest.raises(ValueError, match="wall particles"):
        check_half_state(wall_whole, cfg)
    on_plane = half.x.at[0].set(0.0)
    with pytest.raises(ValueError, match="at the start"):
        check_half_state(on_plane, cfg, fresh=True)
    check_half_state(dataclasses.replace(half, x=on_plane).x, cfg)  # drifted onto the plane: ok


def test_relative_max_shift_uses_one_velocity_scale():
    """`shift_velocity="relative_max"`: every interior particle is shifted by −A h U Δt ∇C with
    one U = max_j |v_j − v̄| over the fluid (δ⁺-SPH's U_max, Sun et al. 2017), computed here from
    the state, for the whole drop and the half drop with its images; a uniform velocity added to
    the fluid changes nothing (Galilean invariance)."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from vesph_jax import integrator as it

    sc, states = _touching_states(shift_velocity="relative_max")
    prm = sc.params(jnp.float64)
    dt = 1e-5
    for cfg, st in states:
        nbrs = it.Simulator(cfg, st.n).allocate(st)
        fl = jnp.arange(st.n) < cfg.n_fluid
        r = jax.jit(lambda s, idx, c=cfg: it.evaluate(s, idx, prm, c, dt))(st, nbrs.idx)
        shift = jax.jit(lambda s, c, r=r, fl=fl: it.shift(s, r, prm, c, dt, fl), static_argnums=1)
        s1 = shift(st, cfg)
        nf = cfg.n_fluid
        vx, vy = np.asarray(st.vx[:nf]), np.asarray(st.vy[:nf])
        # v̄: the half drop's mean v_x is that of the whole drop, 0 (x-odd)
        mvx = 0.0 if cfg.mirror_x else vx.mean()
        u = np.hypot(vx - mvx, vy - vy.mean()).max()
        gx, gy = np.asarray(r.p1.scx[:nf]), np.asarray(r.p1.scy[:nf])
        dx, dy = np.asarray(s1.x - st.x)[:nf], np.asarray(s1.y - st.y)[:nf]
        interior = ~np.asarray(r.surface[:nf] | r.p2.band[:nf])
        coef = float(prm.shift_a) * cfg.h * u * dt
        uncapped = interior & (coef * np.hypot(gx, gy) < 0.99 * cfg.shift_cap * cfg.dx)
        assert uncapped.sum() > 50
        np.testing.assert_allclose(dx[uncapped], -coef * gx[uncapped], rtol=1e-9, atol=1e-16)
        np.testing.assert_allclose(dy[uncapped], -coef * gy[uncapped], rtol=1e-9, atol=1e-16)
        # the "relative" law scales each particle by its own |v_i − v̄| ≤ U: never a larger shift
        s0 = shift(st, dataclasses.replace(cfg, shift_velocity="relative"))
        d0 = np.hypot(*(np.asarray(a - b)[:nf] for a, b in ((s0.x, st.x), (s0.y, st.y))))
        assert np.all(d0 <= np.hypot(dx, dy) * (1 + 1e-9) + 1e-16)
        assert d0[uncapped].max() < 0.99 * np.hypot(dx, dy)[uncapped].max()
        # a uniform velocity (v_x too for the whole drop; the half drop's v_x stays x-odd)
        ux = 0.0 if cfg.mirror_x else -0.4
        moved = dataclasses.replace(
            st, vx=jnp.where(fl, st.vx + ux, st.vx), vy=jnp.where(fl, st.vy + 0.7, st.vy)
        )
        s2 = shift(moved, cfg)
        np.testing.assert_allclose(np.asarray(s2.x), np.asarray(s1.x), rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.asarray(s2.y), np.asarray(s1.y), rtol=0, atol=1e-15)
