"""SPH first-derivative operators of `equations.pass_one` on a square lattice patch.

For a linear velocity field v = v₀ + G x the exact gradient is k = G and the exact continuity
rate is dρ/dt = −ρ tr G. On a perfect square lattice with h = 1.5Δx the uncorrected SPH gradient
Σ_j V_j (v_j − v_i) ⊗ ∇_i W_ij equals 1.0067 × exact for particles with full kernel support
(physics-spec §2), so the tolerance against the exact value is 1 % and against 1.0067 × exact
1e-3. The kernel-gradient correction matrix L_i = Σ_j V_j (x_j − x_i) ⊗ ∇_i W_ij (Bonet & Lok
1999; Marrone et al. 2010's B_i⁻¹) is then 1.0067 I.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import square_lattice
from scipy.spatial import cKDTree

from vesph_jax import equations as eq
from vesph_jax.config import SolverConfig
from vesph_jax.kernels import cubic_w
from vesph_jax.parameters import fluid_params

DX = 1e-3
NSIDE = 16
LATTICE_GRADIENT_FACTOR = 1.0067  # physics-spec §2

G_CASES = {
    "general": np.array([[3.0, -1.5], [2.0, 0.5]]),
    "shear": np.array([[0.0, 10.0], [0.0, 0.0]]),
    "rotation": np.array([[0.0, -4.0], [4.0, 0.0]]),
    "compression": np.array([[-2.0, 0.0], [0.0, -2.0]]),
}


def brute_idx(x, y, rc):
    """(2, P) pair index array, i < j, all pairs closer than rc (OrderedSparse convention)."""
    pairs = cKDTree(np.stack([x, y], axis=1)).query_pairs(rc, output_type="ndarray")
    pairs = np.sort(pairs, axis=1)
    return jnp.asarray(pairs.T.astype(np.int32))


def lattice_pairs(xx, yy, **cfg_kw):
    """(pairs, config) of the brute-force list of (xx, yy): a SolverConfig at DX on a 0.1 m box
    with the given choices, pairs a little beyond 2h."""
    cfg = SolverConfig(dx=DX, n_fluid=len(xx), box=(0.1, 0.1), **cfg_kw)
    idx = brute_idx(xx, yy, cfg.r_cut * 1.01)
    return eq.pair_geometry(jnp.asarray(xx), jnp.asarray(yy), idx, cfg), cfg


@pytest.fixture(scope="module")
def patch():
    x, y = square_lattice(NSIDE, DX)
    n = x.size
    cfg = SolverConfig(dx=DX, n_fluid=n, n_wall=0, box=(NSIDE * DX * 2, NSIDE * DX * 2))
    idx = brute_idx(x, y, cfg.r_cut * 1.01)  # a little beyond 2h, as a skin list would
    pr = eq.pair_geometry(jnp.asarray(x), jnp.asarray(y), idx, cfg)
    # full support: at least 2h = 3Δx (plus one) from every edge of the patch
    margin = cfg.r_cut + DX
    lo, hi = margin, NSIDE * DX - margin
    interior = (x > lo) & (x < hi) & (y > lo) & (y < hi)
    assert interior.sum() >= 36
    prm = fluid_params(rho0=1000.0, dtype=jnp.float64)

    @jax.jit
    def run(vx, vy):
        rho = jnp.full((n,), prm.rho0)
        return eq.pass_one(pr, vx, vy, rho, prm, cfg, detection=True)

    return dict(x=x, y=y, cfg=cfg, interior=interior, prm=prm, run=run)


@pytest.mark.parametrize("case", list(G_CASES))
def test_velocity_gradient_of_linear_field(patch, case):
    G = G_CASES[case]
    x, y = patch["x"], patch["y"]
    v0 = np.array([0.7, -1.3])  # a uniform velocity must not matter (Galilean invariance)
    vx = v0[0] + G[0, 0] * x + G[0, 1] * y
    vy = v0[1] + G[1, 0] * x + G[1, 1] * y
    p1 = patch["run"](jnp.asarray(vx), jnp.asarray(vy))
    m = patch["interior"]
    k = np.stack(
        [np.asarray(p1.kxx)[m], np.asarray(p1.kxy)[m], np.asarray(p1.kyx)[m], np.asarray(p1.kyy)[m]]
    )  # k^{αβ} = ∂v^α/∂x^β
    exact = G.reshape(4, 1)
    scale = np.abs(G).max()
    # within the lattice error (1 %) of the exact gradient
    np.testing.assert_allclose(k, np.broadcast_to(exact, k.shape), rtol=0, atol=1e-2 * scale)
    # and precisely the spec's lattice factor
    np.testing.assert_allclose(
        k, LATTICE_GRADIENT_FACTOR * np.broadcast_to(exact, k.shape), rtol=0, atol=1e-3 * scale
    )


@pytest.mark.parametrize("case", list(G_CASES))
def test_continuity_rate_of_linear_field(patch, case):
    G = G_CASES[case]
    x, y = patch["x"], patch["y"]
    vx = G[0, 0] * x + G[0, 1] * y
    vy = G[1, 0] * x + G[1, 1] * y
    p1 = patch["run"](jnp.asarray(vx), jnp.asarray(vy))
    rho0 = float(patch["prm"].rho0)
    drho = np.asarray(p1.drho)[patch["interior"]]
    exact = -rho0 * np.trace(G)
    # |G_xx| + |G_yy| bounds |tr G|; |G|max keeps a tolerance for the traceless cases
    scale = rho0 * max(abs(G[0, 0]) + abs(G[1, 1]), np.abs(G).max())
    np.testing.assert_allclose(drho, exact, rtol=0, atol=1e-2 * scale)
    np.testing.assert_allclose(drho, LATTICE_GRADIENT_FACTOR * exact, rtol=0, atol=1e-3 * scale)


def test_kernel_sums_of_pass_one(patch):
    # interior: C = ρ*/ρ₀ = Σ_j V_j W_ij ≈ 1.0034 (spec §2), ∇C = 0 (symmetry),
    # L = B⁻¹ = 1.0067 I (spec §2 lattice factor)
    n = patch["x"].size
    z = jnp.zeros((n,))
    p1 = patch["run"](z, z)
    m = patch["interior"]
    rho0 = float(patch["prm"].rho0)
    np.testing.assert_allclose(np.asarray(p1.conc)[m], 1.0034, atol=1e-3)
    np.testing.assert_allclose(np.asarray(p1.rho_star)[m] / rho0, 1.0034, atol=1e-3)
    gscale = 1.0 / DX
    np.testing.assert_allclose(np.asarray(p1.gcx)[m], 0.0, atol=1e-10 * gscale)
    np.testing.assert_allclose(np.asarray(p1.gcy)[m], 0.0, atol=1e-10 * gscale)
    np.testing.assert_allclose(np.asarray(p1.lxx)[m], LATTICE_GRADIENT_FACTOR, atol=1e-3)
    np.testing.assert_allclose(np.asarray(p1.lyy)[m], LATTICE_GRADIENT_FACTOR, atol=1e-3)
    np.testing.assert_allclose(np.asarray(p1.lxy)[m], 0.0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(p1.lyx)[m], 0.0, atol=1e-10)
    # a corner particle has a quarter of its support: C well below 1 and ∇C pointing inward
    # (∇C = Σ V ∇_i W points from the missing half to the particle: outward normal is −∇C)
    x, y = patch["x"], patch["y"]
    c0 = int(np.argmin(x + y))
    r0 = np.hypot(x - x[c0], y - y[c0])
    direct = float(jnp.sum(cubic_w(jnp.asarray(r0), patch["cfg"].h))) * DX * DX
    assert float(p1.conc[c0]) == pytest.approx(direct, rel=1e-12)
    assert float(p1.conc[c0]) < 0.6
    assert float(p1.gcx[c0]) > 0 and float(p1.gcy[c0]) > 0
    # the minimum fluid–fluid pair distance is the lattice spacing
    assert float(p1.min_pair) == pytest.approx(DX, rel=1e-12)


def test_anticlump_shift_gradient_against_brute_force():
    """Lind et al. (2012) eq. (11): the shift gradient Σ_j V_j [1 + R (W_ij/W(Δx))ⁿ] ∇_i W_ij,
    computed here pair by pair in numpy, on a perturbed lattice with one close pair (0.3 Δx)."""
    rng = np.random.default_rng(3)
    x, y = square_lattice(10, DX)
    x = x + 0.05 * DX * rng.standard_normal(x.size)
    y = y + 0.05 * DX * rng.standard_normal(y.size)
    x[44] = x[45] - 0.3 * DX
    y[44] = y[45]
    n = x.size
    r_anti = 0.2
    cfg = SolverConfig(dx=DX, n_fluid=n, box=(0.1, 0.1), shift_anticlump=r_anti)
    prm = fluid_params(rho0=1000.0, dtype=jnp.float64)
    idx = brute_idx(x, y, cfg.r_cut * 1.01)
    pr = eq.pair_geometry(jnp.asarray(x), jnp.asarray(y), idx, cfg)
    rng_rho = 1000.0 * (1 + 0.01 * rng.standard_normal(n))
    z = jnp.zeros(n)
    p1 = eq.pass_one(pr, z, z, jnp.asarray(rng_rho), prm, cfg, detection=True)
    h = cfg.h
    wdx = float(cubic_w(jnp.asarray(DX), h))
    from vesph_jax.kernels import cubic_dw

    ref = np.zeros((n, 2))
    plain = np.zeros((n, 2))
    vol = 1000.0 * DX * DX / rng_rho
    for a in range(n):
        for b in range(n):
            d = np.array([x[a] - x[b], y[a] - y[b]])
            r = np.hypot(*d)
            if a == b or r >= 2 * h:
                continue
            gw = float(cubic_dw(jnp.asarray(r), h)) * d / r
            f = (float(cubic_w(jnp.asarray(r), h)) / wdx) ** cfg.art_n
            ref[a] += vol[b] * (1 + r_anti * f) * gw
            plain[a] += vol[b] * gw
    np.testing.assert_allclose(
        np.asarray(p1.gcx), plain[:, 0], rtol=0, atol=1e-9 * np.abs(plain).max()
    )
    np.testing.assert_allclose(np.asarray(p1.scx), ref[:, 0], rtol=0, atol=1e-9 * np.abs(ref).max())
    np.testing.assert_allclose(np.asarray(p1.scy), ref[:, 1], rtol=0, atol=1e-9 * np.abs(ref).max())
    # the close pair is pushed apart harder than by the plain ∇C: −scx of 44 points away from 45
    assert -p1.scx[44] < -p1.gcx[44] < 0


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_row_sums_match_column_sums_and_derivatives(dtype):
    """`equations.row_sums` (all columns in one variadic reduction, the pair passes' row sums)
    against a `jnp.sum` per column: values, forward and reverse derivatives, and vmap.

    K = 51 > 32: the width at which XLA's CPU tree-reduction rewrite applies to plain sums."""
    ka, kb = jax.random.split(jax.random.PRNGKey(3))
    a = jax.random.normal(ka, (13, 51), dtype)
    b = jax.random.normal(kb, (13, 51), dtype)
    tol = dict(rtol=1e-5, atol=1e-5) if dtype == jnp.float32 else dict(rtol=1e-12, atol=1e-12)

    def fused(a, b):
        s = eq.row_sums((a * b, jnp.sin(a) + b, a))
        return jnp.sum(s[0] * s[1]) + jnp.sum(jnp.cos(s[2]))

    def plain(a, b):
        s = [jnp.sum(c, axis=-1) for c in (a * b, jnp.sin(a) + b, a)]
        return jnp.sum(s[0] * s[1]) + jnp.sum(jnp.cos(s[2]))

    out = eq.row_sums((a, b))
    assert all(o.shape == (13,) and o.dtype == dtype for o in out)
    np.testing.assert_allclose(out[1], jnp.sum(b, axis=-1), **tol)
    np.testing.assert_allclose(fused(a, b), plain(a, b), **tol)
    for g, h in zip(jax.grad(fused, (0, 1))(a, b), jax.grad(plain, (0, 1))(a, b), strict=True):
        np.testing.assert_allclose(g, h, **tol)
    t = (b, a)
    np.testing.assert_allclose(jax.jvp(fused, (a, b), t)[1], jax.jvp(plain, (a, b), t)[1], **tol)
    np.testing.assert_allclose(jax.jacfwd(fused)(a, b), jax.jacrev(plain)(a, b), **tol)
    ab = jnp.stack([a, b])
    np.testing.assert_allclose(
        jax.vmap(jax.grad(fused))(ab, ab[::-1]),
        jnp.stack([jax.grad(plain)(a, b), jax.grad(plain)(b, a)]),
        **tol,
    )


def test_row_sums_promote_columns_and_refuse_integers():
    """Columns of mixed dtypes are summed in one floating dtype (bools counted); a set of only
    integer columns is refused with a message rather than summed in the wrong type."""
    a = jnp.arange(6.0, dtype=jnp.float32).reshape(2, 3)
    flags = a > 1.5
    s, n = eq.row_sums((a, flags))
    assert s.dtype == n.dtype == jnp.float32
    np.testing.assert_array_equal(n, [1.0, 3.0])
    with pytest.raises(TypeError, match="floating-point"):
        eq.row_sums((jnp.ones((2, 3), jnp.int32),))


def test_anticlump_excess_form_zero_on_lattice_and_repels_close_pairs():
    """`shift_anticlump_form="excess"`: R max((W_ij/W(Δx))ⁿ − 1, 0) vanishes on a regular
    lattice, at its edges too (Lind's form adds R × the lattice's ∇C there), and pushes a
    close pair (0.3 Δx) apart, against a numpy pair-by-pair sum."""
    from vesph_jax.kernels import cubic_dw

    x, y = square_lattice(10, DX)
    n = x.size
    prm = fluid_params(rho0=1000.0, dtype=jnp.float64)
    z = jnp.zeros(n)
    rho = jnp.full(n, 1000.0)
    r_anti = 0.2

    def sums(xx, yy, form):
        pr, cfg = lattice_pairs(xx, yy, shift_anticlump=r_anti, shift_anticlump_form=form)
        return eq.pass_one(pr, z, z, rho, prm, cfg, detection=True), cfg

    p1, _ = sums(x, y, "excess")
    # on the exact lattice the shift gradient is the plain ∇C, edges included
    np.testing.assert_allclose(np.asarray(p1.scx), np.asarray(p1.gcx), rtol=0, atol=1e-12 / DX)
    np.testing.assert_allclose(np.asarray(p1.scy), np.asarray(p1.gcy), rtol=0, atol=1e-12 / DX)
    p1l, _ = sums(x, y, "lind")
    edge = int(np.argmin(x + y))  # a corner particle: ∇C is large and Lind's term adds to it
    assert abs(float(p1l.scx[edge] - p1l.gcx[edge])) > 0.05 * abs(float(p1l.gcx[edge]))

    x2, y2 = x.copy(), y.copy()
    x2[44] = x2[45] - 0.3 * DX
    y2[44] = y2[45]
    p1, cfg = sums(x2, y2, "excess")
    h = cfg.h
    wdx = float(cubic_w(jnp.asarray(DX), h))
    ref = np.zeros(n)
    for a in (44, 45):
        for b in range(n):
            d = np.array([x2[a] - x2[b], y2[a] - y2[b]])
            r = np.hypot(*d)
            if a == b or r >= 2 * h:
                continue
            f = (float(cubic_w(jnp.asarray(r), h)) / wdx) ** cfg.art_n
            ref[a] += (
                DX * DX * r_anti * max(f - 1.0, 0.0) * float(cubic_dw(jnp.asarray(r), h)) * d[0] / r
            )
    got = np.asarray(p1.scx - p1.gcx)
    np.testing.assert_allclose(got[[44, 45]], ref[[44, 45]], rtol=1e-9)
    # −(shift gradient) of 44 points away from 45 (to −x), of 45 away from 44 (to +x)
    assert -got[44] < 0 < -got[45]
    # the pair lies along x: no y part, and no other particle is closer than Δx to anyone
    others = np.setdiff1d(np.arange(n), [44, 45])
    np.testing.assert_allclose(np.asarray(p1.scy), np.asarray(p1.gcy), rtol=0, atol=1e-12 / DX)
    np.testing.assert_allclose(got[others], 0.0, rtol=0, atol=1e-12 / DX)
    with pytest.raises(ValueError, match="shift_anticlump_form must be one of"):
        SolverConfig(dx=DX, n_fluid=n, box=(0.1, 0.1), shift_anticlump_form="bad")


def test_pair_repulsion_zero_on_lattice_and_repels_close_pairs():
    """`pair_repulsion`: the soft-sphere force ε c²/Δx (1 − r/r₀)² along x_i − x_j, r < r₀,
    adds nothing on a regular lattice (edges included), and on a pair 0.3 Δx apart it adds
    equal and opposite accelerations that push the two apart, against the formula by hand."""
    x, y = square_lattice(10, DX)
    n = x.size
    prm = fluid_params(rho0=1000.0, c=12.5, dtype=jnp.float64)
    z = jnp.zeros(n)
    rho = jnp.full(n, 1000.0)
    mg = eq.Merged(vx=z, vy=z, rho=rho, p=z, txx=z, txy=z, tyy=z)
    eps, r0 = 0.5, 0.75

    def accel(xx, yy, rep):
        pr, cfg = lattice_pairs(
            xx, yy, free_surface=False, pair_repulsion=rep, pair_repulsion_radius=r0
        )
        p2 = eq.pass_two(pr, mg, None, z, 0.0, prm, cfg, need_gradients=False)
        return np.asarray(p2.ax - prm.gx), np.asarray(p2.ay - prm.gy)

    ax1, ay1 = accel(x, y, eps)
    ax0, ay0 = accel(x, y, 0.0)
    np.testing.assert_allclose(ax1, ax0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ay1, ay0, rtol=0, atol=1e-12)

    x2, y2 = x.copy(), y.copy()
    x2[44] = x2[45] - 0.3 * DX
    y2[44] = y2[45]
    ax1, ay1 = accel(x2, y2, eps)
    ax0, ay0 = accel(x2, y2, 0.0)
    dax, day = ax1 - ax0, ay1 - ay0
    want = eps * 12.5**2 / DX * (1.0 - 0.3 / r0) ** 2  # [m/s²], 44 pushed to −x, 45 to +x
    np.testing.assert_allclose(dax[[44, 45]], [-want, want], rtol=1e-9)
    others = np.setdiff1d(np.arange(n), [44, 45])
    np.testing.assert_allclose(dax[others], 0.0, rtol=0, atol=1e-9 * want)
    np.testing.assert_allclose(day, 0.0, rtol=0, atol=1e-9 * want)
    for bad, key in ((-0.1, "pair_repulsion"), (1.5, "pair_repulsion_radius")):
        kw = {key: bad}
        with pytest.raises(ValueError, match=f"{key} must be in"):
            SolverConfig(dx=DX, n_fluid=n, box=(0.1, 0.1), **kw)


def test_pair_repulsion_time_step_limit():
    """The automatic Δt includes 1/ω of an isolated close pair, ω² = 4ε c²/(Δx r₀), only
    when it is on; the drop's run options carry it to `choose_dt`."""
    from vesph_jax.drop_run import RunOptions, choose_dt
    from vesph_jax.timestep import stable_dt

    kw = dict(h=1.5 * DX, rho0=1000.0, c=12.5, eta0=4.0, beta=0.1, lam=0.02, g=9.81, v_bound=4.0)
    _, _, lim = stable_dt(**kw)
    assert "pair_repulsion" not in lim
    dt, active, lim = stable_dt(**kw, repulsion=(10.0, 0.5 * DX, DX))
    assert active == "pair_repulsion"
    np.testing.assert_allclose(dt, 1.0 / np.sqrt(4 * 10.0 * 12.5**2 / (DX * 0.5 * DX)), rtol=1e-12)
    opts = RunOptions(solver={"pair_repulsion": 10.0, "pair_repulsion_radius": 0.5})
    _, info = choose_dt(opts, opts.drop(), 1.5 * opts.dx)
    assert info["active_limit"] == "pair_repulsion"
    _, info = choose_dt(RunOptions(), RunOptions().drop(), 1.5 * opts.dx)
    assert "pair_repulsion" not in info["limits"]
