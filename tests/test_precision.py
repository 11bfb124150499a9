"""Float32 accumulation: the Kahan-compensated updates of the time and (as an option) of the
positions (`integrator.compensated_add`, `SolverConfig.compensated_positions`).

Reference values are exact sums computed in float64 (an independent computation: n equal
increments of a float64 start are n·δ to float64 round-off).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from vesph_jax import integrator
from vesph_jax.scenes.drop import DropImpact


def _repeat_add(a0, da, n, compensated):
    def body(_, carry):
        a, c = carry
        if compensated:
            return integrator.compensated_add(a, c, da)
        return a + da, c

    return jax.lax.fori_loop(0, n, body, (a0, jnp.zeros_like(a0)))


def test_compensated_add_keeps_increments_below_half_an_ulp():
    # 0.02 m (a rim position) is spaced 1.86e-9 m apart in float32: a 1e-10 m increment is lost
    a0 = jnp.full((3,), 0.02, jnp.float32)
    da = jnp.asarray(1e-10, jnp.float32)
    exact = np.float64(a0[0]) + 5000 * np.float64(da)
    a, c = jax.jit(lambda: _repeat_add(a0, da, 5000, True))()
    plain, _ = jax.jit(lambda: _repeat_add(a0, da, 5000, False))()
    err = np.abs(np.asarray(a, np.float64) - np.asarray(c, np.float64) - exact)
    assert np.all(err < 1e-12)
    # the plain float32 sum does not move at all: the test can tell the two apart
    assert np.all(np.asarray(plain) == np.float32(0.02))


def test_compensated_time_stays_within_one_ulp():
    # the validation case's Δt; 9,830 steps reach T ≈ 4.2, where the plain sum was 3e-4 off in T
    dt = 8.547008547008548e-06
    t, tc = jax.jit(
        lambda: _repeat_add(jnp.zeros((), jnp.float32), jnp.asarray(dt, jnp.float32), 9830, True)
    )()
    plain, _ = jax.jit(
        lambda: _repeat_add(jnp.zeros((), jnp.float32), jnp.asarray(dt, jnp.float32), 9830, False)
    )()
    exact = 9830 * np.float64(np.float32(dt))
    ulp = np.spacing(np.float32(exact))
    assert abs(float(t) - exact) <= ulp
    assert abs(float(plain) - exact) > 10 * ulp


def test_float64_sum_is_plain_and_leaves_c_zero():
    a = jnp.asarray([0.02, 0.01], jnp.float64)
    s, c = integrator.compensated_add(a, jnp.zeros_like(a), jnp.asarray(1e-19, jnp.float64))
    np.testing.assert_array_equal(np.asarray(s), np.asarray(a + 1e-19))
    np.testing.assert_array_equal(np.asarray(c), 0.0)


def test_float32_drift_moves_particles_by_sub_ulp_steps():
    """With `compensated_positions`, the drop's drift in float32 with a velocity whose step is
    1e-10 m (below half the spacing of most of its positions) moves the particles as the exact
    sum does; by default the plain sums leave them where they are."""
    cfg, st = DropImpact().build(jnp.float32, mirror_x=True, compensated_positions=True)
    fluid = np.arange(st.n) < cfg.n_fluid
    v = jnp.where(jnp.asarray(fluid), 1e-4, 0.0).astype(jnp.float32)
    st = dataclasses.replace(st, vx=v, vy=v)
    dt, n = jnp.asarray(1e-6, jnp.float32), 2000

    def run(s):
        return jax.lax.fori_loop(0, n, lambda _, q: integrator.drift(q, cfg, dt), s)

    out = jax.jit(run)(st)
    moved = np.asarray(out.x, np.float64) - np.asarray(out.xc, np.float64)
    moved -= np.asarray(st.x, np.float64)
    expected = n * np.float64(np.float32(1e-4) * np.float32(1e-6))
    np.testing.assert_allclose(moved[fluid], expected, rtol=1e-3)
    np.testing.assert_array_equal(np.asarray(out.x)[~fluid], np.asarray(st.x)[~fluid])
    # with plain float32 sums no particle with |x| > 2⁻⁷ m (spacing 9.3e-10 m) would move in
    # x, and none in y (the drop starts at y > 2⁻⁶ m, spacing ≥ 1.86e-9 m)
    assert (fluid & (np.abs(np.asarray(st.x)) > 2.0**-7)).sum() > 100
    assert np.asarray(st.y)[fluid].min() > 2.0**-6
    moved_y = np.asarray(out.y, np.float64) - np.asarray(out.yc, np.float64) - np.asarray(st.y)
    np.testing.assert_allclose(moved_y[fluid], expected, rtol=1e-3)
    plain_cfg = dataclasses.replace(cfg, compensated_positions=False)
    plain = jax.jit(
        lambda s: jax.lax.fori_loop(0, n, lambda _, q: integrator.drift(q, plain_cfg, dt), s)
    )(st)
    np.testing.assert_array_equal(np.asarray(plain.y), np.asarray(st.y))
    np.testing.assert_array_equal(np.asarray(plain.yc), 0.0)


def test_float64_drift_is_bit_identical_with_and_without_compensation():
    """In float64 `compensated_positions` changes nothing: the same x, y bit for bit, and the
    compensation terms stay zero (so float64 runs of earlier sessions are reproduced)."""
    cfg, st = DropImpact().build(jnp.float64, mirror_x=True, compensated_positions=True)
    fluid = jnp.arange(st.n) < cfg.n_fluid
    v = jnp.where(fluid, 0.37, 0.0)
    st = dataclasses.replace(st, vx=v, vy=-v, ax=v, ay=v)
    dt = jnp.asarray(8.547008547008548e-06, jnp.float64)
    off = dataclasses.replace(cfg, compensated_positions=False)

    def run(c):
        return jax.jit(
            lambda s: jax.lax.fori_loop(0, 50, lambda _, q: integrator.drift(q, c, dt), s)
        )(st)

    a, b = run(cfg), run(off)
    for k in ("x", "y", "vx", "vy"):
        np.testing.assert_array_equal(np.asarray(getattr(a, k)), np.asarray(getattr(b, k)))
    for k in ("xc", "yc"):
        np.testing.assert_array_equal(np.asarray(getattr(a, k)), 0.0)
