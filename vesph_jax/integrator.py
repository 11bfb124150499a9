"""Time integration: the kick-drift-kick step, save intervals, chunked rollouts.

The step (a leap-frog of the kick-drift-kick family with one rate evaluation, two pair passes,
per step; `SolverConfig.time_scheme`, spec §5 [choice]):

1. kick   v^{n+½} = vⁿ + ½Δt aⁿ                       (aⁿ stored from the previous evaluation)
2. drift  x^{n+1} = xⁿ + Δt v^{n+½}                    (fluid only; periodic wrap)
3. pass 1: dρ/dt and the velocity gradient k; then ρ^{n+1} = ρⁿ + Δt dρ/dt and
   τ^{n+1} from τⁿ and k (`constitutive_step`): the continuity and constitutive laws are
   advanced here, as positions, with rates at
   - "midpoint" (default): (x^{n+½}, v^{n+½}, ρ^{n+½}), x^{n+½} = x^{n+1} − ½Δt v^{n+½} and
     ρ^{n+½} = ρⁿ + ½Δt (dρ/dt)^{n−½} (the stored rate of the previous step), and a midpoint
     constitutive step (τ at n+½ from a half step, then the full step with the convective terms
     there);
   - "end": (x^{n+1}, v^{n+½}, ρⁿ), and the convective terms at τⁿ;
4. pass 2 at (x^{n+1}, ρ^{n+1}, τ^{n+1}): a^{n+1}, with the viscous term's velocities at the
   predicted ṽ^{n+1} = v^{n+½} + ½Δt aⁿ ("midpoint") or at v^{n+½} ("end");
5. kick   v^{n+1} = v^{n+½} + ½Δt a^{n+1}
6. particle shifting δr with Taylor correction of v, ρ, τ (spec §4), using ∇C and normals of this
   step's pass 1 and surface flags of this step's pass 2; the near-surface band uses the previous
   step's surface flags (lagged by one step, [choice]).

With "midpoint" the shift's ∇C, the detection sums and the normals come from pass 1 at x^{n+½}
(half a step behind the positions they shift, [choice]); the Monaghan artificial viscosity and the
wall's ghost velocities of pass 2 also use ṽ^{n+1}.

"midpoint" is second order in time and "end" first order: each rate that "end" takes half a step
off (the deformation rates at x^{n+1}, the volumes and density diffusion at ρⁿ, the viscous force
at v^{n+½}) costs one order. Measured on the drop impact with shifting off
(`benchmarks/time_order.py`, `tests/test_time_scheme.py`): observed orders 1.5–2.6 per halving
(2.00–2.09 for v and ρ) against 0.9–1.25, and at the automatic Δt the midpoint error is 22× (ρ)
to 380× (x) smaller, for a 10 % dearer step (pass 1 and wall pass a have their own pair
geometry; benchmarks/results/README.md, "Session 9"). The shift itself is a first-order
splitting whose surface flags and cap switch discontinuously, so with shifting on the
difference between two Δt is not smooth in Δt.

Failures are detected every step and carried out as bits of an error code with the step at which
they first occurred: non-finite values, det A ≤ 0, neighbour-list overflow, a particle leaving the
box. `simulate` checks after every chunk, reallocates and redoes the chunk on overflow, and raises
`SimulationError` naming the cause, the step and the time otherwise.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import equations as eq
from .config import SolverConfig
from .neighbours import (
    did_overflow,
    force_rebuild,
    list_arrays,
    list_positions,
    list_template,
    moved2,
    neighbour_fns,
    with_arrays,
)
from .parameters import FluidParams
from .state import ParticleState
from .symmetry import check_half_state

ERR_NONFINITE = 1
ERR_CONFORMATION = 2
ERR_OVERFLOW = 4
ERR_LEFT_BOX = 8
ERR_WALL_WINDOW = 16
ERR_STEP_LENGTH = 32
WARN_SPEED = 1
WARN_MACH = 2

ERROR_NAMES = {
    ERR_NONFINITE: "non-finite values (NaN or inf) in the particle state",
    ERR_CONFORMATION: "loss of positive-definiteness of the conformation tensor (det A <= 0)",
    ERR_OVERFLOW: "neighbour-list overflow (pairs would be dropped)",
    ERR_LEFT_BOX: "a particle left the neighbour-search box",
    ERR_WALL_WINDOW: "more fluid-wall pairs than the static wall-pair window (sparse lists) or "
    "wall-row slots (dense lists) hold (raise SolverConfig.wall_pairs_per_particle)",
    ERR_STEP_LENGTH: "a particle moved more than skin·Δx in one step (Δt·|v| > skin·Δx): the "
    "midpoint and end positions of the step could hold pairs the neighbour list lacks "
    "(lower Δt or raise SolverConfig.skin)",
}


def warning_texts(
    warn: int,
    vmax: float,
    v_bound: float,
    c: float,
    *,
    dt: float | None = None,
    h: float | None = None,
) -> list[str]:
    """The run's warnings from its sticky warning bits, max speed [m/s], bound and sound speed
    [m/s]; with the step `dt` [s] and smoothing length `h` [m] the speed warning also gives the
    acoustic Courant number Δt (c + |v|max)/h the run reached (the automatic Δt keeps it at or
    below 0.25 at the bound: exactly 0.25 where the acoustic limit is the active one,
    `timestep.stability_limits`)."""
    out = []
    if warn & WARN_SPEED:
        text = (
            f"speed exceeded the a-priori bound {v_bound:.4g} m/s used for the time step "
            f"(max {vmax:.4g} m/s)"
        )
        if dt is not None and h is not None:
            text += (
                f"; the acoustic Courant number dt (c + |v|max) / h reached "
                f"{dt * (c + vmax) / h:.3f} (the automatic dt keeps it at or below 0.25 at the bound)"
            )
        out.append(text)
    if warn & WARN_MACH:
        out.append(f"Mach number above 0.1 (max {vmax / c:.3f})")
    return out


class SimulationError(RuntimeError):
    """A detected failure of a run: `cause`, `step` and `time` name what, when and where."""

    def __init__(self, code: int, step: int, t: float, extra: str = ""):
        causes = [name for bit, name in ERROR_NAMES.items() if code & bit]
        self.code = int(code)
        self.step = int(step)
        self.time = float(t)
        self.cause = "; ".join(causes)
        msg = f"simulation failed at step {self.step} (t = {self.time:.6g} s): {self.cause}"
        super().__init__(msg + (f" {extra}" if extra else ""))


class Monitor(NamedTuple):
    """Per save interval: extremes over its steps, plus the sticky error state."""

    vmax: jnp.ndarray  # max fluid speed [m/s]
    drho: jnp.ndarray  # max |ρ/ρ₀ − 1|
    min_pair: jnp.ndarray  # min fluid–fluid pair distance [m]
    min_det: jnp.ndarray  # min det A
    min_eig: jnp.ndarray  # min eigenvalue of A
    n_rebuild: jnp.ndarray  # neighbour rebuilds in the interval
    err: jnp.ndarray  # error bits (sticky)
    err_step: jnp.ndarray  # step of the first error (−1: none)
    warn: jnp.ndarray  # warning bits (sticky)


def _fresh_monitor(dtype, err, err_step, warn) -> Monitor:
    big = jnp.asarray(jnp.finfo(dtype).max, dtype)
    return Monitor(
        vmax=jnp.zeros((), dtype),
        drho=jnp.zeros((), dtype),
        min_pair=big,
        min_det=big,
        min_eig=big,
        n_rebuild=jnp.zeros((), jnp.int32),
        err=err,
        err_step=err_step,
        warn=warn,
    )


def initial_monitor(dtype) -> Monitor:
    """A monitor with no step seen yet (extremes at their neutral values, no error bits)."""
    return _fresh_monitor(
        dtype, jnp.zeros((), jnp.int32), jnp.full((), -1, jnp.int32), jnp.zeros((), jnp.int32)
    )


class Rates(NamedTuple):
    """The pair-pass outputs of one evaluation: pass one (density, velocity gradient,
    detection sums), the merged wall/fluid rates, and the surface normals (None without
    free-surface detection)."""

    p1: eq.PassOne
    mg: eq.Merged
    nrm: eq.Normals | None
    p2: eq.PassTwo
    surface: jnp.ndarray
    pairs: eq.Pairs
    rho: jnp.ndarray  # ρ^{n+1}
    tau: tuple  # τ^{n+1}
    window_ok: jnp.ndarray  # the fluid–wall pairs fitted their window
    step_ok: jnp.ndarray  # Δt·max|v^{n+½}| ≤ skin·Δx (`update_positions`; always True for "end")


def midpoint_positions(st: ParticleState, cfg: SolverConfig, dt):
    """x^{n+½} = x^{n+1} − ½Δt v^{n+½} of a drifted state (fluid only; walls do not move)."""
    fluid = jnp.arange(st.n) < cfg.n_fluid
    hdt = 0.5 * dt
    return (
        jnp.where(fluid, st.x - hdt * st.vx, st.x),
        jnp.where(fluid, st.y - hdt * st.vy, st.y),
    )


def _pairs(x, y, idx, cfg: SolverConfig, n: int):
    """OrderedSparse list: the pairs and its fluid–wall window at positions (x, y): (pairs, wall
    pairs, ok)."""
    pr = eq.pair_geometry(x, y, idx, cfg)
    win, ok = eq.wall_window(idx, cfg, n, cfg.wall_pair_capacity)
    return pr, eq.pair_geometry(x, y, win, cfg), ok


def wall_branch(idx, cfg: SolverConfig, n: int):
    """Which wall-row window a step with the dense list `idx` reads (`SolverConfig.wall_row_window`):
    0 for the smallest of `cfg.wall_row_sizes` that holds every wall row with a fluid
    neighbour, …, len(sizes) for every row. An int32 scalar; None when there are no windows."""
    sizes = cfg.wall_row_sizes
    if not sizes:
        return None
    return _window_of(eq.reached_wall_rows(idx, cfg, n, sizes[-1])[1], sizes)


def _window_of(count, sizes):
    # the number of window sizes that `count` reached rows exceed
    return sum((count > m).astype(jnp.int32) for m in sizes)


def constitutive_step(st: ParticleState, k, prm: FluidParams, cfg: SolverConfig, dt):
    """τ^{n+1} from τⁿ with the velocity gradient k = (k_xx, k_xy, k_yx, k_yy) of pass 1.

    `time_scheme="end"`: one exponential-Euler (or log-conformation Euler) step, the convective
    terms at τⁿ. `"midpoint"`: a half step gives τ^{n+½}, and the full step takes the convective
    terms (log: the whole rate) there, which with k at the step's midpoint is second order
    (explicit midpoint rule; pointwise, no extra pair pass).
    """
    update = eq.oldroyd_b_update_log if cfg.constitutive == "log" else eq.oldroyd_b_update
    tau = (st.txx, st.txy, st.tyy)
    if cfg.time_scheme == "midpoint":
        half = update(*tau, *k, 0.5 * dt, prm)
        return update(*tau, *k, dt, prm, conv=half)
    return update(*tau, *k, dt, prm)


def evaluate(st: ParticleState, idx, prm: FluidParams, cfg: SolverConfig, dt, branch=None) -> Rates:
    """Rates of a drifted state (positions x^{n+1}, velocities v^{n+½}, ρⁿ, τⁿ); ρ and τ are
    advanced by `dt` before the force is evaluated (see `equations` for the passes).

    `cfg.time_scheme` says where pass 1 (continuity, velocity gradient) is evaluated: "end" at
    (x^{n+1}, v^{n+½}), and pass 2 (the force) at (x^{n+1}, v^{n+½}): first order for the
    deformation-dependent rates and the viscous force. "midpoint" evaluates pass 1 at the
    midpoint (x^{n+½}, v^{n+½}) and pass 2 at (x^{n+1}, ṽ^{n+1}) with the predicted velocity
    ṽ^{n+1} = v^{n+½} + ½Δt aⁿ in its viscous term: second order (module docstring). The
    detection sums (ρ*, C, ∇C, B) come from pass 1 in both; the minimum pair distance is taken
    at x^{n+1}.

    `branch`: which wall-row window the wall passes read (`wall_branch`, an int32 scalar);
    None computes it from `idx`. A batch passes one for all its members, so that under `vmap`
    the window stays a switch instead of a select of every window.
    """
    n = st.x.shape[0]
    fluid = jnp.arange(n) < cfg.n_fluid
    mid = cfg.time_scheme == "midpoint"
    xm, ym = midpoint_positions(st, cfg, dt) if mid else (st.x, st.y)
    if cfg.neighbour_format == "dense":
        pr = eq.dense_pairs(st.x, st.y, idx, cfg)
        pr1 = eq.dense_pairs(xm, ym, idx, cfg) if mid else pr
        ok = eq.wall_rows_fit(idx, cfg, n)
        sizes = cfg.wall_row_sizes
        row_sets: list = [None]
        if sizes:
            # the wall passes read only the wall rows with a fluid neighbour, in the smallest
            # static window that holds them (`SolverConfig.wall_row_window`)
            sel, count = eq.reached_wall_rows(idx, cfg, n, sizes[-1])
            row_sets = [sel[:m] for m in sizes] + [None]
            if branch is None:
                branch = _window_of(count, sizes)

        def wall_pairs(at, rows):
            x, y = (xm, ym) if at == "mid" else (st.x, st.y)
            return eq.dense_wall_pairs(x, y, idx, cfg, rows)[0]
    else:
        pr, wp, ok = _pairs(st.x, st.y, idx, cfg, n)
        if mid:
            pr1, wp1, ok1 = _pairs(xm, ym, idx, cfg, n)
            ok = ok & ok1
        else:
            pr1, wp1 = pr, wp
        row_sets = [None]

        def wall_pairs(at, rows):
            return wp1 if at == "mid" else wp

    def on_wall_rows(fn, *args):
        # `fn(rows, *args)` on the window `branch` picks (a switch, so only that one is
        # computed; `branch` is the same for every member of a batch), or on every row
        if len(row_sets) == 1:
            return fn(None, *args)
        return jax.lax.switch(branch, [functools.partial(fn, r) for r in row_sets], *args)

    def ghost_velocity(rows, vx, vy):
        return eq.wall_velocity(wall_pairs("mid", rows), vx, vy, cfg)

    wv1 = on_wall_rows(ghost_velocity, st.vx, st.vy)
    detection = cfg.free_surface or cfg.shifting or cfg.gradient_correction
    # the midpoint density ρⁿ + ½Δt (dρ/dt)^{n−½} in the volumes and the δ-term of pass 1:
    # with ρⁿ there, the step stays first order (benchmarks/results/README.md, "Session 9")
    rho1 = jnp.where(fluid, st.rho + 0.5 * dt * st.drho, st.rho) if mid else st.rho
    p1 = eq.pass_one(pr1, wv1.vx, wv1.vy, rho1, prm, cfg, detection=detection)
    if mid:
        big = jnp.asarray(jnp.finfo(st.x.dtype).max, st.x.dtype)
        p1 = p1._replace(min_pair=jnp.min(jnp.where(pr.valid & pr.fj, pr.r, big)))
    if cfg.gradient_correction:
        p1 = eq.correct_velocity_gradient(p1)
    rho = jnp.where(fluid, st.rho + dt * p1.drho, prm.rho0)
    k = (p1.kxx, p1.kxy, p1.kyx, p1.kyy)
    txx, txy, tyy = constitutive_step(st, k, prm, cfg, dt)
    zero = jnp.zeros_like(txx)
    txx, txy, tyy = (jnp.where(fluid, a, zero) for a in (txx, txy, tyy))
    if mid:
        hdt = 0.5 * dt
        vx2 = jnp.where(fluid, st.vx + hdt * st.ax, 0.0)
        vy2 = jnp.where(fluid, st.vy + hdt * st.ay, 0.0)
    else:
        vx2, vy2 = st.vx, st.vy

    def wall_fields(rows, vx2, vy2, rho, txx, txy, tyy):
        wp = wall_pairs("end", rows)
        # "midpoint": ghost velocities again at x^{n+1} from the predicted v^{n+1}
        wv = eq.wall_velocity(wp, vx2, vy2, cfg) if mid else wv1
        return eq.wall_pressure(wp, wv, rho, txx, txy, tyy, prm, cfg)

    mg = on_wall_rows(wall_fields, vx2, vy2, rho, txx, txy, tyy)
    nrm = eq.surface_normals(p1, prm, cfg, n) if cfg.free_surface else None
    mu = eq.laplacian_viscosity(prm)
    p2 = eq.pass_two(pr, mg, nrm, st.surface, mu, prm, cfg, need_gradients=cfg.shifting)
    if nrm is not None:
        surface = nrm.candidate & (nrm.singular | (nrm.scan & ~p2.occupied))
    else:
        surface = jnp.zeros((n,), bool)
    if mid:
        # `update_positions`: the list holds every pair at both positions of the step only if
        # ½Δt(|v_i| + |v_j|) ≤ skin·Δx
        vmax2 = jnp.max(jnp.where(fluid, st.vx * st.vx + st.vy * st.vy, 0.0))
        reach = cfg.skin * cfg.dx
        step_ok = jax.lax.stop_gradient(dt * dt * vmax2 <= reach * reach)
    else:
        step_ok = jnp.ones((), bool)
    return Rates(p1, mg, nrm, p2, surface, pr, rho, (txx, txy, tyy), ok, step_ok)


def _safe_norm(ax, ay):
    s2 = ax * ax + ay * ay
    pos = s2 > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s2, 1.0)), 0.0)


def shift(
    st: ParticleState, rates: Rates, prm: FluidParams, cfg: SolverConfig, dt, fluid, v_half=None
):
    """Particle shifting (Lind et al. 2012) with free-surface treatment and Taylor correction.

    δr = −A h |v| Δt ∇C (interior), −A h |v| Δt (I − n⊗n) ∇C at the surface and in the band,
    |δr| ≤ shift_cap Δx; then φ ← φ + δr·∇φ for v, ρ, τ (spec §4). ∇C and n are this step's
    pass 1's (at x^{n+½} with `time_scheme="midpoint"`, at x^{n+1} with "end"); |v| is
    |v|, |v − v̄| or its maximum over the fluid (`shift_velocity`), of v = v^{n+1} or, with
    `shift_speed_time="midpoint"`, of `v_half` = v^{n+½} (`SolverConfig.shift_speed_time`).
    ∇v is the pass-1 velocity gradient k (of v^{n+½}, B-corrected when `gradient_correction` is
    on); ∇ρ and ∇τ are the uncorrected pass-2 sums of ρ^{n+1} and τ^{n+1}.
    """
    p1, p2 = rates.p1, rates.p2
    vx, vy = st.vx, st.vy
    if cfg.shift_speed_time == "midpoint":
        if v_half is None:
            raise ValueError('shift_speed_time="midpoint" needs the step\'s v^{n+½} (v_half)')
        vx, vy = v_half
    if cfg.shift_velocity in ("relative", "relative_max"):
        nf = cfg.n_fluid
        # the mean over the represented system: with mirror images the mean v_x is 0
        mvx = 0.0 if cfg.mirror_x else jnp.sum(jnp.where(fluid, vx, 0.0)) / nf
        mvy = jnp.sum(jnp.where(fluid, vy, 0.0)) / nf
        speed = _safe_norm(vx - mvx, vy - mvy)
        if cfg.shift_velocity == "relative_max":
            speed = jnp.max(jnp.where(fluid, speed, 0.0))
    else:
        speed = _safe_norm(vx, vy)
    coef = prm.shift_a * cfg.h * speed * dt
    dxs = -coef * p1.scx
    dys = -coef * p1.scy
    if rates.nrm is not None:
        tang = rates.surface
        if cfg.shift_band:
            tang = tang | p2.band
        nx, ny = rates.nrm.nx, rates.nrm.ny
        dn = dxs * nx + dys * ny
        dxs = jnp.where(tang, dxs - dn * nx, dxs)
        dys = jnp.where(tang, dys - dn * ny, dys)
    mag = _safe_norm(dxs, dys)
    cap = cfg.shift_cap * cfg.dx
    scale = jnp.where(mag > cap, cap / jnp.where(mag > cap, mag, 1.0), 1.0)
    dxs = jnp.where(fluid, dxs * scale, 0.0)
    dys = jnp.where(fluid, dys * scale, 0.0)
    gt = p2.gt
    txx = st.txx + gt[0] * dxs + gt[1] * dys
    txy = st.txy + gt[2] * dxs + gt[3] * dys
    tyy = st.tyy + gt[4] * dxs + gt[5] * dys
    # The uncorrected SPH gradient of τ is one-sided at the surface and the wall; where the
    # corrected stress would leave the conformation tensor non-positive-definite the particle
    # keeps its uncorrected stress (a limiter; the correction is O(δr) anyway).
    det_new, eig_new = eq.conformation_det(txx, txy, tyy, prm)
    det_old, eig_old = eq.conformation_det(st.txx, st.txy, st.tyy, prm)
    keep = (eig_new > 0.5 * eig_old) | (eig_new > 0.5)
    x, y, xc, yc = _move(st, dxs, dys, cfg)
    return dataclasses.replace(
        st,
        x=x,
        y=y,
        xc=xc,
        yc=yc,
        vx=st.vx + p1.kxx * dxs + p1.kxy * dys,
        vy=st.vy + p1.kyx * dxs + p1.kyy * dys,
        rho=st.rho + p2.grho_x * dxs + p2.grho_y * dys,
        txx=jnp.where(keep, txx, st.txx),
        txy=jnp.where(keep, txy, st.txy),
        tyy=jnp.where(keep, tyy, st.tyy),
    )


def compensated_add(a, c, da):
    """a + da by Kahan summation (Kahan 1965, Comm. ACM 8(1), 40): returns (sum, c'), where c
    is minus the rounding error the previous additions left (0 at the start), so that
    increments below half the spacing of representable values of a still add up.

    Used for the time t below float64 (the plain float32 sum t + Δt drifted by 3e-4 in T at
    T = 4.2, after 9,830 steps of the validation case, so saves were labelled at the wrong
    times) and, with `SolverConfig.compensated_positions`, for the positions. In float64 the
    plain sum is returned and c stays as it is (zero), so float64 runs are unchanged.
    Differentiable: jvp and grad go through the same Kahan arithmetic on the tangents (the
    tangent of c' is the compensation of the tangent sum, not exactly 0).
    """
    if jnp.finfo(jnp.result_type(a)).bits >= 64:
        return a + da, c
    y = da - c
    s = a + y
    return s, (s - a) - y


def _move(st: ParticleState, dx, dy, cfg: SolverConfig):
    """(x + dx, y + dy, xc, yc): plain sums, or Kahan sums with `cfg.compensated_positions`."""
    if cfg.compensated_positions:
        x, xc = compensated_add(st.x, st.xc, dx)
        y, yc = compensated_add(st.y, st.yc, dy)
        return x, y, xc, yc
    return st.x + dx, st.y + dy, st.xc, st.yc


def _wrap(st: ParticleState, cfg: SolverConfig) -> ParticleState:
    if not cfg.periodic_x:
        return st
    x = cfg.origin[0] + jnp.mod(st.x - cfg.origin[0], cfg.box[0])
    return dataclasses.replace(st, x=x)


# jitted (`cfg` static) so that a call outside jit compiles one program rather than each of the
# evaluation's few hundred operations on its own (~30 ms each on this CPU; inside an outer jit,
# grad or vmap it is a nested call, which XLA inlines)
@functools.partial(jax.jit, static_argnames=("cfg",))
def initialise(st: ParticleState, nbrs, prm: FluidParams, cfg: SolverConfig) -> ParticleState:
    """Fill the stored acceleration, dρ/dt and surface flags of a fresh state (one evaluation,
    Δt = 0). Jitted with `cfg` static."""
    fluid = jnp.arange(st.n) < cfg.n_fluid
    rates = evaluate(st, nbrs.idx, prm, cfg, jnp.zeros((), st.x.dtype))
    return dataclasses.replace(
        st,
        ax=jnp.where(fluid, rates.p2.ax, 0.0),
        ay=jnp.where(fluid, rates.p2.ay, 0.0),
        drho=jnp.where(fluid, rates.p1.drho, 0.0),
        surface=rates.surface.astype(st.x.dtype),
    )


def drift(st: ParticleState, cfg: SolverConfig, dt) -> ParticleState:
    """Steps 1–2 of the step: the opening half kick and the drift (fluid only; periodic wrap)."""
    fluid = jnp.arange(st.n) < cfg.n_fluid
    hdt = 0.5 * dt
    vxh = jnp.where(fluid, st.vx + hdt * st.ax, 0.0)
    vyh = jnp.where(fluid, st.vy + hdt * st.ay, 0.0)
    x, y, xc, yc = _move(st, dt * vxh, dt * vyh, cfg)
    s = dataclasses.replace(st, x=x, y=y, xc=xc, yc=yc, vx=vxh, vy=vyh)
    return _wrap(s, cfg)


def advance(
    st: ParticleState,
    s: ParticleState,
    idx,
    prm: FluidParams,
    cfg: SolverConfig,
    dt,
    branch=None,
):
    """Steps 3–6 on the drifted state `s` with the (updated) neighbour index array `idx`
    (`branch`: `evaluate`'s).

    Returns (state at n+1, rates)."""
    fluid = jnp.arange(st.n) < cfg.n_fluid
    hdt = 0.5 * dt
    rates = evaluate(s, idx, prm, cfg, dt, branch)
    v_half = (s.vx, s.vy)  # the drift's v^{n+½}, for `shift_speed_time="midpoint"`
    p2 = rates.p2
    txx, txy, tyy = rates.tau
    t, tc = compensated_add(st.t, st.tc, dt)
    s = dataclasses.replace(
        s,
        rho=rates.rho,
        txx=txx,
        txy=txy,
        tyy=tyy,
        vx=jnp.where(fluid, s.vx + hdt * p2.ax, 0.0),
        vy=jnp.where(fluid, s.vy + hdt * p2.ay, 0.0),
        ax=jnp.where(fluid, p2.ax, 0.0),
        ay=jnp.where(fluid, p2.ay, 0.0),
        drho=jnp.where(fluid, rates.p1.drho, 0.0),
        surface=rates.surface.astype(s.x.dtype),
        t=t,
        tc=tc,
        step=st.step + 1,
    )
    if cfg.shifting:
        s = shift(s, rates, prm, cfg, dt, fluid, v_half)
        s = _wrap(s, cfg)
    return s, rates


def update_positions(s: ParticleState, ref, cfg: SolverConfig, dt):
    """The (N, 2) positions (`list_positions`) a drifted state's list update is checked and, if
    due, rebuilt at: x^{n+1}; with `time_scheme="midpoint"`, per particle whichever of x^{n+½}
    and x^{n+1} lies farther from the list's reference positions `ref`. So jax-md rebuilds as
    soon as either position has moved skin/2, and a list built there holds every pair within
    the kernel support at both as long as ½Δt(|v_i| + |v_j|) ≤ skin·Δx (the two positions lie
    ½Δt|v| apart). `evaluate` flags a step with Δt·max|v| > skin·Δx, which ends the run
    (`ERR_STEP_LENGTH`). At the automatic acoustic Δt = 0.25 h/(c + v_bound), h = 1.5 Δx and
    skin 0.5 Δx, that needs |v| > 1.33 (c + v_bound)."""
    pos = list_positions(s.x, s.y, cfg)
    if cfg.time_scheme != "midpoint":
        return pos
    pm = list_positions(*midpoint_positions(s, cfg, dt), cfg)
    return jnp.where((moved2(pm, ref, cfg) > moved2(pos, ref, cfg))[:, None], pm, pos)


def step(st: ParticleState, nbrs, prm: FluidParams, cfg: SolverConfig, dt):
    """One kick-drift-kick step (see module docstring). Returns (state, nbrs, rates, rebuilt)."""
    s = drift(st, cfg, dt)
    old_ref = nbrs.reference_position
    nbrs = nbrs.update(update_positions(s, old_ref, cfg, dt))
    rebuilt = jnp.any(nbrs.reference_position != old_ref)
    s, rates = advance(st, s, nbrs.idx, prm, cfg, dt)
    return s, nbrs, rates, rebuilt


def _checks(s: ParticleState, nbrs, rates: Rates, prm, cfg: SolverConfig, v_bound, mon: Monitor):
    """Update the monitor with this step's extremes and failure bits."""
    fluid = jnp.arange(s.n) < cfg.n_fluid
    dt_ = s.x.dtype
    # monitors are diagnostics, not differentiable outputs (sqrt(0) would give NaN cotangents)
    s = jax.lax.stop_gradient(s)
    speed2 = jnp.where(fluid, s.vx * s.vx + s.vy * s.vy, 0.0)
    vmax = jnp.sqrt(jnp.max(speed2))
    drho = jnp.max(jnp.where(fluid, jnp.abs(s.rho / prm.rho0 - 1.0), 0.0))
    det, eig = eq.conformation_det(s.txx, s.txy, s.tyy, prm)
    big = jnp.asarray(jnp.finfo(dt_).max, dt_)
    min_det = jnp.min(jnp.where(fluid, det, big))
    min_eig = jnp.min(jnp.where(fluid, eig, big))
    total = (
        jnp.sum(s.x)
        + jnp.sum(s.y)
        + jnp.sum(s.vx)
        + jnp.sum(s.vy)
        + jnp.sum(s.rho)
        + jnp.sum(s.txx)
        + jnp.sum(s.txy)
        + jnp.sum(s.tyy)
    )
    code = jnp.where(jnp.isfinite(total), 0, ERR_NONFINITE)
    code = code | jnp.where(min_det > 0, 0, ERR_CONFORMATION)
    code = code | jnp.where(did_overflow(nbrs), ERR_OVERFLOW, 0)
    code = code | jnp.where(rates.window_ok, 0, ERR_WALL_WINDOW)
    code = code | jnp.where(rates.step_ok, 0, ERR_STEP_LENGTH)
    if cfg.check_box:
        px = s.x - cfg.origin[0]
        py = s.y - cfg.origin[1]
        inside = (py >= 0) & (py < cfg.box[1])
        if not cfg.periodic_x:
            inside = inside & (px >= 0) & (px < cfg.box[0])
        code = code | jnp.where(jnp.all(inside | ~fluid), 0, ERR_LEFT_BOX)
    code = code.astype(jnp.int32)
    warn = jnp.where(vmax > v_bound, WARN_SPEED, 0)
    warn = warn | jnp.where(vmax > 0.1 * prm.c, WARN_MACH, 0)
    first = (mon.err == 0) & (code != 0)
    return Monitor(
        vmax=jnp.maximum(mon.vmax, vmax),
        drho=jnp.maximum(mon.drho, drho),
        min_pair=jnp.minimum(mon.min_pair, rates.p1.min_pair),
        min_det=jnp.minimum(mon.min_det, min_det),
        min_eig=jnp.minimum(mon.min_eig, min_eig),
        n_rebuild=mon.n_rebuild,
        err=mon.err | code,
        err_step=jnp.where(first, s.step, mon.err_step),
        warn=(mon.warn | warn).astype(jnp.int32),
    )


#: Fields saved at every save time (fluid particles only).
SAVED_FIELDS = ("x", "y", "vx", "vy", "rho", "txx", "txy", "tyy", "surface")


def save_interval(
    st: ParticleState,
    nbrs,
    mon: Monitor,
    prm: FluidParams,
    cfg: SolverConfig,
    dt,
    v_bound,
    n_steps,
    *,
    static_steps: bool,
    checkpoint: bool = False,
):
    """Advance `n_steps` steps; return the new carry and the snapshot at the interval's end.

    With `static_steps` the steps are a `lax.scan` (reverse-differentiable); otherwise a
    `fori_loop` with a traced trip count (so a new Δt never recompiles a forward run).
    """
    mon = _fresh_monitor(st.x.dtype, mon.err, mon.err_step, mon.warn)

    def body(carry):
        s, nb, m = carry
        s, nb, rates, rebuilt = step(s, nb, prm, cfg, dt)
        m = _checks(s, nb, rates, prm, cfg, v_bound, m)
        m = m._replace(n_rebuild=m.n_rebuild + rebuilt.astype(jnp.int32))
        return s, nb, m

    if checkpoint:
        body = jax.checkpoint(body)
    carry = (st, nbrs, mon)
    if static_steps:
        carry, _ = jax.lax.scan(lambda c, _: (body(c), None), carry, None, length=n_steps)
    else:
        carry = jax.lax.fori_loop(0, n_steps, lambda _, c: body(c), carry)
    st, nbrs, mon = carry
    nf = cfg.n_fluid
    snap = {k: getattr(st, k)[:nf] for k in SAVED_FIELDS}
    snap["t"] = st.t
    return st, nbrs, mon, snap


# jitted for the reason `initialise` is (the static arguments change the program)
@functools.partial(jax.jit, static_argnames=("cfg", "steps_per_save", "n_saves", "checkpoint"))
def rollout(
    st: ParticleState,
    nbrs,
    prm: FluidParams,
    cfg: SolverConfig,
    dt,
    *,
    steps_per_save: int,
    n_saves: int,
    v_bound,
    checkpoint: bool | str = True,
):
    """Pure, differentiable and vmappable rollout: `n_saves` intervals of `steps_per_save` steps.

    `checkpoint` (reverse mode): True re-computes each step in the backward pass and stores one
    carry per step (memory linear in the horizon, about a tenth of storing the residuals);
    "nested" also re-computes each save interval, so the backward pass stores one carry per
    save plus one per step of a single interval (memory ~ n_saves + steps_per_save, sub-linear
    in the horizon) for about one more forward pass of cost; False stores every residual.

    The neighbour list cannot be reallocated inside a trace: size it with a forward run first
    (`simulate`, or `allocate_neighbours` with spare capacity) and check the returned monitor's
    `err` (use `raise_if_failed` inside jit to make overflow a loud error).
    Returns (final state, final list, monitors [n_saves], snapshots [n_saves, n_fluid]).
    Jitted with `cfg`, `steps_per_save`, `n_saves` and `checkpoint` static (keywords for the
    last three): a new Δt, v_bound or `FluidParams` reuses the program.
    """

    def interval(carry, _):
        s, nb, m = carry
        s, nb, m, snap = save_interval(
            s,
            nb,
            m,
            prm,
            cfg,
            dt,
            v_bound,
            steps_per_save,
            static_steps=True,
            checkpoint=bool(checkpoint),
        )
        return (s, nb, m), (m, snap)

    if checkpoint not in (True, False, "nested"):
        raise ValueError(f"checkpoint must be True, False or 'nested', got {checkpoint!r}")
    if checkpoint == "nested":
        interval = jax.checkpoint(interval)
    mon = initial_monitor(st.x.dtype)
    (st, nbrs, _), (mons, snaps) = jax.lax.scan(interval, (st, nbrs, mon), None, length=n_saves)
    return st, nbrs, mons, snaps


def raise_if_failed(x, mons: Monitor):
    """`equinox.error_if` on a rollout's monitors: a loud error inside jit/grad/vmap."""
    import equinox as eqx

    err = jnp.max(mons.err)
    x = eqx.error_if(
        x,
        (err & ERR_OVERFLOW) != 0,
        "neighbour-list overflow inside a traced "
        "rollout: allocate the list with more capacity (size it with a forward run)",
    )
    x = eqx.error_if(x, (err & ERR_NONFINITE) != 0, "non-finite values in the rollout")
    x = eqx.error_if(x, (err & ERR_CONFORMATION) != 0, "det A <= 0 in the rollout")
    x = eqx.error_if(x, (err & ERR_LEFT_BOX) != 0, "a particle left the neighbour box")
    x = eqx.error_if(x, (err & ERR_WALL_WINDOW) != 0, "fluid-wall pair window too small")
    x = eqx.error_if(x, (err & ERR_STEP_LENGTH) != 0, "a particle moved skin·Δx in one step")
    return x


# --------------------------------------------------------------------------------------------
# host driver
# --------------------------------------------------------------------------------------------


class RunResult(NamedTuple):
    """Output of `simulate` (numpy arrays on the host)."""

    t: np.ndarray  # [n_save + 1] save times [s], the initial state included
    fields: dict  # name -> [n_save + 1, n_fluid]: the state's particles (with mirror_x the
    # real half only; `symmetry.unfold` appends the images)
    monitor: dict  # name -> [n_save] per-interval extremes
    final_state: ParticleState
    dt: float
    steps_per_save: int
    n_steps: int
    warnings: list
    timing: dict  # wall times [s]: compile, run, reallocations
    capacity: int  # final neighbour capacity
    reallocations: int


class Simulator:
    """Compiles and runs the rollout for one static configuration and particle count.

    Compiled chunk functions are cached per neighbour capacity, so runs with other
    `FluidParams` (Re, Wi, β …) or another Δt reuse them.
    """

    def __init__(self, cfg: SolverConfig, n: int):
        self.cfg = cfg
        self.n = n
        self.fns = neighbour_fns(cfg, n)
        self._chunk_cache: dict = {}
        self._init_cache: dict = {}
        self.compile_count = 0

    # neighbour lists ------------------------------------------------------------------------
    def allocate(self, st: ParticleState, extra_capacity: int = 0):
        return self.fns.allocate(
            list_positions(st.x, st.y, self.cfg), extra_capacity=extra_capacity
        )

    def allocate_at_least(self, st: ParticleState, capacity: int, extra: int = 0):
        """A list from `st` with `max_occupancy` ≥ `capacity`: (list, the extra_capacity used).

        `max_occupancy` counts pairs in a sparse list and neighbours per particle in a dense
        one; jax-md adds extra_capacity × N pairs to the first and extra_capacity slots per
        row to the second."""
        per_extra = self.n if self.cfg.neighbour_format == "ordered_sparse" else 1
        while True:
            nbrs = self.allocate(st, extra_capacity=extra)
            if nbrs.max_occupancy >= capacity:
                return nbrs, extra
            extra += max(1, math.ceil((capacity - nbrs.max_occupancy) / per_extra))

    def allocate_like(self, st: ParticleState, capacity: dict):
        """A list from `st` with the static capacities of an earlier one: `capacity` is its
        `list_capacity` dict (`max_occupancy`, `cell_list_capacity`). A run resumed from a chunk
        end then compiles and runs the program of the uninterrupted run, whose list at that
        chunk start was rebuilt in the same buffers (`simulate`). If the state's pairs overflow
        those buffers, the list is allocated afresh with the stored `extra` capacity, as
        `simulate` does when a chunk start's rebuild overflows."""
        nbrs = self.allocate(st)
        k = int(capacity["max_occupancy"])
        # buffers of the stored shape (dense: rows × K; sparse: 2 × K), rebuilt below
        shape = (nbrs.idx.shape[0], k)
        nbrs = dataclasses.replace(
            nbrs,
            idx=jnp.full(shape, nbrs.reference_position.shape[0], nbrs.idx.dtype),
            max_occupancy=k,
            cell_list_capacity=(
                None
                if capacity.get("cell_list_capacity") is None
                else int(capacity["cell_list_capacity"])
            ),
        )
        nbrs, over = self._rebuild(nbrs, st)
        if over:  # as `simulate` does when a chunk start's rebuild overflows
            nbrs = self.allocate(st, extra_capacity=int(capacity.get("extra", 0)))
        return nbrs

    def _template(self, nbrs):
        """The compiled functions of this list capacity, with its template (`list_template`)."""
        key, template = list_template(nbrs)
        if key not in self._chunk_cache:
            self._chunk_cache[key] = {"template": template}
        return self._chunk_cache[key]

    def _rebuild(self, nbrs, st):
        """Rebuild the list from `st`'s positions in its own buffers: (list, overflowed)."""
        entry = self._template(nbrs)
        if "rebuild" not in entry:
            template, cfg = entry["template"], self.cfg

            @jax.jit
            def f(arrays, x, y):
                pos = list_positions(x, y, cfg)
                nb = force_rebuild(with_arrays(template, arrays), pos, cfg)
                return list_arrays(nb), did_overflow(nb)

            entry["rebuild"] = f
        arrays, over = entry["rebuild"](list_arrays(nbrs), st.x, st.y)
        return with_arrays(entry["template"], arrays), bool(over)

    # compiled functions ---------------------------------------------------------------------
    def _initialise_fn(self, nbrs):
        entry = self._template(nbrs)
        if "init" not in entry:
            template = entry["template"]
            cfg = self.cfg

            @jax.jit
            def f(st, arrays, prm):
                return initialise(st, with_arrays(template, arrays), prm, cfg)

            entry["init"] = f
        return entry["init"]

    def _chunk_fn(self, nbrs, n_intervals: int):
        entry = self._template(nbrs)
        key = ("chunk", n_intervals)
        if key not in entry:
            template = entry["template"]
            cfg = self.cfg

            def run(st, arrays, mon, prm, dt, v_bound, n_steps):
                nb = with_arrays(template, arrays)

                def interval(carry, _):
                    s, b, m = carry
                    s, b, m, snap = save_interval(
                        s, b, m, prm, cfg, dt, v_bound, n_steps, static_steps=False
                    )
                    return (s, b, m), (m, snap)

                (st, nb, mon), (mons, snaps) = jax.lax.scan(
                    interval, (st, nb, mon), None, length=n_intervals
                )
                return st, list_arrays(nb), mon, mons, snaps

            self.compile_count += 1
            entry[key] = jax.jit(run)
        return entry[key]

    def _compiled_chunk(self, nbrs, n_intervals, args):
        """AOT-compiled chunk (compile time measured apart from run time)."""
        entry = self._template(nbrs)
        key = (
            "compiled",
            n_intervals,
            jax.tree_util.tree_structure(args),
            tuple((a.shape, a.dtype) for a in jax.tree_util.tree_leaves(args)),
        )
        if key in entry:
            return entry[key], 0.0
        t0 = time.perf_counter()
        compiled = self._chunk_fn(nbrs, n_intervals).lower(*args).compile()
        entry[key] = compiled
        return compiled, time.perf_counter() - t0

    # driver ---------------------------------------------------------------------------------
    def simulate(
        self,
        st0: ParticleState,
        prm: FluidParams,
        *,
        dt: float,
        steps_per_save: int,
        n_saves: int,
        v_bound: float,
        chunk_saves: int | None = None,
        progress: Callable[[int, int, float], None] | None = None,
        max_reallocations: int = 8,
        resume: tuple | None = None,
        capacity: dict | None = None,
        on_chunk: Callable | None = None,
        on_start: Callable | None = None,
    ) -> RunResult:
        """Run `n_saves` save intervals in chunks; overflow → reallocate and redo the chunk.

        The neighbour list is rebuilt from the positions at the start of every chunk, so a run
        resumed from a chunk boundary repeats the uninterrupted one. `resume = (state, monitor,
        saves_done)` continues from a chunk-end state (already initialised) with its monitor;
        the result then holds that state and the remaining saves. `capacity`, the
        `list_capacity` of the interrupted run's list with the `extra` capacity its
        reallocations had reached, makes the run allocate a list of the same static capacities
        (`allocate_like`), so a resumed run runs the same compiled program and repeats the
        uninterrupted run to round-off (without it the capacities follow from the resumed
        state, and a run resumed after the impact departs from the uninterrupted one at the
        1e-3 level, as round-off grows there). `on_chunk(state, monitor, mons, snaps,
        saves_done, capacity)` is called after each finished chunk (e.g. to write a restart
        file) with the list's `list_capacity` and `extra`, before `progress`; `on_start(state)`
        once with the initialised start state (not on resume).
        """
        cfg = self.cfg
        dtype = st0.x.dtype
        check_half_state(st0.x, cfg, fresh=resume is None and int(st0.step) == 0, gx=prm.gx)
        if chunk_saves is None:
            chunk_saves = _pick_chunk(n_saves, steps_per_save)
        timing = {"compile": 0.0, "run": 0.0, "allocate": 0.0}
        t0 = time.perf_counter()
        nbrs = self.allocate(st0) if capacity is None else self.allocate_like(st0, capacity)
        extra = 0 if capacity is None else int(capacity.get("extra", 0))
        timing["allocate"] += time.perf_counter() - t0
        dt_a = jnp.asarray(dt, dtype)
        vb = jnp.asarray(v_bound, dtype)
        nst = jnp.asarray(steps_per_save, jnp.int32)

        if resume is None:
            t0 = time.perf_counter()
            st = self._initialise_fn(nbrs)(st0, list_arrays(nbrs), prm)
            jax.block_until_ready(st)
            timing["compile"] += time.perf_counter() - t0
            mon = initial_monitor(dtype)
            done = 0
            if on_start is not None:
                on_start(st)
        else:
            st, mon, done = resume
        first = st  # the saved t0 snapshot: initialised, so it holds the surface flags
        start_done = done
        snaps_all: list = []
        mons_all: list = []
        reallocs = 0
        fresh = True  # the list was just built from `st` (allocation): no rebuild needed
        while done < n_saves:
            n_int = min(chunk_saves, n_saves - done)
            if not fresh:
                nbrs, over = self._rebuild(nbrs, st)
                if over:
                    nbrs = self.allocate(st, extra_capacity=extra)
            fresh = False
            args = (st, list_arrays(nbrs), mon, prm, dt_a, vb, nst)
            fn, ctime = self._compiled_chunk(nbrs, n_int, args)
            timing["compile"] += ctime
            t0 = time.perf_counter()
            out = jax.block_until_ready(fn(*args))
            timing["run"] += time.perf_counter() - t0
            new_st, arrays, new_mon, mons, snaps = out
            err = int(new_mon.err)
            if err & ERR_OVERFLOW and not err & ERR_WALL_WINDOW:
                reallocs += 1
                if reallocs > max_reallocations:
                    raise SimulationError(
                        err,
                        int(new_mon.err_step),
                        float(new_st.t),
                        f"(after {max_reallocations} reallocations)",
                    )
                t0 = time.perf_counter()
                nbrs, extra = self.allocate_at_least(
                    st, math.ceil(1.5 * nbrs.max_occupancy), extra + 1
                )
                fresh = True
                timing["allocate"] += time.perf_counter() - t0
                continue  # redo the chunk from its start state
            if err:
                es = int(new_mon.err_step)
                raise SimulationError(err, es, float(st0.t) + es * dt)
            st, mon = new_st, new_mon
            nbrs = with_arrays(self._template(nbrs)["template"], arrays)
            snaps_all.append(jax.device_get(snaps))
            mons_all.append(jax.device_get(mons))
            done += n_int
            if on_chunk is not None:
                cap = {**list_capacity(nbrs), "extra": extra}
                on_chunk(st, mon, snaps_all[-1], mons_all[-1], done, cap)
            if progress is not None:
                progress(done, n_saves, float(st.t))

        nf = cfg.n_fluid
        init = {k: np.asarray(getattr(first, k)[:nf]) for k in SAVED_FIELDS}
        fields = {
            k: np.concatenate([init[k][None]] + [np.asarray(s[k]) for s in snaps_all])
            for k in SAVED_FIELDS
        }
        t = np.concatenate([[float(st0.t)]] + [np.asarray(s["t"]) for s in snaps_all])
        monitor = {
            name: np.concatenate(
                [np.asarray(getattr(m, name)) for m in mons_all]
                or [np.zeros((0,), np.asarray(getattr(mon, name)).dtype)]
            )
            for name in Monitor._fields
        }
        warnings = warning_texts(
            int(mon.warn),
            float(monitor["vmax"].max()),
            float(v_bound),
            float(prm.c),
            dt=float(dt),
            h=cfg.h,
        )
        return RunResult(
            t=t,
            fields=fields,
            monitor=monitor,
            final_state=st,
            dt=float(dt),
            steps_per_save=steps_per_save,
            n_steps=steps_per_save * (n_saves - start_done),
            warnings=warnings,
            timing=timing,
            capacity=int(nbrs.max_occupancy),
            reallocations=reallocs,
        )


def list_capacity(nbrs) -> dict:
    """The static capacities of a neighbour list: `max_occupancy` (slots per row of a dense
    list, pairs of a sparse one) and jax-md's `cell_list_capacity` (None without a cell list)."""
    cap = nbrs.cell_list_capacity
    return {
        "max_occupancy": int(nbrs.max_occupancy),
        "cell_list_capacity": None if cap is None else int(cap),
    }


def _pick_chunk(n_saves: int, steps_per_save: int, target_steps: int = 2000) -> int:
    """Save intervals per chunk: ~`target_steps` steps, a divisor of n_saves when possible."""
    want = max(1, min(n_saves, round(target_steps / max(steps_per_save, 1))))
    for c in range(want, 0, -1):
        if n_saves % c == 0 and c >= want // 2:
            return c
    return want
