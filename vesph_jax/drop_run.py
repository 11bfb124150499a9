"""High-level API for one drop-impact run: validate, build, choose Δt, simulate, diagnose.

>>> from vesph_jax.drop_run import RunOptions, run_drop
>>> res = run_drop(RunOptions(re=5, wi=1, beta=0.1, dx=4e-4, t_end=6))
>>> res.summary["d_max"]
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from . import diagnostics, symmetry

if TYPE_CHECKING:
    from .scenes.drop import DropImpact

# `DropImpact` is imported lazily: `vesph_jax.scenes.drop` pulls in jax (through `parameters` and
# `state`), and the CLI imports this module for `--help` and argument checks.


def __getattr__(name):  # `from vesph_jax.drop_run import DropImpact` keeps working (PEP 562)
    if name == "DropImpact":
        from .scenes.drop import DropImpact

        return DropImpact
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: The paper's fixed time step [s] (Xu & Zhou 2024), available as `dt="paper"`.
PAPER_DT = 1e-6

#: Solver [choice] items settable with `--set KEY=VALUE` (SolverConfig fields).
SOLVER_CHOICES = {
    "shift_band": bool,
    "shift_velocity": str,
    "shift_cap": float,
    "shift_anticlump": float,
    "shift_anticlump_form": str,
    "shift_speed_time": str,
    "surface_threshold": float,
    "wall_stress": str,
    "artificial_stress": bool,
    "art_eps": float,
    "art_n": float,
    "skin": float,
    "capacity_multiplier": float,
    "h_factor": float,
    "kernel": str,
    "wall_continuity": str,
    "density_diffusion": float,
    "gradient_correction": bool,
    "artificial_viscosity": float,
    "wall_suction": bool,
    "wall_adhesion": bool,
    "wall_normal_ghost": str,
    "viscous_eta2": float,
    "pair_repulsion": float,
    "pair_repulsion_radius": float,
    "wall_slip": bool,
    "wall_slip_length": float,
    "constitutive": str,
    "neighbour_format": str,
    "mirror_x": bool,
    "time_scheme": str,
    "compensated_positions": bool,
    "wall_row_window": float,
}
#: Scene [choice] items settable with `--set KEY=VALUE` (DropImpact fields).
SCENE_CHOICES = {
    "d0": float,
    "rho0": float,
    "v0": float,
    "g": float,
    "c": float,
    "height": float,
    "wall_half_width": float,
    "wall_layers": int,
    "top": float,
    "shift_a": float,
}
#: Run-level items settable with `--set`.
RUN_CHOICES = {"save_every": float, "v_bound_factor": float, "chunk_steps": int}


@dataclasses.dataclass
class RunOptions:
    """Everything that defines a drop-impact run (defaults: the validation case, spec §6).

    Attributes:
        re, wi, beta, dx: as in `DropImpact`.
        t_end: end time in units of d₀/V.
        dt: "auto" (stability limits, spec §5), "paper" (1e-6 s) or a number of seconds.
        precision: "float32" or "float64".
        shifting: particle shifting on/off.
        save_every: save interval in units of d₀/V.
        v_bound_factor: the a-priori velocity bound is this × the impact speed. The default 4
            covers the first-contact jet of the validation case (3.5 / 3.7 / 3.8 × the impact
            speed at Δx = 4e-4 / 2.5e-4 / 1.6e-4, session 13), so the acoustic limit holds
            through the impact; 1.5 (sessions 1–12) let the jet reach a Courant number of 0.29 at
            Δx = 4e-4.
        chunk_steps: steps per compiled chunk (progress and overflow checks per chunk).
        scene: overrides of `DropImpact` fields; solver: overrides of `SolverConfig` fields.
    """

    re: float = 5.0
    wi: float = 1.0
    beta: float = 0.1
    dx: float = 4e-4
    t_end: float = 6.0
    dt: Any = "auto"
    precision: str = "float32"
    shifting: bool = True
    save_every: float = 0.1
    v_bound_factor: float = 4.0
    chunk_steps: int = 2000
    scene: dict = dataclasses.field(default_factory=dict)
    solver: dict = dataclasses.field(default_factory=dict)

    def drop(self) -> DropImpact:
        from .scenes.drop import DropImpact

        return DropImpact(re=self.re, wi=self.wi, beta=self.beta, dx=self.dx, **self.scene)

    def validate(self) -> None:
        """Raise ValueError naming the parameter and its valid range."""
        for name in ("re", "wi", "beta", "dx", "t_end", "save_every", "v_bound_factor"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        unknown = set(self.scene) - set(SCENE_CHOICES)
        if unknown:
            raise ValueError(
                f"unknown scene key(s) {sorted(unknown)}; valid: {sorted(SCENE_CHOICES)}"
            )
        unknown = set(self.solver) - set(SOLVER_CHOICES)
        if unknown:
            raise ValueError(
                f"unknown solver key(s) {sorted(unknown)}; valid: {sorted(SOLVER_CHOICES)}"
            )
        self.drop().validate()
        if not self.t_end > 0:
            raise ValueError(f"t_end must be > 0 (units of d0/V), got {self.t_end!r}")
        if not 0 < self.save_every <= self.t_end:
            raise ValueError(
                f"save_every must lie in (0, t_end = {self.t_end}], got {self.save_every!r}"
            )
        if not self.v_bound_factor >= 1:
            raise ValueError(f"v_bound_factor must be >= 1, got {self.v_bound_factor!r}")
        if self.precision not in ("float32", "float64"):
            raise ValueError(f"precision must be float32 or float64, got {self.precision!r}")
        if isinstance(self.dt, str):
            if self.dt not in ("auto", "paper"):
                raise ValueError(f"dt must be 'auto', 'paper' or seconds > 0, got {self.dt!r}")
        elif not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(
                f"dt must be 'auto', 'paper' or a finite number of seconds > 0, got {self.dt!r}"
            )
        from .config import SolverConfig  # no jax import

        # SolverConfig's own checks (string choices, mirror options, ranges) before any
        # compute, on a stand-in of the scene's geometry (a box symmetric in x, as mirror_x
        # needs); mirror_x is on by default here
        solver = {**DROP_SOLVER_DEFAULTS, **self.solver}
        SolverConfig(dx=self.dx, n_fluid=1, box=(1.0, 1.0), origin=(-0.5, 0.0), **solver)


#: Solver defaults of the drop scene that differ from `SolverConfig`'s.
#: Measured on the validation case at dx = 4e-4 m (benchmarks/results/README.md): with the
#: spec's own choices (ghost velocity in continuity, no artificial stress) the run fails at
#: T ≈ 3 (a particle flies out of the box); with artificial stress and the wall's velocity in
#: continuity it completes but d_max = 2.67 at c = 12.5 (2.44 at c = 25, 2.40 at c = 50: the
#: excess is the compressible impact); Monaghan artificial viscosity α = 0.1 gives 2.385 at
#: c = 12.5. The Lind et al. (2012) anti-clumping term in the shift (R = 0.2) removes the pairing of
#: the compressed lattice columns and the cavity under the rim (min pair distance 0.13 Δx → 0.54 Δx,
#: d_max 2.387 → 2.276, d_min 2.24 (T ≤ 3) → 1.973, float32, same case).
#: With the second-order step (`time_scheme="midpoint"`, session 9) the impact paired particles
#: at the spreading edge (min pair 0.455 Δx at T ≈ 1.4, every run of an ensemble of six) at
#: α = 0.1: the first-order step had damped that at the automatic Δt, and it paired them as
#: well at the paper's Δt (0.459 Δx). α = 0.3 keeps the pairs apart at Δx = 4e-4 (the wall as
#: is; 0.52–0.54 Δx, six runs; α = 0.2: 0.54 in one run), with d_max 2.252 (single runs on the exact lattice;
#: α = 0.1: 2.277, α = 0.2: 2.291);
#: at Δx = 2.5e-4 α = 0.3 gives d_max 2.269 and min pair 0.472 Δx in the recoil (α = 0.2:
#: 2.299 and 0.417) (benchmarks/results/README.md, "Session 9").
#: The drop impact is symmetric about x = 0, so it runs as one half with mirror images
#: (`mirror_x`; `mirror_x=False` runs the whole drop): the same solution at 1.5–1.9× the speed
#: at 4e-4 (tests/test_mirror.py: a coarse half and whole drop agree to 1e-12 of each field's
#: scale through the start of the impact, and to 1e-7 after it, where the switching parts of the
#: method amplify the round-off of their different summation orders).
#: The wall is released (session 13; sessions 1–12 kept the Adami wall as is): no suction
#: (p_w ≥ 0), no tensile wall-stress force, a free normal ghost velocity
#: (benchmarks/results/README.md, "Bouncing: what holds the drop on the wall", session 2). The
#: wall as is holds the drop at every Re (no bounce), and its contact lines barely recede, so the
#: validation case's recoil minimum converges to d_min ≈ 1.97 (Richardson over 2.5e-4 / 1.6e-4 /
#: 1e-4), above the published 1.736–1.833. Released, with v_bound_factor = 4, the validation case
#: gives d_max / d_min / closest pair 2.254 / 1.747 / 0.519 Δx at Δx = 4e-4 and 2.286 / 1.718 /
#: 0.504 Δx at 2.5e-4 (over six 2.5e-4 runs d_min 1.686–1.733 and closest pair 0.494–0.516 Δx,
#: at the acceptance edges; 0.425 Δx at 1.6e-4; six perturbed runs at 2.5e-4 and 1.6e-4 give
#: d_min 1.700, s.d. 0.011, session 14), and the Re sweep has no bounce at Re = 2 and
#: rising bounces at Re = 1, 0.5, 0.2 ("Session 13"). `--set wall_suction=true --set
#: wall_adhesion=true --set wall_normal_ghost=mirror` restores the wall as is.
#: The wall passes read only the wall rows the drop reaches (`wall_row_window`, session 22):
#: at the largest spread the half drop reaches about 40 % of its wall's rows (|x| ≤ 3 d₀), so
#: windows of 25 % and 50 % of them cover the impact; the results are those of every row
#: to round-off.
DROP_SOLVER_DEFAULTS = {
    "wall_suction": False,
    "wall_adhesion": False,
    "wall_normal_ghost": "free",
    "shift_velocity": "relative",
    "wall_continuity": "wall",
    "artificial_stress": True,
    "artificial_viscosity": 0.3,
    "shift_anticlump": 0.2,
    "mirror_x": True,
    "wall_row_window": 0.5,
}


@dataclasses.dataclass
class DropResult:
    """A finished drop-impact run: options, scene, series d(T), h(T) (units of spec §6), the
    diagnostics summary, particle fields [n_save, n_fluid], monitors, Δt report and timing."""

    options: RunOptions
    scene: DropImpact
    T: np.ndarray  # save times in units of d₀/V
    spread: np.ndarray
    height: np.ndarray
    cluster_size: np.ndarray
    summary: dict
    contact_width: np.ndarray  # w(T), units of d₀ (`diagnostics.spread_and_height`)
    fields: (
        dict  # [n_save, n_fluid of the whole drop] (with mirror_x: the real half, then the images)
    )
    monitor: dict
    dt: float
    dt_info: dict
    n_steps: int
    warnings: list
    timing: dict
    solver_config: Any
    params: dict
    energies: dict


def _dtype(precision: str):
    import jax
    import jax.numpy as jnp

    if precision == "float64":
        if not jax.config.jax_enable_x64:
            jax.config.update("jax_enable_x64", True)
        return jnp.float64
    return jnp.float32


def choose_dt(opts: RunOptions, scene: DropImpact, h: float) -> tuple[float, dict]:
    """Δt bound and a report of the limits (spec §5)."""
    from .timestep import stable_dt

    eta0, lam = scene.eta0, scene.lam
    v_bound = opts.v_bound_factor * scene.impact_speed
    solver = {**DROP_SOLVER_DEFAULTS, **opts.solver}
    eps = float(solver.get("pair_repulsion", 0.0))
    from .config import SolverConfig

    r0 = float(solver.get("pair_repulsion_radius", SolverConfig.pair_repulsion_radius)) * scene.dx
    dt_lim, active, limits = stable_dt(
        h=h,
        rho0=scene.rho0,
        c=scene.c,
        eta0=eta0,
        beta=scene.beta,
        lam=lam,
        g=scene.g,
        v_bound=v_bound,
        repulsion=(eps, r0, scene.dx),
    )
    info = {"limits": limits, "active_limit": active, "v_bound": v_bound, "policy": str(opts.dt)}
    if opts.dt == "auto":
        dt = dt_lim
    elif opts.dt == "paper":
        dt = PAPER_DT
    else:
        dt = float(opts.dt)
    exceeded = [k for k, v in limits.items() if dt > v * (1 + 1e-9)]
    info["exceeded"] = exceeded
    return dt, info


_SIMULATORS: dict = {}


def simulator_for(cfg, n):
    """A cached `Simulator` per (config, N): repeated runs share compiled code."""
    from .integrator import Simulator

    key = (cfg, n)
    if key not in _SIMULATORS:
        _SIMULATORS[key] = Simulator(cfg, n)
    return _SIMULATORS[key]


def run_drop(
    opts: RunOptions, progress=None, *, checkpoint: str | None = None, resume: str | None = None
) -> DropResult:
    """Run one drop impact (validated first; see `RunOptions`).

    `checkpoint`: write the run in progress to this HDF5 file, flushed after every chunk, with a
    restart record (`io.ProgressFile`); an interrupted run leaves it readable. `resume`: go on
    from such a file (its stored configuration; `opts` is then ignored) and append to it.
    """
    from .integrator import Monitor
    from .io import ProgressFile, read_restart
    from .state import ParticleState
    from .timestep import steps_per_interval

    rst = None
    if resume is not None:
        rst = read_restart(resume)
        opts = rst["options"]
        checkpoint = resume
    opts.validate()
    scene = opts.drop()
    dtype = _dtype(opts.precision)
    solver = {**DROP_SOLVER_DEFAULTS, **opts.solver}
    cfg, st0 = scene.build(dtype, shifting=opts.shifting, **solver)
    prm = scene.params(dtype)

    dt_bound, dt_info = choose_dt(opts, scene, cfg.h)
    interval = opts.save_every * scene.time_scale
    nsp, dt = steps_per_interval(interval, dt_bound)
    n_saves = int(round(opts.t_end / opts.save_every))
    sim = simulator_for(cfg, st0.n)
    resume_arg = None
    st_start = st0
    if rst is not None:
        import jax.numpy as jnp

        if rst["steps_per_save"] != nsp or rst["dt"] != dt:
            raise ValueError(f"{resume}: its dt / steps per save do not match this version's")
        arrays = {k: jnp.asarray(v) for k, v in rst["state"].items()}
        if "drho" not in arrays and cfg.time_scheme == "end":
            # written before session 9 (no stored dρ/dt): the first-order step never reads it
            arrays["drho"] = jnp.zeros_like(arrays["rho"])
        for k, like in (("xc", "x"), ("yc", "y"), ("tc", "t")):
            # written before session 15 (no Kahan compensation terms): zero is a fresh start
            # of the compensated sums, exact in float64 (where they stay zero)
            arrays.setdefault(k, jnp.zeros_like(arrays[like]))
        missing = {f.name for f in dataclasses.fields(ParticleState)} - set(arrays)
        if missing:
            raise ValueError(
                f"{resume}: its restart state lacks {sorted(missing)} (written by an older "
                "version); run it again from the start"
            )
        st_start = ParticleState(**arrays)
        mon = Monitor(**{k: jnp.asarray(v) for k, v in rst["monitor"].items()})
        resume_arg = (st_start, mon, rst["saves_done"])
    writer = None
    on_chunk = on_start = None
    # with mirror symmetry the run holds one half; files, diagnostics and plots see the whole
    # drop (the real particles, then their images: symmetry.unfold)
    whole = symmetry.unfold if cfg.mirror_x else (lambda f: f)
    if checkpoint is not None:
        from .integrator import SAVED_FIELDS

        nf = cfg.n_fluid
        writer = ProgressFile(
            checkpoint,
            opts=opts,
            scene=scene,
            cfg=cfg,
            dt=dt,
            steps_per_save=nsp,
            n_saves=n_saves,
            first=whole({k: np.asarray(getattr(st0, k)[:nf]) for k in SAVED_FIELDS}),
            t0=float(st0.t),
            append=rst is not None,
        )

        def on_chunk(st, mon, snaps, mons, done, capacity):
            writer.chunk(st, mon, whole(snaps), mons, done, capacity)

        def on_start(st):
            writer.set_first(whole({k: np.asarray(getattr(st, k)[:nf]) for k in SAVED_FIELDS}))

    t0 = time.perf_counter()
    try:
        res = sim.simulate(
            st_start,
            prm,
            dt=dt,
            steps_per_save=nsp,
            n_saves=n_saves,
            v_bound=dt_info["v_bound"],
            chunk_saves=max(1, opts.chunk_steps // nsp) if opts.chunk_steps else None,
            progress=progress,
            resume=resume_arg,
            capacity=None if rst is None else rst["list_capacity"],
            on_chunk=on_chunk,
            on_start=on_start,
        )
    except BaseException as e:
        if writer is not None:  # an interruption stays resumable; a detected failure does not
            if not isinstance(e, KeyboardInterrupt):
                writer.f.attrs["status"] = f"failed: {e}"
            writer.close()
        raise
    if writer is not None:
        writer.close()
    res = res._replace(fields=whole(res.fields))
    if rst is not None:  # the saves before the interruption come from the file
        fields = {k: np.concatenate([rst["particles"][k], res.fields[k][1:]]) for k in res.fields}
        monitor = {k: np.concatenate([rst["monitor_rows"][k], res.monitor[k]]) for k in res.monitor}
        t_all = np.concatenate([rst["t"] * scene.time_scale, res.t[1:]])
        # the warning texts quote the maximum speed: take it over the whole run, not the resumed
        # part only (the sticky warning bits carry over; the monitor rows did not)
        from .integrator import warning_texts

        texts = warning_texts(
            int(np.bitwise_or.reduce(np.asarray(monitor["warn"]).astype(np.int64))),
            float(np.max(monitor["vmax"])),
            float(dt_info["v_bound"]),
            float(scene.c),
            dt=float(dt),
            h=cfg.h,
        )
        res = res._replace(
            fields=fields, monitor=monitor, t=t_all, n_steps=nsp * n_saves, warnings=texts
        )
    wall = time.perf_counter() - t0
    T = res.t / scene.time_scale
    spread, height, sizes, contact = diagnostics.spread_and_height(
        res.fields["x"], res.fields["y"], d0=scene.d0, dx=scene.dx, h=cfg.h
    )
    summ = diagnostics.summary(T, spread, height, dx=scene.dx, d0=scene.d0)
    summ.update(diagnostics.contact_summary(T, contact, summ["T_d_min"]))
    mon = res.monitor
    summ.update(monitor_summary(mon, scene), elastic_wave_speed_over_c=_ce_over_c(scene))
    timing = dict(res.timing, simulate_wall=wall)
    eta0, lam = scene.eta0, scene.lam
    en = diagnostics.energies(
        res.fields, rho0=scene.rho0, dx=scene.dx, g=scene.g, eta_p=(1 - scene.beta) * eta0, lam=lam
    )
    warnings = list(res.warnings)
    vmax = float(np.max(mon["vmax"]))
    if vmax > dt_info["v_bound"] and opts.dt == "auto" and dt_info["active_limit"] == "acoustic":
        # the bound is v_bound_factor × the impact speed and enters Δt through the acoustic
        # limit: say which factor covers this run
        need = math.ceil(10 * vmax / scene.impact_speed) / 10
        warnings.append(
            f"v_bound_factor = {opts.v_bound_factor:g} set the bound; --set v_bound_factor={need:g}"
            " would cover this run's speeds (a smaller automatic dt, more steps)"
        )
    if dt_info["exceeded"]:
        warnings.append(f"dt = {dt:.4g} s exceeds the stability limit(s) {dt_info['exceeded']}")
    dt_info.update(dt=dt, steps_per_save=nsp)
    return DropResult(
        options=opts,
        scene=scene,
        T=T,
        spread=spread,
        height=height,
        cluster_size=sizes,
        summary=summ,
        contact_width=contact,
        fields=res.fields,
        monitor=mon,
        dt=dt,
        dt_info=dt_info,
        n_steps=res.n_steps,
        warnings=warnings,
        timing=timing,
        solver_config=cfg,
        params={
            "eta0": eta0,
            "lam": lam,
            "eta_s": scene.beta * eta0,
            "eta_p": (1 - scene.beta) * eta0,
        },
        energies=en,
    )


def monitor_summary(mon: dict, scene: DropImpact) -> dict:
    """Run-wide extremes of a run's per-interval monitors (arrays [n_save − 1])."""
    return dict(
        min_pair_over_dx=float(mon["min_pair"].min() / scene.dx),
        max_mach=float(mon["vmax"].max() / scene.c),
        max_density_variation=float(mon["drho"].max()),
        min_det_A=float(mon["min_det"].min()),
    )


def _ce_over_c(scene: DropImpact) -> float:
    eta0, lam = scene.eta0, scene.lam
    eta_p = (1 - scene.beta) * eta0
    if lam <= 0 or eta_p <= 0:
        return 0.0
    return math.sqrt(eta_p / (scene.rho0 * lam)) / scene.c
