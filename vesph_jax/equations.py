"""The SPH equations: wall extrapolation, summation density, free-surface detection, continuity,
velocity gradient, the momentum equation and the Oldroyd-B stress update.

One rate evaluation of a step (`integrator.evaluate`) is two fused passes over all neighbour pairs
plus small passes over the fluid–wall pairs only (physics-spec §2 "cost note"):

* **wall pass a** (`wall_velocity`): Shepard sums Σ_f W_wf, Σ_f v_f W_wf → ghost velocities
  v_g = 2 v_wall − ṽ_w of the Adami, Hu & Adams (2012) no-slip wall.
* **pass 1** (`pass_one`): continuity dρ/dt and velocity gradient k (with v_g for wall
  neighbours; continuity optionally with the wall's own velocity), summation density ρ*, concentration C and ∇C, the kernel-gradient correction
  matrix L = B⁻¹, the minimum fluid–fluid pair distance. Then ρ^{n+1} and τ^{n+1} are advanced
  (`integrator.step`), so the force below sees the new density and stress. With the default
  `time_scheme="midpoint"` this pass and wall pass a run on the pairs at the step's midpoint
  positions with v^{n+½}, and wall pass a runs again at x^{n+1} with the predicted v^{n+1} for
  pass 2 (`integrator.evaluate`); with "end" everything is at x^{n+1} with v^{n+½}.
* **wall pass b** (`wall_pressure`): p_w = Σ_f [p_f + ρ_f g·(x_w − x_f)] W_wf / Σ_f W_wf from
  ρ^{n+1}, and τ_w (Shepard) from τ^{n+1}.
* between passes: surface candidates and normals (`surface_normals`).
* **pass 2** (`pass_two`): momentum dv/dt (pressure and polymer stress in the σ/ρ² form of the
  spec's erratum, solvent viscosity in Morris et al. (1997)'s Laplacian form, optional artificial
  stress), the Marrone et al. (2010) scan test, the near-surface band, and ∇ρ, ∇τ for the Taylor
  correction after shifting.

Evaluating the force with the *old* density (a single pass for continuity and momentum) makes the
leap-frog lag the pressure by a step, which is unconditionally unstable: a hydrostatic layer blew
up within 0.02 s that way. Hence continuity before momentum.

Pair layouts (`SolverConfig.neighbour_format`). **Dense** (the default): a jax-md `Dense` list
holds each particle's neighbours in a row of K slots, so each pair appears in both rows.
`dense_pairs` takes the fluid rows, with i the receiver (shape (N_f, 1)) and j the neighbour, fluid
or wall (shape (N_f, K)). `dense_wall_pairs` takes the wall rows, with j the wall receiver and i a
fluid neighbour. Every pair sum is then a row sum (`_reduce`), with no scatter. Each pair's terms
are computed once from each end. **OrderedSparse**: each pair once with i < j. Fluid particles have
the lower indices and wall–wall pairs are masked out of the list, so in every valid pair i is a
fluid particle and j is fluid or wall. The sums are scattered to both ends. jax-md orders the
compacted pairs by their larger index, so the fluid–wall pairs form one contiguous run, which
`wall_window` cuts out with a static size (its contiguity and size are checked every step). Both
layouts give the same rates to round-off (`tests/test_pair_layouts.py`).
∇_i W_ij = W'(r) (x_i − x_j)/r; ∇_j W_ji = −∇_i W_ij. Padding entries (index N) and pairs beyond
the support are masked with the double-`where` pattern, so values and gradients stay finite.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .config import SolverConfig
from .kernels import kernel_dw, kernel_w
from .parameters import FluidParams


class Pairs(NamedTuple):
    """Geometry of the neighbour pairs (shape (P,) each)."""

    i: jnp.ndarray  # first index (fluid for valid pairs), clipped to N-1 for gathers
    j: jnp.ndarray  # second index, clipped
    si: jnp.ndarray  # scatter index of i (N for padding: dropped)
    sj: jnp.ndarray  # scatter index of j
    valid: jnp.ndarray  # bool: a real pair within the kernel support
    fj: jnp.ndarray  # bool: j is a fluid particle
    dx: jnp.ndarray  # x_i − x_j (minimum image in periodic x)
    dy: jnp.ndarray
    r: jnp.ndarray  # |x_i − x_j| (1 where not valid)
    w: jnp.ndarray  # W_ij (0 where not valid)
    gx: jnp.ndarray  # ∂W_ij/∂x_i (0 where not valid)
    gy: jnp.ndarray
    dwr: jnp.ndarray  # W'(r) r = (x_i − x_j)·∇_i W_ij
    # mirror symmetry (`SolverConfig.mirror_x`): ±1 per pair, −1 where that side is the mirror
    # image (x → −x) of particle i (or j); the gathers of x-odd fields (v_x, τ_xy, n_x, …)
    # multiply by it (`_odd`). None where that side is never a mirror image.
    mi: jnp.ndarray | None = None
    mj: jnp.ndarray | None = None


def pair_geometry(x, y, idx, cfg: SolverConfig) -> Pairs:
    """Pair displacements, kernel values and gradients from a jax-md `OrderedSparse` (2, P)
    index array (each pair once, i < j)."""
    if cfg.mirror_x:
        raise ValueError("pair_geometry: mirror images need the dense layout (dense_pairs)")
    return _geometry(x, y, idx[0], idx[1], cfg)


def dense_pairs(x, y, idx, cfg: SolverConfig) -> Pairs:
    """The fluid particles' rows of a jax-md `Dense` (N, K) list as directed pairs.

    i is the fluid receiver, shape (N_f, 1) (broadcast against the K neighbour slots), j its
    neighbour, fluid or wall, shape (N_f, K). Every pair appears in both particles' rows, so the
    pair sums are row sums (`_reduce`) and no scatter is needed.
    """
    nf = cfg.n_fluid
    rows = jnp.arange(nf, dtype=idx.dtype)[:, None]
    return _geometry(x, y, rows, idx[:nf], cfg, mirrored="j")


def dense_wall_pairs(x, y, idx, cfg: SolverConfig, rows=None):
    """The wall particles' rows of a jax-md `Dense` (N, K) list as fluid–wall pairs: (pairs, ok).

    Same convention as `wall_window`'s pairs (i fluid, j wall), laid out by wall receiver: i has
    shape (R, K_w) and j (R, 1). Wall–wall entries are masked out of the list before jax-md
    compacts each row, so a wall row holds its fluid neighbours in its first slots; only the
    first K_w = `cfg.wall_row_slots` are read. `ok` is False when a wall row has more (the run
    then stops with an error rather than drop pairs).

    `rows`: None for every wall row (R = N_w), or a static-size (R,) array of the wall rows to
    read (particle indices, `reached_wall_rows`); entries equal to the list's padding index are
    empty rows. The wall sums (`_reduce`) go to the rows read; the others get no sum, which is
    what they would get anyway if no fluid particle is in their list row.
    """
    nf, n = cfg.n_fluid, x.shape[0]
    kw = min(idx.shape[1], cfg.wall_row_slots)
    ok = wall_rows_fit(idx, cfg, n)
    if rows is None:
        rows = jnp.arange(nf, n, dtype=idx.dtype)
        sub = idx[nf:n, :kw]
    else:
        # a padding entry reads the last row, and its pairs do not exist (j is padding)
        sub = idx[jnp.minimum(rows, n - 1), :kw]
    return _geometry(x, y, sub, rows[:, None], cfg, mirrored="i"), ok


def wall_rows_fit(idx, cfg: SolverConfig, n: int):
    """False when a wall row of a `Dense` list holds more fluid neighbours than the
    `cfg.wall_row_slots` that `dense_wall_pairs` reads."""
    kw = min(idx.shape[1], cfg.wall_row_slots)
    # with mirror images the list holds the N rows of the real particles over 2N points
    # (`neighbours._real_rows_fns`); the wall rows are nf … N−1 either way
    return ~jnp.any(idx[cfg.n_fluid : n, kw:] < list_size(n, cfg))


def reached_wall_rows(idx, cfg: SolverConfig, n: int, size: int):
    """The wall rows of a `Dense` list that hold a fluid neighbour: (rows, count).

    `rows` has the static `size`: the particle indices of those rows in ascending order, then
    the list's padding index; `count` is how many there are (if it exceeds `size`, `rows`
    holds the first `size` only and the caller must read every row instead). A wall row's
    sums come from its own row only, so a row without a fluid neighbour gets the empty sums
    whether it is read or not (`_reduce` leaves them 0): skipping it changes no value a fluid
    particle reads. Wall–wall entries are masked out and rows are compacted, so the first
    slot tells.
    """
    nf = cfg.n_fluid
    pad = list_size(n, cfg)
    reached = idx[nf:n, 0] < pad
    (sel,) = jnp.nonzero(reached, size=size, fill_value=pad - nf)
    return (sel + nf).astype(idx.dtype), jnp.sum(reached)


def list_size(n: int, cfg: SolverConfig) -> int:
    """Number of points in the neighbour list (its padding index): N, or 2N with the mirror
    images of `SolverConfig.mirror_x` (indices N … 2N−1 are the images of 0 … N−1)."""
    return 2 * n if cfg.mirror_x else n


def _odd(a, idx, sign):
    """Gather of a field that changes sign under the mirror x → −x (v_x, τ_xy, n_x, ∂/∂x …)."""
    g = a[idx]
    return g if sign is None else g * sign


def _geometry(x, y, raw_i, raw_j, cfg: SolverConfig, mirrored: str | None = None) -> Pairs:
    n = x.shape[0]
    n_idx = list_size(n, cfg)
    exists = (raw_i < n_idx) & (raw_j < n_idx)
    mi = mj = None
    if cfg.mirror_x and mirrored is not None:
        # index k ≥ N is the mirror image of particle k − N: same fields, x and the x-odd
        # fields negated (the plane x = 0; spec §6's drop is centred on it)
        raw = raw_j if mirrored == "j" else raw_i
        image = raw >= n
        src = jnp.where(image, raw - n, raw)
        sign = jnp.where(image, -1.0, 1.0).astype(x.dtype)
        if mirrored == "j":
            raw_j, mj = src, sign
        else:
            raw_i, mi = src, sign
    i = jnp.minimum(raw_i, n - 1)
    j = jnp.minimum(raw_j, n - 1)
    dx = _odd(x, i, mi) - _odd(x, j, mj)
    dy = y[i] - y[j]
    if cfg.periodic_x:
        lx = cfg.box[0]
        dx = dx - lx * jnp.round(dx / lx)
    r2 = dx * dx + dy * dy
    rc = cfg.r_cut
    valid = exists & (r2 < rc * rc) & (r2 > 0)
    r = jnp.sqrt(jnp.where(valid, r2, 1.0))  # double-where: no sqrt(0) in the gradient
    h = cfg.h
    w = jnp.where(valid, kernel_w(cfg.kernel)(r, h), 0.0)
    dw = jnp.where(valid, kernel_dw(cfg.kernel)(r, h), 0.0)
    f = dw / r
    return Pairs(
        i=i,
        j=j,
        si=jnp.where(exists, raw_i, n),
        sj=jnp.where(exists, raw_j, n),
        valid=valid,
        fj=j < cfg.n_fluid,
        dx=dx,
        dy=dy,
        r=r,
        w=w,
        gx=f * dx,
        gy=f * dy,
        dwr=dw * r,
        mi=mi,
        mj=mj,
    )


def wall_window(idx, cfg: SolverConfig, n: int, capacity: int):
    """The fluid–wall pairs of an OrderedSparse list as a (2, capacity) index array.

    Returns (window, ok): `ok` is False when the fluid–wall pairs are not one contiguous run or do
    not fit the window (then the run stops with an overflow error rather than drop pairs).
    """
    nf = cfg.n_fluid
    sender = idx[1]
    is_wall_pair = (sender >= nf) & (sender < n)
    n_wall_pairs = jnp.sum(is_wall_pair)
    start = jnp.sum((sender < nf) & (idx[0] < n))
    padded = jnp.concatenate([idx, jnp.full((2, capacity), n, idx.dtype)], axis=1)
    win = jax.lax.dynamic_slice(padded, (0, start), (2, capacity))
    in_win = jnp.sum((win[1] >= nf) & (win[1] < n))
    ok = (n_wall_pairs <= capacity) & (in_win == n_wall_pairs)
    # entries of the window that are not fluid–wall pairs become padding
    keep = (win[1] >= nf) & (win[1] < n)
    win = jnp.where(keep[None, :], win, n)
    return win, ok


def _add_all(a, b):
    return tuple(p + q for p, q in zip(a, b, strict=True))


def row_sums(cols) -> tuple:
    """Σ over the last axis of each of the (R, K) arrays `cols`, as one variadic reduction.

    One reduction of all the columns together is one loop over the pairs, into which XLA fuses
    every column's arithmetic and the gathers they share. With a separate `jnp.sum` per column
    (K > 32), XLA's CPU tree-reduction rewrite turns each sum into a reduce-window, which is not
    fused with its producers, so the columns' pair values are written to memory first (35
    arrays of (N_f, K) in the half drop's step), and the step was 1.7× slower; a split of K that
    avoids the rewrite was still 1.5× slower (`benchmarks/row_sum_form.py`;
    `benchmarks/results/README.md`, session 8). The rewrite skips variadic reductions. The
    summation order is sequential along K. The columns are promoted to one floating dtype
    (a variadic reduction needs one precision; bool columns are counted). The tangents are the
    plain sums (linear, so reverse mode can transpose them; jax has no transpose rule for a
    general variadic reduction).
    """
    cols = tuple(cols)
    dtype = jnp.result_type(*cols)
    if not jnp.issubdtype(dtype, jnp.inexact):
        raise TypeError(f"row_sums: the columns must include a floating-point one, got {dtype}")
    return _row_sums(tuple(jnp.asarray(c, dtype) for c in cols))


@jax.custom_jvp
def _row_sums(cols: tuple) -> tuple:
    zeros = tuple(jnp.zeros((), c.dtype) for c in cols)
    return tuple(jax.lax.reduce(cols, zeros, _add_all, (cols[0].ndim - 1,)))


@_row_sums.defjvp
def _row_sums_jvp(primals, tangents):
    (cols,), (dcols,) = primals, tangents
    return _row_sums(cols), tuple(jnp.sum(d, axis=-1) for d in dcols)


def _reduce(pr: Pairs, n, cols_i, cols_j):
    """Σ over pairs of per-pair columns into per-particle rows, shape (N, q).

    `cols_i` are the contributions to i, `cols_j` those to j (either may be None). For an
    `OrderedSparse` list (1-D indices) both are scattered. For the rows of a `Dense` list
    (`dense_pairs`, `dense_wall_pairs`) the receiver is the index with one column; its sums are
    row sums, and the other side's contributions are dropped, because that pair is also in the
    other particle's row (the pair terms are antisymmetric or symmetric, so that row computes
    them itself). Rows of particles that are not receivers are 0.
    """
    if pr.i.ndim == 1:
        out = None
        for idx, cols in ((pr.si, cols_i), (pr.sj, cols_j)):
            if cols is None:
                continue
            c = jnp.stack(cols, axis=-1)
            out = jnp.zeros((n, c.shape[-1]), c.dtype) if out is None else out
            out = out.at[idx].add(c, mode="drop")
        return out
    receiver_i = pr.i.shape[-1] == 1
    cols = cols_i if receiver_i else cols_j
    shape = pr.w.shape
    sums = jnp.stack(row_sums(tuple(jnp.broadcast_to(c, shape) for c in cols)), axis=-1)
    if receiver_i:
        return jnp.pad(sums, ((0, n - sums.shape[0]), (0, 0)))
    # wall rows (`dense_wall_pairs`), all of them or a selection: sj[:, 0] is the row's index,
    # or padding (dropped) where its first slot is empty, whose sums are 0 anyway
    out = jnp.zeros((n, sums.shape[-1]), sums.dtype)
    return out.at[pr.sj[:, 0]].set(sums, mode="drop")


def pressure(rho, prm: FluidParams):
    """Linear equation of state p = c² (ρ − ρ₀)  [Pa] (spec §1)."""
    return prm.c * prm.c * (rho - prm.rho0)


# --------------------------------------------------------------------------------------------
# the wall (Adami, Hu & Adams 2012; spec §3)
# --------------------------------------------------------------------------------------------


class WallVelocity(NamedTuple):
    wsum: jnp.ndarray  # Σ_f W_wf (wall rows; 0 on fluid rows)
    near: jnp.ndarray  # wall particle with fluid in its support
    vx: jnp.ndarray  # merged velocity: fluid v, or the ghost velocity v_g on wall rows
    vy: jnp.ndarray


def _near(wsum, cfg, dtype, n):
    is_wall = jnp.arange(n) >= cfg.n_fluid
    w0 = kernel_w(cfg.kernel)(jnp.zeros((), dtype), cfg.h)
    return is_wall & (wsum > 1e-6 * w0)


def wall_velocity(wp: Pairs, vx, vy, cfg: SolverConfig) -> WallVelocity:
    """Ghost velocities v_g = 2 v_wall − Σ_f v_f W_wf / Σ_f W_wf with v_wall = 0 (no-slip; the
    tangential component with a Navier slip length or free slip, and the normal one, as the
    `SolverConfig` wall options say).

    Where Σ_f W_wf ≈ 0 (no fluid near), v_g = v_wall, with a double-`where`.
    """
    n = vx.shape[0]
    # wall pairs: i fluid, j wall: sums go to j
    cols = [wp.w, _odd(vx, wp.i, wp.mi) * wp.w, vy[wp.i] * wp.w]
    if cfg.wall_normal_ghost == "unilateral" or cfg.wall_slip_length > 0:
        cols.append(-wp.dy * wp.w)  # (y_w − y_f) W_wf: which side of the wall the fluid is on
    s = _reduce(wp, n, None, cols)
    wsum = s[:, 0]
    near = _near(wsum, cfg, vx.dtype, n)
    den = jnp.where(near, wsum, 1.0)
    is_fluid = jnp.arange(n) < cfg.n_fluid
    gx = -jnp.where(near, s[:, 1] / den, 0.0)
    gy = -jnp.where(near, s[:, 2] / den, 0.0)
    if cfg.wall_slip:
        # free slip: the tangential (x) component is not reflected either [choice; not the
        # paper's no-slip wall, a sensitivity option]
        gx = -gx
    elif cfg.wall_slip_length > 0:
        # Navier slip u_wall = b ∂u/∂n: with the wall plane midway between the wall particle and
        # its fluid's mean position (the assumption behind Adami's v_g = −ṽ), a linear profile
        # through ṽ and v_g gives v_g = ṽ (b − δ)/(b + δ), δ = half that distance; b = 0 is
        # Adami's no-slip ghost, b → ∞ the free slip
        delta = 0.5 * jnp.abs(jnp.where(near, s[:, 3] / den, 0.0))
        b = cfg.wall_slip_length
        gx = gx * (delta - b) / (delta + b)
    if cfg.wall_normal_ghost == "free":
        # walls are horizontal (normal along y): no-slip for the tangential component only, the
        # normal component is not reflected, so the viscous term does not hold a separating
        # fluid on the wall [choice]
        gy = -gy
    elif cfg.wall_normal_ghost == "unilateral":
        # reflected while the fluid approaches the wall (no penetration, viscous resistance to
        # the impact), not reflected while it leaves (no viscous hold on a separating fluid)
        # [choice]; the wall's side is where y_wall − ȳ_fluid points
        yw = jnp.where(near, s[:, 3] / den, 0.0)  # Σ_f (y_w − y_f) W_wf / Σ_f W_wf
        approaching = (-gy) * yw > 0  # ṽ_n towards the wall
        gy = jnp.where(approaching, gy, -gy)
    return WallVelocity(
        wsum=wsum, near=near, vx=jnp.where(is_fluid, vx, gx), vy=jnp.where(is_fluid, vy, gy)
    )


class Merged(NamedTuple):
    """Per-particle fields seen by pass 2: fluid values, or extrapolated wall values."""

    vx: jnp.ndarray
    vy: jnp.ndarray
    rho: jnp.ndarray
    p: jnp.ndarray
    txx: jnp.ndarray
    txy: jnp.ndarray
    tyy: jnp.ndarray


def wall_pressure(
    wp: Pairs, wv: WallVelocity, rho, txx, txy, tyy, prm: FluidParams, cfg: SolverConfig
) -> Merged:
    """Wall pressure, density and polymer stress, merged with the fluid fields.

    p_w = Σ_f [p_f + ρ_f g·(x_w − x_f)] W_wf / Σ_f W_wf (wall at rest, a_w = 0),
    ρ_w = ρ₀ + p_w/c², τ_w = Σ_f τ_f W_wf / Σ_f W_wf (Shepard, spec §3 [choice]) or 0.
    Where no fluid is near, p_w = 0 and τ_w = 0. With `cfg.background_pressure` p_b > 0 the
    merged p (fluid and wall) is p + p_b and ρ_w = ρ₀ + (p_w − p_b)/c² (ρ₀ where no fluid is
    near); `wall_suction=False` clamps the total p_w ≥ 0.
    """
    n = rho.shape[0]
    i = wp.i
    pb = cfg.background_pressure  # 0.0 unless set: adding it then changes no value
    p = pressure(rho, prm) + pb
    ghyd = prm.gx * (-wp.dx) + prm.gy * (-wp.dy)  # g·(x_w − x_f), x_w = x_j, x_f = x_i
    cols = [(p[i] + rho[i] * ghyd) * wp.w]
    if cfg.wall_stress == "shepard":
        cols += [txx[i] * wp.w, _odd(txy, i, wp.mi) * wp.w, tyy[i] * wp.w]
    s = _reduce(wp, n, None, cols)
    den = jnp.where(wv.near, wv.wsum, 1.0)

    def shep(col):
        return jnp.where(wv.near, col / den, 0.0)

    p_w = shep(s[:, 0])
    if not cfg.wall_suction:
        # no tension at the wall: fluid can separate from it (bouncing) [choice]
        p_w = jnp.maximum(p_w, 0.0)
    is_fluid = jnp.arange(n) < cfg.n_fluid
    if cfg.wall_stress == "shepard":
        twxx, twxy, twyy = shep(s[:, 1]), shep(s[:, 2]), shep(s[:, 3])
    else:
        twxx = twxy = twyy = jnp.zeros_like(p_w)
    return Merged(
        vx=wv.vx,
        vy=wv.vy,
        rho=jnp.where(
            is_fluid, rho, prm.rho0 + jnp.where(wv.near, p_w - pb, 0.0) / (prm.c * prm.c)
        ),
        p=jnp.where(is_fluid, p, p_w),
        txx=jnp.where(is_fluid, txx, twxx),
        txy=jnp.where(is_fluid, txy, twxy),
        tyy=jnp.where(is_fluid, tyy, twyy),
    )


# --------------------------------------------------------------------------------------------
# pass 1
# --------------------------------------------------------------------------------------------


class PassOne(NamedTuple):
    drho: jnp.ndarray  # dρ/dt [kg/m³/s] (fluid rows)
    kxx: jnp.ndarray  # k^{αβ} = ∂v^α/∂x^β [1/s]
    kxy: jnp.ndarray
    kyx: jnp.ndarray
    kyy: jnp.ndarray
    rho_star: jnp.ndarray  # Σ_j m_j W_ij incl. self [kg/m³]
    conc: jnp.ndarray  # C_i = Σ_j V_j W_ij incl. self
    gcx: jnp.ndarray  # ∇C_i [1/m]
    gcy: jnp.ndarray
    scx: (
        jnp.ndarray
    )  # shifting gradient Σ_j V_j [1 + R f_ij] ∇_i W_ij [1/m], f_ij = (W_ij/W(Δx))ⁿ or, in the
    # excess form, max(f_ij − 1, 0) (`SolverConfig.shift_anticlump_form`); = ∇C at R = 0
    scy: jnp.ndarray
    lxx: jnp.ndarray  # L_i = Σ_j V_j (x_j − x_i) ⊗ ∇_i W_ij = B_i⁻¹
    lxy: jnp.ndarray
    lyx: jnp.ndarray
    lyy: jnp.ndarray
    min_pair: jnp.ndarray  # min fluid–fluid pair distance [m] (0-d)


def pass_one(
    pr: Pairs, vx, vy, rho, prm: FluidParams, cfg: SolverConfig, *, detection: bool
) -> PassOne:
    """Continuity, velocity gradient and the kernel sums of detection and shifting.

    dρ_i/dt = Σ_j m_j (v_i − v_j)·∇_i W_ij;  k_i = Σ_j V_j (v_j − v_i) ⊗ ∇_i W_ij (spec §2), with
    the ghost velocity for a wall j (spec §3) and V_j = m/ρ_j (V_w = m/ρ₀ for the wall: its
    density is only known after this pass). `vx, vy` are the merged velocities.
    """
    n = vx.shape[0]
    nf = cfg.n_fluid
    is_fluid = jnp.arange(n) < nf
    m = prm.rho0 * cfg.area
    vol = jnp.where(is_fluid, m / rho, cfg.area)  # V_w = Δx² (spec §3)
    i, j, w, gx, gy, dx, dy = pr.i, pr.j, pr.w, pr.gx, pr.gy, pr.dx, pr.dy
    vi, vj = vol[i], vol[j]
    dvx = _odd(vx, i, pr.mi) - _odd(vx, j, pr.mj)
    dvy = vy[i] - vy[j]
    if cfg.wall_continuity == "wall":
        # the wall's own velocity (0) in the continuity equation (Adami et al. 2012)
        cvx = jnp.where(pr.fj, dvx, _odd(vx, i, pr.mi))
        cvy = jnp.where(pr.fj, dvy, vy[i])
        cont = m * (cvx * gx + cvy * gy)
    else:
        cont = m * (dvx * gx + dvy * gy)
    kxx_, kxy_, kyx_, kyy_ = -dvx * gx, -dvx * gy, -dvy * gx, -dvy * gy
    cont_i = cont_j = cont
    if cfg.density_diffusion > 0:
        # Molteni & Colagrossi (2009) δ-SPH diffusion, fluid–fluid pairs only:
        # δ h c Σ_j 2 (ρ_j − ρ_i − Δρ^H_ji) (x_j − x_i)·∇_i W_ij / r² V_j
        # the hydrostatic part ρ₀ g·(x_j − x_i)/c² is not diffused (Fourtakas et al. 2019),
        # otherwise a layer at rest sinks into the wall
        drho_h = -prm.rho0 * (prm.gx * dx + prm.gy * dy) / (prm.c * prm.c)
        dd = cfg.density_diffusion * cfg.h * prm.c * 2.0 * (rho[j] - rho[i] - drho_h) * (-pr.dwr)
        dd = jnp.where(pr.fj, dd / (pr.r * pr.r), 0.0)
        cont_i = cont + dd * vj
        cont_j = cont - dd * vi
    cols_i = [cont_i, vj * kxx_, vj * kxy_, vj * kyx_, vj * kyy_]
    cols_j = [cont_j, vi * kxx_, vi * kxy_, vi * kyx_, vi * kyy_]
    if detection:
        # (x_j − x_i) = −(dx, dy) on the i side; on the j side ∇_j W = −∇_i W and
        # (x_i − x_j) = (dx, dy), which gives the same sign for L.
        cols_i += [
            m * w,
            vj * w,
            vj * gx,
            vj * gy,
            -vj * dx * gx,
            -vj * dx * gy,
            -vj * dy * gx,
            -vj * dy * gy,
        ]
        cols_j += [
            m * w,
            vi * w,
            -vi * gx,
            -vi * gy,
            -vi * dx * gx,
            -vi * dx * gy,
            -vi * dy * gx,
            -vi * dy * gy,
        ]
    anticlump = detection and cfg.shift_anticlump > 0
    if anticlump:
        # Lind et al. (2012) eq. (11): the Monaghan (2000) term R (W_ij/W(Δx))ⁿ added to the
        # concentration gradient of the shift pushes close pairs apart (anti-clumping)
        q = pr.w / kernel_w(cfg.kernel)(jnp.asarray(cfg.dx, pr.w.dtype), cfg.h)
        fn = q * q * q * q if cfg.art_n == 4.0 else q**cfg.art_n  # pow is exp(log): slow
        if cfg.shift_anticlump_form == "excess":
            # only the pairs closer than Δx (f > 1); zero on a regular lattice, at a free
            # surface too (`SolverConfig.shift_anticlump_form`)
            fn = jnp.maximum(fn - 1.0, 0.0)
        fac = cfg.shift_anticlump * fn
        cols_i += [vj * fac * gx, vj * fac * gy]
        cols_j += [-vi * fac * gx, -vi * fac * gy]
    s = _reduce(pr, n, cols_i, cols_j)
    big = jnp.asarray(jnp.finfo(vx.dtype).max, vx.dtype)
    min_pair = jnp.min(jnp.where(pr.valid & pr.fj, pr.r, big))
    if detection:
        w0 = kernel_w(cfg.kernel)(jnp.zeros((), vx.dtype), cfg.h)
        extra = dict(
            rho_star=s[:, 5] + m * w0,
            conc=s[:, 6] + vol * w0,
            gcx=s[:, 7],
            gcy=s[:, 8],
            lxx=s[:, 9],
            lxy=s[:, 10],
            lyx=s[:, 11],
            lyy=s[:, 12],
        )
        extra["scx"] = s[:, 7] + s[:, 13] if anticlump else s[:, 7]
        extra["scy"] = s[:, 8] + s[:, 14] if anticlump else s[:, 8]
    else:
        z = jnp.zeros((n,), vx.dtype)
        extra = dict(rho_star=z, conc=z, gcx=z, gcy=z, scx=z, scy=z, lxx=z, lxy=z, lyx=z, lyy=z)
    return PassOne(
        drho=s[:, 0],
        kxx=s[:, 1],
        kxy=s[:, 2],
        kyx=s[:, 3],
        kyy=s[:, 4],
        min_pair=min_pair,
        **extra,
    )


def _det_min_eig(lxx, lxy, lyx, lyy):
    """det L and the smaller (real part of the) eigenvalue of a 2×2 matrix L, NaN-safe."""
    tr = 0.5 * (lxx + lyy)
    det = lxx * lyy - lxy * lyx
    disc = tr * tr - det
    pos = disc > 0
    return det, tr - jnp.sqrt(jnp.where(pos, disc, 1.0)) * pos


def correct_velocity_gradient(p1: PassOne, min_eig: float = 0.2) -> PassOne:
    """Kernel-gradient-corrected velocity gradient k̃ = k B, B = L⁻¹ (Bonet & Lok 1999).

    Exact for linear velocity fields; restores the gradient in truncated supports (free surface),
    where the uncorrected sum underestimates it. Where L is near-singular (min eigenvalue ≤
    `min_eig`, e.g. isolated particles) the uncorrected k is kept.
    """
    lxx, lxy, lyx, lyy = p1.lxx, p1.lxy, p1.lyx, p1.lyy
    det, lam_min = _det_min_eig(lxx, lxy, lyx, lyy)
    ok = (lam_min > min_eig) & (det > 0)
    d = jnp.where(ok, det, 1.0)
    bxx, bxy, byx, byy = lyy / d, -lxy / d, -lyx / d, lxx / d
    kxx = p1.kxx * bxx + p1.kxy * byx
    kxy = p1.kxx * bxy + p1.kxy * byy
    kyx = p1.kyx * bxx + p1.kyy * byx
    kyy = p1.kyx * bxy + p1.kyy * byy
    return p1._replace(
        kxx=jnp.where(ok, kxx, p1.kxx),
        kxy=jnp.where(ok, kxy, p1.kxy),
        kyx=jnp.where(ok, kyx, p1.kyx),
        kyy=jnp.where(ok, kyy, p1.kyy),
    )


# --------------------------------------------------------------------------------------------
# free-surface normals (between the passes)
# --------------------------------------------------------------------------------------------


class Normals(NamedTuple):
    candidate: jnp.ndarray  # ρ* < threshold ρ₀
    singular: jnp.ndarray  # candidate with min eig(B⁻¹) ≤ 0.2 → surface
    scan: jnp.ndarray  # candidate that needs the scan test
    nx: jnp.ndarray  # unit outward normal (0 where undefined)
    ny: jnp.ndarray


def surface_normals(p1: PassOne, prm: FluidParams, cfg: SolverConfig, n: int) -> Normals:
    """Marrone et al. (2010) normals ν_i = −B_i ∇C_i and the first stages of detection (spec §4)."""
    is_fluid = jnp.arange(n) < cfg.n_fluid
    lxx, lxy, lyx, lyy = p1.lxx, p1.lxy, p1.lyx, p1.lyy
    det, lam_min = _det_min_eig(lxx, lxy, lyx, lyy)
    singular = lam_min <= 0.2
    det_safe = jnp.where(singular, 1.0, det)
    bxx, bxy, byx, byy = lyy / det_safe, -lxy / det_safe, -lyx / det_safe, lxx / det_safe
    nux = -(bxx * p1.gcx + bxy * p1.gcy)
    nuy = -(byx * p1.gcx + byy * p1.gcy)
    # where B is singular the uncorrected −∇C still gives a usable direction
    nux = jnp.where(singular, -p1.gcx, nux)
    nuy = jnp.where(singular, -p1.gcy, nuy)
    nn2 = nux * nux + nuy * nuy
    has_dir = nn2 > 0
    nn = jnp.sqrt(jnp.where(has_dir, nn2, 1.0))
    nx = jnp.where(has_dir, nux / nn, 0.0)
    ny = jnp.where(has_dir, nuy / nn, 0.0)
    candidate = is_fluid & (p1.rho_star < cfg.surface_threshold * prm.rho0)
    tiny = (~singular) & (nn * cfg.h < 0.05)
    scan = candidate & (~singular) & (~tiny) & has_dir
    return Normals(candidate=candidate, singular=candidate & singular, scan=scan, nx=nx, ny=ny)


def artificial_stress_tensor(mg: Merged, prm: FluidParams, cfg: SolverConfig):
    """Monaghan (2000)/Gray et al. (2001) artificial stress R_i (spec §9), shape (N,) ×3.

    σ = −pI + τ is diagonalised, R'_k = −ε σ'_k/ρ² where σ'_k > 0 (tension), else 0.
    """
    sxx = -mg.p + mg.txx
    sxy = mg.txy
    syy = -mg.p + mg.tyy
    half_tr = 0.5 * (sxx + syy)
    dif = 0.5 * (sxx - syy)
    rad2 = dif * dif + sxy * sxy
    has = rad2 > 0
    rad = jnp.sqrt(jnp.where(has, rad2, 1.0)) * has
    s1 = half_tr + rad
    s2 = half_tr - rad
    theta = 0.5 * jnp.arctan2(jnp.where(has, sxy, 0.0), jnp.where(has, dif, 1.0))
    c, s = jnp.cos(theta), jnp.sin(theta)
    rho2 = mg.rho * mg.rho
    r1 = jnp.where(s1 > 0, -cfg.art_eps * s1 / rho2, 0.0)
    r2 = jnp.where(s2 > 0, -cfg.art_eps * s2 / rho2, 0.0)
    rxx = r1 * c * c + r2 * s * s
    ryy = r1 * s * s + r2 * c * c
    rxy = (r1 - r2) * c * s
    return rxx, rxy, ryy


# --------------------------------------------------------------------------------------------
# pass 2
# --------------------------------------------------------------------------------------------


class PassTwo(NamedTuple):
    ax: jnp.ndarray  # dv/dt [m/s²] (including gravity)
    ay: jnp.ndarray
    occupied: jnp.ndarray  # scan test found a neighbour in the normal's sector
    band: jnp.ndarray  # a previous-step surface particle is within 2h
    grho_x: jnp.ndarray  # ∇ρ (Taylor correction)
    grho_y: jnp.ndarray
    gt: tuple  # ∇τ: (dtxx/dx, dtxx/dy, dtxy/dx, dtxy/dy, dtyy/dx, dtyy/dy)


def pass_two(
    pr: Pairs,
    mg: Merged,
    nrm: Normals | None,
    surface_prev,
    mu,
    prm: FluidParams,
    cfg: SolverConfig,
    *,
    need_gradients: bool,
) -> PassTwo:
    """The momentum equation (spec §2) and the surface scan test.

    dv_i/dt = Σ_j m_j (σ_i/ρ_i² + σ_j/ρ_j²)·∇_i W_ij
              + Σ_j m_j (μ_i+μ_j)/(ρ_iρ_j) (x_ij·∇_i W_ij)/(r_ij² + η²) v_ij + g,
    σ = −pI + τ_p; the second sum is Morris et al. (1997)'s Laplacian solvent viscosity with μ the
    viscosity of that term [Pa·s] (η_s, plus η_p in the exact Newtonian limit λ₁ = 0), and
    η² = `cfg.viscous_eta2` h² (Morris's 0.01 h² by default; it biases the viscosity, see config).
    """
    n = mg.rho.shape[0]
    i, j = pr.i, pr.j
    m = prm.rho0 * cfg.area
    is_fluid = jnp.arange(n) < cfg.n_fluid
    vol = jnp.where(is_fluid, m / mg.rho, cfg.area)  # V_w = Δx² (spec §3), as in pass 1
    gx, gy = pr.gx, pr.gy
    dvx = _odd(mg.vx, i, pr.mi) - _odd(mg.vx, j, pr.mj)  # v_i − v_j (ghost v for a wall j)
    dvy = mg.vy[i] - mg.vy[j]
    vi, vj = vol[i], vol[j]
    rho2 = mg.rho * mg.rho
    sxx = (-mg.p + mg.txx) / rho2
    sxy = mg.txy / rho2
    syy = (-mg.p + mg.tyy) / rho2
    per_particle = [sxx, sxy, syy]
    if cfg.artificial_stress:
        per_particle += list(artificial_stress_tensor(mg, prm, cfg))
    if nrm is not None:
        per_particle += [nrm.nx, nrm.ny]
    # Materialise the per-particle arrays before the per-pair gathers: otherwise XLA fuses their
    # (transcendental) producers into the pair loops and recomputes them twice per pair.
    per_particle = jax.lax.optimization_barrier(per_particle)
    sxx, sxy, syy = per_particle[:3]
    axx = sxx[i] + sxx[j]
    axy = _odd(sxy, i, pr.mi) + _odd(sxy, j, pr.mj)
    ayy = syy[i] + syy[j]
    if cfg.artificial_stress:
        rxx, rxy, ryy = per_particle[3:6]
        wdx = kernel_w(cfg.kernel)(jnp.asarray(cfg.dx, pr.w.dtype), cfg.h)
        q = pr.w / wdx
        fn = q * q * q * q if cfg.art_n == 4.0 else q**cfg.art_n
        axx = axx + fn * (rxx[i] + rxx[j])
        axy = axy + fn * (_odd(rxy, i, pr.mi) + _odd(rxy, j, pr.mj))
        ayy = ayy + fn * (ryy[i] + ryy[j])
    fx = axx * gx + axy * gy
    fy = axy * gx + ayy * gy
    if not cfg.wall_adhesion:
        # a wall can push but not pull: the normal (y) part of the stress force of a wall
        # particle on a fluid particle is kept only where it points away from the wall [choice]
        sgn = jnp.where(pr.dy >= 0, 1.0, -1.0)  # wall below i: +1, wall above i: -1
        fy = jnp.where((~pr.fj) & (fy * sgn < 0), 0.0, fy)
    eta2 = cfg.viscous_eta2 * cfg.h * cfg.h
    visc = (2.0 * mu) * pr.dwr / (mg.rho[i] * mg.rho[j] * (pr.r * pr.r + eta2))
    if cfg.artificial_viscosity > 0:
        # Monaghan (1992) artificial viscosity for approaching pairs:
        # −Σ_j m_j Π_ij ∇_i W_ij, Π_ij = −α c h (v_ij·x_ij) / (ρ̄_ij (r² + 0.01h²)) when v_ij·x_ij < 0
        vdotx = dvx * pr.dx + dvy * pr.dy
        rho_bar = 0.5 * (mg.rho[i] + mg.rho[j])
        pi_ij = jnp.where(
            vdotx < 0,
            -cfg.artificial_viscosity
            * prm.c
            * cfg.h
            * vdotx
            / (rho_bar * (pr.r * pr.r + 0.01 * cfg.h * cfg.h)),
            0.0,
        )
        fx = fx - pi_ij * gx
        fy = fy - pi_ij * gy
    if cfg.pair_repulsion > 0:
        # a soft-sphere repulsion ε c²/Δx (1 − r/r₀)² along x_i − x_j between fluid pairs closer
        # than r₀ (`SolverConfig.pair_repulsion`). Not through ∇W: the cubic spline's W'(r) → 0
        # as r → 0, so a pressure-like pair term fades as the pair closes (the pairing
        # instability); this one grows. Zero on a regular lattice and its free surface. A
        # valid pair has r > 0 (`pair_geometry`), so 1/r is finite.
        r0 = cfg.pair_repulsion_radius * cfg.dx
        close = pr.valid & pr.fj & (pr.r < r0)
        inv_r = jnp.where(close, 1.0 / jnp.where(close, pr.r, 1.0), 0.0)  # 0 beyond r₀
        mag = (cfg.pair_repulsion / (cfg.dx * m)) * prm.c * prm.c * jnp.square(1.0 - pr.r / r0)
        mag = mag * inv_r
        fx = fx + mag * pr.dx
        fy = fy + mag * pr.dy
    fx = m * (fx + visc * dvx)
    fy = m * (fy + visc * dvy)
    cols_i = [fx, fy]
    cols_j = [-fx, -fy]
    if nrm is not None:
        # Marrone et al. (2010) scan test, T = x + h n; x_j − x_i = −d, x_i − x_j = d
        h = cfg.h
        rt2h = jnp.sqrt(2.0) * h

        def occupied(ddx, ddy, nx, ny, scan):
            tx = ddx - h * nx  # (x_other − T)
            ty = ddy - h * ny
            far = pr.r >= rt2h
            dist2 = tx * tx + ty * ty
            near_ok = jnp.abs(nx * tx + ny * ty) + jnp.abs(-ny * tx + nx * ty) < h
            hit = jnp.where(far, dist2 < h * h, near_ok)
            return (hit & scan & pr.valid).astype(pr.w.dtype)

        nx, ny = per_particle[-2:]
        occ_i = occupied(-pr.dx, -pr.dy, _odd(nx, i, pr.mi), ny[i], nrm.scan[i])
        occ_j = occupied(pr.dx, pr.dy, _odd(nx, j, pr.mj), ny[j], nrm.scan[j])
        vv = pr.valid.astype(pr.w.dtype)
        cols_i += [occ_i, surface_prev[j] * vv]
        cols_j += [occ_j, surface_prev[i] * vv]
    if need_gradients:
        for a, odd in ((mg.rho, False), (mg.txx, False), (mg.txy, True), (mg.tyy, False)):
            d = _odd(a, j, pr.mj if odd else None) - _odd(a, i, pr.mi if odd else None)
            cols_i += [vj * d * gx, vj * d * gy]
            cols_j += [vi * d * gx, vi * d * gy]
    s = _reduce(pr, n, cols_i, cols_j)
    c = 2
    if nrm is not None:
        occ = s[:, 2] > 0
        band = s[:, 3] > 0
        c = 4
    else:
        occ = band = jnp.zeros((n,), bool)
    if need_gradients:
        grx, gry = s[:, c], s[:, c + 1]
        gt = tuple(s[:, c + 2 + q] for q in range(6))
    else:
        grx = gry = jnp.zeros((n,), s.dtype)
        gt = (grx,) * 6
    return PassTwo(
        ax=s[:, 0] + prm.gx,
        ay=s[:, 1] + prm.gy,
        occupied=occ,
        band=band,
        grho_x=grx,
        grho_y=gry,
        gt=gt,
    )


# --------------------------------------------------------------------------------------------
# Oldroyd-B constitutive update
# --------------------------------------------------------------------------------------------


def newtonian_limit(prm: FluidParams):
    """True where λ₁ = 0: the polymer viscosity then joins the Laplacian viscous term."""
    return prm.lam <= 0


def laplacian_viscosity(prm: FluidParams):
    """Viscosity of the Morris (1997) term: η_s, or η₀ in the exact Newtonian limit λ₁ = 0."""
    return jnp.where(newtonian_limit(prm), prm.eta0, prm.eta_s)


def oldroyd_b_update(txx, txy, tyy, kxx, kxy, kyx, kyy, dt, prm: FluidParams, conv=None):
    """Exponential-Euler step of the upper-convected Oldroyd-B law (spec §2 [choice]).

    τⁿ⁺¹ = e^{−Δt/λ₁} τⁿ − expm1(−Δt/λ₁) [η_p (k + kᵀ) + λ₁ (k τ̄ + τ̄ kᵀ)],
    exact for the relaxation; τ̄ = τⁿ (first order), or `conv` = (τ̄_xx, τ̄_xy, τ̄_yy), a
    midpoint estimate, which makes the step second order for k frozen at the step's midpoint
    (`integrator.constitutive_step`). At λ₁ = 0 the polymer stress is 0 and its viscosity acts
    through the Laplacian term (`laplacian_viscosity`), so a Wi = 0 run is a Newtonian η₀ run;
    1/λ₁ is never evaluated unguarded.
    """
    newt = newtonian_limit(prm)
    lam = jnp.where(newt, 1.0, prm.lam)
    decay = jnp.exp(-dt / lam)
    frac = -jnp.expm1(-dt / lam)
    cxx, cxy, cyy = (txx, txy, tyy) if conv is None else conv
    # k τ̄
    ktxx = kxx * cxx + kxy * cxy
    ktxy = kxx * cxy + kxy * cyy
    ktyx = kyx * cxx + kyy * cxy
    ktyy = kyx * cxy + kyy * cyy
    eta_p = prm.eta_p
    src_xx = eta_p * 2.0 * kxx + lam * 2.0 * ktxx
    src_xy = eta_p * (kxy + kyx) + lam * (ktxy + ktyx)
    src_yy = eta_p * 2.0 * kyy + lam * 2.0 * ktyy
    nxx = decay * txx + frac * src_xx
    nxy = decay * txy + frac * src_xy
    nyy = decay * tyy + frac * src_yy
    zero = jnp.zeros_like(txx)
    return (
        jnp.where(newt, zero, nxx),
        jnp.where(newt, zero, nxy),
        jnp.where(newt, zero, nyy),
    )


def _sym_eig(axx, axy, ayy):
    """Eigen-decomposition of symmetric 2×2 matrices: (l1, l2, cos θ, sin θ), l1 ≥ l2, with the
    eigenvector of l1 at angle θ (NaN-safe where the matrix is a multiple of I: θ = 0)."""
    half = 0.5 * (axx + ayy)
    dif = 0.5 * (axx - ayy)
    rad2 = dif * dif + axy * axy
    has = rad2 > 0
    rad = jnp.sqrt(jnp.where(has, rad2, 1.0)) * has
    th = 0.5 * jnp.arctan2(jnp.where(has, axy, 0.0), jnp.where(has, dif, 1.0))
    return half + rad, half - rad, jnp.cos(th), jnp.sin(th)


def _sym_fn(l1, l2, c, s):
    """R diag(l1, l2) Rᵀ as (xx, xy, yy), R = [[c, −s], [s, c]]."""
    return l1 * c * c + l2 * s * s, (l1 - l2) * c * s, l1 * s * s + l2 * c * c


def _log_rate(txx, txy, tyy, kxx, kxy, kyx, kyy, lam, ep):
    """Ψ = log A and dΨ/dt in the lab frame, (Ψ_xx, Ψ_xy, Ψ_yy, Ψ̇_xx, Ψ̇_xy, Ψ̇_yy), for the
    stress τ and velocity gradient k (`oldroyd_b_update_log`)."""
    c0 = lam / ep
    l1, l2, c, s = _sym_eig(1.0 + c0 * txx, c0 * txy, 1.0 + c0 * tyy)
    tiny = jnp.finfo(txx.dtype).tiny
    l1 = jnp.maximum(l1, tiny)
    l2 = jnp.maximum(l2, tiny)
    # M̃ = Rᵀ k R
    m11 = c * (kxx * c + kxy * s) + s * (kyx * c + kyy * s)
    m12 = c * (-kxx * s + kxy * c) + s * (-kyx * s + kyy * c)
    m21 = -s * (kxx * c + kxy * s) + c * (kyx * c + kyy * s)
    m22 = -s * (-kxx * s + kxy * c) + c * (-kyx * s + kyy * c)
    p1, p2 = jnp.log(l1), jnp.log(l2)
    # in the eigenbasis Ψ̃ = diag(p1, p2) and (ΩΨ − ΨΩ)̃ has off-diagonal ω (p2 − p1)
    # = (a₂M̃₁₂ + a₁M̃₂₁)(p2 − p1)/(a₂ − a₁); (p2 − p1)/(a₂ − a₁) → 1/a as a₂ → a₁, where the
    # term becomes M̃₁₂ + M̃₂₁ (at A = I: dΨ/dt = k + kᵀ)
    gap = l2 - l1
    distinct = jnp.abs(gap) > 1e-8 * (l1 + l2)
    ratio = jnp.where(distinct, (p2 - p1) / jnp.where(distinct, gap, 1.0), 2.0 / (l1 + l2))
    r11 = 2.0 * m11 + (jnp.exp(-p1) - 1.0) / lam
    r22 = 2.0 * m22 + (jnp.exp(-p2) - 1.0) / lam
    r12 = (l2 * m12 + l1 * m21) * ratio
    # back to the lab frame
    dxx, dxy, dyy = _sym_fn(r11, r22, c, s)
    dxy = dxy + r12 * (c * c - s * s)
    dxx = dxx - 2.0 * r12 * c * s
    dyy = dyy + 2.0 * r12 * c * s
    pxx, pxy, pyy = _sym_fn(p1, p2, c, s)
    return pxx, pxy, pyy, dxx, dxy, dyy


def oldroyd_b_update_log(txx, txy, tyy, kxx, kxy, kyx, kyy, dt, prm: FluidParams, conv=None):
    """Log-conformation step of Oldroyd-B (Fattal & Kupferman 2004, 2005): positive-definite
    by construction [choice for high Wi, physics-spec §9].

    With A = I + (λ₁/η_p) τ = R diag(a₁, a₂) Rᵀ, Ψ = log A, M̃ = Rᵀ k R, B = R diag(M̃₁₁, M̃₂₂) Rᵀ,
    ω = (a₂ M̃₁₂ + a₁ M̃₂₁)/(a₂ − a₁), Ω = R [[0, ω], [−ω, 0]] Rᵀ (its limit taken at a₁ = a₂):
    Ψⁿ⁺¹ = Ψⁿ + Δt [Ω Ψ − Ψ Ω + 2B + (e^{−Ψ} − I)/λ₁] with the bracket at τⁿ (explicit Euler) or
    at `conv` = (τ̄_xx, τ̄_xy, τ̄_yy), a midpoint estimate (explicit midpoint rule, second order;
    `integrator.constitutive_step`); A = exp Ψ and τ = (η_p/λ₁)(A − I). Exact Newtonian limit as
    in `oldroyd_b_update`: τ = 0 where λ₁ = 0; and τ = 0 where η_p = 0 (β = 1), where A is
    undefined.
    """
    newt = newtonian_limit(prm) | (prm.eta_p <= 0)
    lam = jnp.where(newt, 1.0, prm.lam)
    ep = jnp.where(newt, 1.0, prm.eta_p)
    k = (kxx, kxy, kyx, kyy)
    pxx, pxy, pyy, dxx, dxy, dyy = _log_rate(txx, txy, tyy, *k, lam, ep)
    if conv is not None:
        dxx, dxy, dyy = _log_rate(*conv, *k, lam, ep)[3:]
    pxx, pxy, pyy = pxx + dt * dxx, pxy + dt * dxy, pyy + dt * dyy
    q1, q2, cc, ss = _sym_eig(pxx, pxy, pyy)
    axx, axy, ayy = _sym_fn(jnp.exp(q1), jnp.exp(q2), cc, ss)
    g = ep / lam
    zero = jnp.zeros_like(txx)
    return (
        jnp.where(newt, zero, g * (axx - 1.0)),
        jnp.where(newt, zero, g * axy),
        jnp.where(newt, zero, g * (ayy - 1.0)),
    )


def conformation_det(txx, txy, tyy, prm: FluidParams):
    """det A and min eig A of the conformation A = I + (λ₁/η_p) τ_p (1 where A is undefined)."""
    ok = (prm.eta_p > 0) & (prm.lam > 0)
    c = jnp.where(ok, prm.lam / jnp.where(ok, prm.eta_p, 1.0), 0.0)
    axx = 1.0 + c * txx
    ayy = 1.0 + c * tyy
    axy = c * txy
    det = axx * ayy - axy * axy
    half = 0.5 * (axx + ayy)
    dif = 0.5 * (axx - ayy)
    rad2 = dif * dif + axy * axy
    has = rad2 > 0
    rad = jnp.sqrt(jnp.where(has, rad2, 1.0)) * has
    return det, half - rad


def elastic_energy_density(txx, txy, tyy, prm: FluidParams):
    """(η_p / 2λ₁)(tr A − 2 − ln det A) [J/m³] (spec §6), 0 where A is undefined."""
    ok = (prm.eta_p > 0) & (prm.lam > 0)
    det, _ = conformation_det(txx, txy, tyy, prm)
    c = jnp.where(ok, prm.lam / jnp.where(ok, prm.eta_p, 1.0), 0.0)
    tr = 2.0 + c * (txx + tyy)
    good = ok & (det > 0)
    val = (tr - 2.0 - jnp.log(jnp.where(good, det, 1.0))) * jnp.where(
        ok, prm.eta_p / (2.0 * jnp.where(ok, prm.lam, 1.0)), 0.0
    )
    return jnp.where(good, val, 0.0)


__all__ = [
    "Pairs",
    "pair_geometry",
    "dense_pairs",
    "dense_wall_pairs",
    "reached_wall_rows",
    "wall_rows_fit",
    "pass_one",
    "wall_window",
    "wall_velocity",
    "wall_pressure",
    "surface_normals",
    "pass_two",
    "oldroyd_b_update",
    "oldroyd_b_update_log",
    "laplacian_viscosity",
    "conformation_det",
    "elastic_energy_density",
    "pressure",
]
