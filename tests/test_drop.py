"""Drop-impact solver properties: invariants, symmetry, the exact Newtonian limit, no recompile,
vmap = loop of single runs, finite gradients that match central differences (float64)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax import integrator
from vesph_jax.scenes.drop import DropImpact

DT = 2e-5  # fixed, below every stability limit of these cases (acoustic ≈ 3e-5 s at dx = 1e-3)


def _scene(**kw):
    base = dict(dx=1e-3, wall_half_width=1.2, height=0.56, top=2.0)
    base.update(kw)
    return DropImpact(**base)


@pytest.fixture(scope="module")
def drop_sim():
    sc = _scene()
    cfg, st = sc.build(jnp.float64)
    sim = integrator.Simulator(cfg, st.n)
    return sc, cfg, st, sim


def _run(sim, sc, st, prm, n_saves=4, steps=25):
    return sim.simulate(
        st, prm, dt=DT, steps_per_save=steps, n_saves=n_saves, v_bound=1.5 * sc.impact_speed
    )


def test_short_drop_invariants(drop_sim):
    """No NaN, bounded area drift, zero net x-momentum, left-right mirror symmetry."""
    sc, cfg, st, sim = drop_sim
    res = _run(sim, sc, st, sc.params(jnp.float64))
    f = res.fields
    for k in ("x", "y", "vx", "vy", "rho", "txx", "txy", "tyy"):
        assert np.all(np.isfinite(f[k])), k
    # the t = 0 snapshot is the initialised state: it holds the surface flags (the lattice
    # disc's perimeter, tests/test_free_surface.py), as every later snapshot does
    assert 0 < f["surface"][0].sum() < 0.5 * f["surface"][0].size
    # the drop has reached the wall in this window (contact ~ 0.06 d0 / V = 1.2 ms)
    assert f["y"][-1].min() < 1.0 * sc.dx < f["y"][0].min()
    m = sc.rho0 * sc.dx**2
    area = (m / f["rho"]).sum(axis=1)
    assert np.abs(area / area[0] - 1).max() < 0.02
    # net x-momentum: zero by symmetry of the initial data and of the pair forces
    px = m * f["vx"].sum(axis=1)
    assert np.abs(px).max() < 1e-9 * m * f["vy"].size
    # mirror symmetry: the lattice is symmetric about x = 0; compare sorted mirrored positions
    x, y = f["x"][-1], f["y"][-1]
    a = np.lexsort((np.round(y, 9), np.round(x, 9)))
    b = np.lexsort((np.round(y, 9), np.round(-x, 9)))
    np.testing.assert_allclose(x[a], -x[b], atol=1e-9)
    np.testing.assert_allclose(y[a], y[b], atol=1e-9)


def test_newtonian_limit_exact(drop_sim):
    """Wi = 0 equals a Newtonian run of viscosity η₀ (β = 1) to round-off (spec §1)."""
    sc, cfg, st, sim = drop_sim
    r0 = _run(sim, sc, st, sc.params(jnp.float64, wi=0.0), n_saves=2)
    r1 = _run(sim, sc, st, sc.params(jnp.float64, beta=1.0), n_saves=2)
    for k in ("x", "y", "vx", "vy", "rho"):
        np.testing.assert_allclose(r0.fields[k], r1.fields[k], rtol=0, atol=1e-12)
    assert np.all(r0.fields["txx"] == 0)


def test_no_recompile_for_new_parameters(drop_sim):
    sc, cfg, st, sim = drop_sim
    _run(sim, sc, st, sc.params(jnp.float64, re=3.0, wi=0.5, beta=0.3), n_saves=1)
    before = sim.compile_count
    _run(sim, sc, st, sc.params(jnp.float64, re=7.0, wi=2.0, beta=0.05), n_saves=1)
    assert sim.compile_count == before


def _rollout_fn(cfg, sc, nbrs, steps, n_saves):
    def f(prm, st):
        _, _, mons, snaps = integrator.rollout(
            st,
            nbrs,
            prm,
            cfg,
            DT,
            steps_per_save=steps,
            n_saves=n_saves,
            v_bound=1.5 * sc.impact_speed,
        )
        return mons, snaps

    return f


def test_vmap_equals_single_runs(drop_sim):
    sc, cfg, st, sim = drop_sim
    nbrs = sim.allocate(st, extra_capacity=4)
    prm0 = sc.params(jnp.float64)
    st0 = integrator.initialise(st, nbrs, prm0, cfg)
    f = jax.jit(_rollout_fn(cfg, sc, nbrs, steps=20, n_saves=2))
    wis = jnp.array([0.5, 2.0])
    batch = jax.vmap(lambda w: sc.params(jnp.float64, wi=w))(wis)
    mons_b, snaps_b = jax.jit(jax.vmap(f, in_axes=(0, None)))(batch, st0)
    assert int(jnp.max(mons_b.err)) == 0
    for k, w in enumerate(wis):
        mons, snaps = f(sc.params(jnp.float64, wi=w), st0)
        for name in ("x", "y", "vx", "vy", "txx"):
            np.testing.assert_allclose(snaps_b[name][k], snaps[name], rtol=1e-10, atol=1e-12)


def test_grad_matches_central_difference():
    """jax.grad of a short rollout (through first contact) w.r.t. Wi and Re is finite and matches
    a float64 central difference. Shifting off: surface flags then do not enter the dynamics, so
    no discrete switch can flip between the perturbed runs."""
    sc = _scene(height=0.53)
    cfg, st = sc.build(jnp.float64, shifting=False)
    sim = integrator.Simulator(cfg, st.n)
    nbrs = sim.allocate(st, extra_capacity=4)
    st0 = integrator.initialise(st, nbrs, sc.params(jnp.float64), cfg)
    f = _rollout_fn(cfg, sc, nbrs, steps=15, n_saves=2)

    def loss(x):
        re, wi = x[0], x[1]
        mons, snaps = f(sc.params(jnp.float64, re=re, wi=wi), st0)
        return jnp.mean(snaps["txx"][-1] ** 2) * 1e-4 + jnp.mean(snaps["vy"][-1] ** 2)

    x0 = jnp.array([5.0, 1.0])
    g = jax.jit(jax.grad(loss))(x0)
    assert np.all(np.isfinite(np.asarray(g)))
    lj = jax.jit(loss)
    for k in range(2):
        eps = 1e-5 * float(x0[k])
        e = jnp.zeros(2).at[k].set(eps)
        fd = (lj(x0 + e) - lj(x0 - e)) / (2 * eps)
        assert abs(float(g[k]) - float(fd)) <= 1e-4 * abs(float(fd)) + 1e-12, (k, g, fd)
    # forward mode (memory flat in the horizon) gives the same directional derivative
    v = jnp.array([0.3, -1.2])
    _, jv = jax.jit(lambda x: jax.jvp(loss, (x,), (v,)))(x0)
    np.testing.assert_allclose(float(jv), float(g @ v), rtol=1e-8)


def test_overflow_reallocates_and_redoes_the_chunk():
    """A list allocated with no spare capacity overflows when the drop hits the wall (new
    fluid–wall pairs); the driver must reallocate and redo the chunk, giving the same result as a
    run that never overflowed."""
    sc = _scene()
    out = {}
    for mult in (1.0, 2.0):
        cfg, st = sc.build(jnp.float64, capacity_multiplier=mult)
        sim = integrator.Simulator(cfg, st.n)
        out[mult] = _run(sim, sc, st, sc.params(jnp.float64), n_saves=3)
    assert out[1.0].reallocations >= 1
    assert out[2.0].reallocations == 0
    for k in ("x", "y", "vx", "vy", "rho", "txx"):
        np.testing.assert_allclose(out[1.0].fields[k], out[2.0].fields[k], rtol=1e-9, atol=1e-9)


def test_overflow_inside_traced_rollout_is_loud():
    """A traced rollout cannot reallocate: overflow must raise, not continue with dropped pairs."""
    sc = _scene()
    cfg, st = sc.build(jnp.float64, capacity_multiplier=1.0)
    sim = integrator.Simulator(cfg, st.n)
    nbrs = sim.allocate(st)
    prm = sc.params(jnp.float64)
    st0 = integrator.initialise(st, nbrs, prm, cfg)

    @jax.jit
    def f(prm):
        _, _, mons, snaps = integrator.rollout(
            st0, nbrs, prm, cfg, DT, steps_per_save=25, n_saves=3, v_bound=1.5 * sc.impact_speed
        )
        return integrator.raise_if_failed(snaps["y"], mons)

    with pytest.raises(Exception, match="overflow"):
        jax.block_until_ready(f(prm))


def test_gradient_finite_from_rest():
    """A rollout that starts at rest (all speeds 0) has finite gradients of every output,
    monitors included (no sqrt(0) in the cotangents)."""
    from vesph_jax.parameters import fluid_params
    from vesph_jax.scenes.layer import PeriodicLayer

    lay = PeriodicLayer(dx=1e-3, width=0.012, depth=0.006, c=10.0, eta=1.0, g=0.0)
    cfg, st = lay.build(jnp.float64)
    sim = integrator.Simulator(cfg, st.n)
    nbrs = sim.allocate(st, extra_capacity=2)

    def loss(eta):
        prm = fluid_params(
            rho0=1000.0, c=10.0, eta0=eta, beta=1.0, lam=0.0, gy=0.0, shift_a=0.0, dtype=jnp.float64
        )
        s0 = integrator.initialise(st, nbrs, prm, cfg)
        _, _, mons, snaps = integrator.rollout(
            s0, nbrs, prm, cfg, 1e-5, steps_per_save=3, n_saves=2, v_bound=1.0
        )
        return jnp.sum(snaps["y"]) + jnp.sum(mons.vmax) + jnp.sum(mons.min_eig)

    g = jax.jit(jax.grad(loss))(jnp.asarray(1.0))
    assert np.isfinite(float(g))
