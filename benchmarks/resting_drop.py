"""A drop at rest (g = 0, no wall) and the free fall before impact (issue "Hydrostatic rest and a
resting drop"; physics-spec §4 "near-surface band [choice]").

    python benchmarks/resting_drop.py                     # Δx = 1e-3 m, rest to T = 4
    python benchmarks/resting_drop.py --dx 8e-4 --t-end 4
    python benchmarks/resting_drop.py --plot-only        # tables and figure from the JSON

(a) **Resting drop**: the fluid lattice of `DropImpact(...).lattice()` (a square lattice clipped to
the disc d₀ = 0.02 m), no wall particles (`SolverConfig(n_wall=0)`), v = 0, ρ = ρ₀, g = 0, the
validation fluid (Re = 5, Wi = 1, β = 0.1 with V = 1 m/s as the scale, c = 12.5 m/s) and the drop
scene's solver defaults (`drop_run.DROP_SOLVER_DEFAULTS`: relative shifting velocity,
anti-clumping R = 0.2, artificial stress and viscosity), with shifting on and off. That start is
an exact equilibrium of the discrete equations (p = c²(ρ − ρ₀) = 0, v = 0, so every rate is 0),
so the script also runs it with zero-mean random velocity perturbations of std `--noise` × V
per component (default 0.01 and 0.1), which make the particles move and the shifting act.
Measured per save: surface-flag count (against the lattice disc's perimeter: particles lacking
one of their 4, or one of their 8, lattice neighbours), flag changes since the previous save and
the particles that ever changed (and where they sit on the lattice), the area Σ m_i/ρ_i (drift from π d₀²/4 and from its initial value
N Δx²), the convex-hull area of the particle centres, max |v| (over the steps of each save
interval, the run's monitor) relative to V and c, the total momentum, the aspect ratio from the
second moments of the positions and the minimum fluid–fluid pair distance / Δx (monitor).

(b) **Free fall**: the drop scene itself (wall, g = 9.81 m/s², v₀ = 1 m/s, drop centre 2 d₀ above
the wall) until the lowest particle is still 2h + Δx above the top wall particle (time from
free-fall kinematics, rounded down to the save grid), with the near-surface band variants
`shift_band` ∈ {True, False} × `shift_velocity` ∈ {"relative", "absolute"}, shifting off, and
two checks with the δ-SPH density diffusion off. Measured: area drift, hull area, aspect ratio,
min pair / Δx, surface-flag count, the largest displacement of a particle from the rigid
free-fall motion (x_i(0) shifted by −(v₀t + gt²/2) ŷ), its RMS, the centre of mass against the
analytic fall, and max |v_i − v_rigid(t)|.

Writes ``<out-dir>/resting_drop.json`` and ``<out-dir>/resting_drop.png`` and prints markdown
tables. float64 throughout.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from vesph_jax.config import SolverConfig  # noqa: E402
from vesph_jax.drop_run import (  # noqa: E402
    DROP_SOLVER_DEFAULTS,
    RunOptions,
    choose_dt,
    simulator_for,
)
from vesph_jax.scenes.drop import DropImpact, lattice_neighbours  # noqa: E402
from vesph_jax.state import make_state  # noqa: E402
from vesph_jax.timestep import steps_per_interval  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
VALIDATION = dict(re=5.0, wi=1.0, beta=0.1)


def rest_variants(noises):
    """Resting-drop variants: (name, shifting, velocity-noise std / V)."""
    out = []
    for eps in [0.0, *noises]:
        tag = "rest" if eps == 0 else f"rest + noise {eps:g} V"
        out += [(f"{tag}, shifting on", True, eps), (f"{tag}, shifting off", False, eps)]
    return out


#: Free-fall variants: (name, shifting, solver overrides on top of DROP_SOLVER_DEFAULTS).
FALL_VARIANTS = [
    ("band, relative (scene default)", True, {"shift_band": True, "shift_velocity": "relative"}),
    ("band, absolute", True, {"shift_band": True, "shift_velocity": "absolute"}),
    ("no band, relative", True, {"shift_band": False, "shift_velocity": "relative"}),
    ("no band, absolute", True, {"shift_band": False, "shift_velocity": "absolute"}),
    ("shifting off", False, {}),
    ("shifting off, no density diffusion", False, {"density_diffusion": 0.0}),
    (
        "no band, absolute, no density diffusion",
        True,
        {"shift_band": False, "shift_velocity": "absolute", "density_diffusion": 0.0},
    ),
]


# ------------------------------------------------------------------------------------------
# set-ups
# ------------------------------------------------------------------------------------------


def resting_setup(dx, *, shifting, noise=0.0, seed=0, dtype=jnp.float64, **solver):
    """(scene, cfg, st0, prm) of the resting drop: the drop scene's fluid lattice, no wall,
    g = 0, zero velocity (plus a zero-mean random velocity of std `noise` × V per component)."""
    scene = DropImpact(dx=dx, g=0.0, **VALIDATION)
    (fx, fy), _ = scene.lattice()
    n = fx.size
    yc = scene.height * scene.d0
    half = 0.5 * scene.d0 + 10.0 * dx  # margins ≫ 2h + skin: no periodic images in jax-md
    opts = {**DROP_SOLVER_DEFAULTS, "mirror_x": False, **solver}  # a whole disc, built here
    cfg = SolverConfig(
        dx=dx,
        n_fluid=n,
        n_wall=0,
        box=(2.0 * half, 2.0 * half),
        origin=(-half, yc - half),
        free_surface=True,
        shifting=shifting,
        **opts,
    )
    vx = np.zeros(n)
    vy = np.zeros(n)
    if noise > 0:
        rng = np.random.default_rng(seed)
        vx = rng.normal(0.0, noise * scene.v0, n)
        vy = rng.normal(0.0, noise * scene.v0, n)
        vx -= vx.mean()
        vy -= vy.mean()
    st = make_state(fx, fy, vx, vy, np.full(n, scene.rho0), dtype=dtype)
    return scene, cfg, st, scene.params(dtype)


def fall_setup(dx, *, shifting, dtype=jnp.float64, **solver):
    """(scene, cfg, st0, prm) of the drop-impact scene (wall, gravity, v₀ = 1 m/s)."""
    scene = DropImpact(dx=dx, **VALIDATION)
    # the whole drop: `measure` reads the state's particles (a half drop would be half a disc)
    cfg, st = scene.build(
        dtype, shifting=shifting, **{**DROP_SOLVER_DEFAULTS, "mirror_x": False, **solver}
    )
    return scene, cfg, st, scene.params(dtype)


def fall_stop_time(scene, cfg, st0, margin_dx=1.0):
    """Time [s] at which the lowest fluid particle of a rigidly falling drop is 2h + margin above
    the top wall particle (no fluid–wall pair within the kernel support before it)."""
    nf = cfg.n_fluid
    y = np.asarray(st0.y)
    gap0 = y[:nf].min() - y[nf:].max()
    s = gap0 - cfg.r_cut - margin_dx * cfg.dx
    g, v0 = scene.g, scene.v0
    return (-v0 + math.sqrt(v0 * v0 + 2.0 * g * s)) / g if g > 0 else s / v0


def rigid_drop(scene, t):
    """Analytic free-fall displacement (downwards positive) v₀t + gt²/2 [m] and speed v₀ + gt."""
    return scene.v0 * t + 0.5 * scene.g * t * t, scene.v0 + scene.g * t


# ------------------------------------------------------------------------------------------
# measurements
# ------------------------------------------------------------------------------------------


def shape_metrics(x, y):
    """Aspect ratio √(λmax/λmin) of the position covariance and the convex-hull area [m²]."""
    from scipy.spatial import ConvexHull

    cov = np.cov(np.stack([x, y]))
    lam = np.linalg.eigvalsh(cov)
    hull = ConvexHull(np.stack([x, y], axis=1))
    return math.sqrt(lam[1] / lam[0]), float(hull.volume)  # 2-D hull "volume" is its area


def measure(res, scene, cfg, *, fall=False):
    """Per-save series of a run (index 0 the initial state)."""
    f = res.fields
    t = res.t
    dx, nf = cfg.dx, cfg.n_fluid
    m = scene.rho0 * cfg.area
    surf = f["surface"].astype(bool)  # index 0: the initialised state's flags
    n_surf = surf.sum(axis=1)
    changes = np.concatenate([[0], (surf[1:] != surf[:-1]).sum(axis=1)])
    ever = np.any(surf != surf[0][None], axis=0)
    area = (m / f["rho"]).sum(axis=1)
    aspect, hull = zip(*(shape_metrics(f["x"][k], f["y"][k]) for k in range(len(t))), strict=True)
    mon = res.monitor
    # monitors are per interval (extremes over its steps): index k ↔ the interval ending at save k
    min_pair = np.concatenate([[np.nan], mon["min_pair"] / dx])
    out = dict(
        T=(t / scene.time_scale).tolist(),
        n_surface=n_surf.tolist(),
        flag_changes=changes.tolist(),
        ever_flipped=int(ever.sum()),
        area_rel_initial=(area / area[0] - 1.0).tolist(),
        area_rel_disc=(area / (math.pi * scene.d0**2 / 4) - 1.0).tolist(),
        hull_rel_initial=(np.asarray(hull) / hull[0] - 1.0).tolist(),
        aspect=list(aspect),
        min_pair_over_dx=min_pair.tolist(),
        max_drho=np.concatenate([[0.0], mon["drho"]]).tolist(),
    )
    mass = m * nf
    if not fall:
        vmax = np.concatenate([[np.hypot(f["vx"][0], f["vy"][0]).max()], mon["vmax"]])
        out["vmax_over_V"] = (vmax / scene.v0).tolist()
        out["vmax_over_c"] = (vmax / scene.c).tolist()
        px = m * f["vx"].sum(axis=1)
        py = m * f["vy"].sum(axis=1)
        out["momentum_over_MV"] = (np.hypot(px, py) / (mass * scene.v0)).tolist()
        out["com_shift_over_dx"] = (
            np.hypot(f["x"].mean(1) - f["x"][0].mean(), f["y"].mean(1) - f["y"][0].mean()) / dx
        ).tolist()
    else:
        drop, speed = rigid_drop(scene, t)
        ex = f["x"] - f["x"][0][None]
        ey = f["y"] - (f["y"][0][None] - drop[:, None])
        dev = np.hypot(ex, ey)
        out["rigid_dev_max_over_dx"] = (dev.max(axis=1) / dx).tolist()
        out["rigid_dev_rms_over_dx"] = (np.sqrt((dev**2).mean(axis=1)) / dx).tolist()
        out["com_dev_over_dx"] = (ey.mean(axis=1) / dx).tolist()  # + above the analytic fall
        out["com_x_dev_over_dx"] = (ex.mean(axis=1) / dx).tolist()
        dv = np.hypot(f["vx"], f["vy"] + speed[:, None])
        out["vdev_max_over_V"] = (dv.max(axis=1) / scene.v0).tolist()
        out["vcom_dev_over_V"] = ((f["vy"].mean(axis=1) + speed) / scene.v0).tolist()
        out["fall_over_dx"] = (drop / dx).tolist()
        # the lowest fluid particle's gap to the top wall particle, in units of 2h
        nfw = np.asarray(res.final_state.y)[nf:]
        out["final_gap_over_2h"] = float((f["y"][-1].min() - nfw.max()) / cfg.r_cut)
    return out


# ------------------------------------------------------------------------------------------
# runs
# ------------------------------------------------------------------------------------------


def run_variant(setup, *, t_end_s, save_every_s, v_bound, dt_bound, fall):
    scene, cfg, st0, prm = setup
    t0 = time.perf_counter()
    nsp, dt = steps_per_interval(save_every_s, dt_bound)
    n_saves = max(1, int(round(t_end_s / save_every_s)))
    sim = simulator_for(cfg, st0.n)  # variants with the same config share compiled code
    res = sim.simulate(st0, prm, dt=dt, steps_per_save=nsp, n_saves=n_saves, v_bound=v_bound)
    flags0 = res.fields["surface"][0] != 0  # the initialised t0 state's flags
    wall = time.perf_counter() - t0
    out = measure(res, scene, cfg, fall=fall)
    nf = cfg.n_fluid
    fx, fy = np.asarray(st0.x)[:nf], np.asarray(st0.y)[:nf]
    has4, has8 = lattice_neighbours(fx, fy, cfg.dx, scene.height * scene.d0)
    lack4, lack8 = ~has4, ~has8
    surf = res.fields["surface"][1:] != 0
    flipped = np.any(surf != flags0[None], axis=0)
    out.update(
        # where the particles whose flag ever differed from t = 0 sit on the initial lattice
        flipped_lack4=int((flipped & lack4).sum()),
        flipped_corner=int((flipped & lack8 & ~lack4).sum()),
        flipped_interior=int((flipped & ~lack8).sum()),
        n_fluid=nf,
        n_wall=cfg.n_wall,
        dt=dt,
        steps_per_save=nsp,
        n_steps=res.n_steps,
        lattice_lack4=int(lack4.sum()),
        lattice_lack8=int(lack8.sum()),
        flags0_cover_lack4=bool(np.all(flags0[lack4])),
        flags0_within_lack8=bool(not np.any(flags0[~lack8])),
        final_flags_equal_initial=bool(np.array_equal(res.fields["surface"][-1] != 0, flags0)),
        warnings=list(res.warnings),
        wall_s=wall,
        timing=res.timing,
        solver={
            k: getattr(cfg, k)
            for k in (
                "shifting",
                "shift_band",
                "shift_velocity",
                "shift_anticlump",
                "shift_cap",
                "density_diffusion",
                "artificial_stress",
                "artificial_viscosity",
            )
        },
    )
    return out


def _flipped(r):
    """Particles whose flag ever changed: total (initial perimeter / staircase corner / interior)."""
    return (
        f"{r['ever_flipped']} ({r['flipped_lack4']}/{r['flipped_corner']}/{r['flipped_interior']})"
    )


def summarise_rest(name, r):
    a = np.asarray
    return dict(
        variant=name,
        N=r["n_fluid"],
        flags=f"{r['n_surface'][0]} → {min(r['n_surface'])}–{max(r['n_surface'])}",
        perimeter=f"{r['lattice_lack4']} / {r['lattice_lack8']}",
        changes=f"{sum(r['flag_changes'])} ({max(r['flag_changes'])})",
        ever=_flipped(r),
        area_disc=f"{r['area_rel_disc'][0]:+.3e} → {r['area_rel_disc'][-1]:+.3e}",
        area_init=f"{np.abs(a(r['area_rel_initial'])).max():.2e}",
        hull=f"{np.abs(a(r['hull_rel_initial'])).max():.2e}",
        vmax=f"{max(r['vmax_over_V'][1:]):.2e} / {r['vmax_over_V'][-1]:.2e}",
        vmax_c=f"{max(r['vmax_over_c'][1:]):.2e}",
        mom=f"{max(r['momentum_over_MV']):.1e}",
        aspect=f"{max(r['aspect']):.6f}",
        min_pair=f"{np.nanmin(a(r['min_pair_over_dx'])):.4f}",
        wall=f"{r['wall_s']:.0f}",
    )


def summarise_fall(name, r):
    a = np.asarray
    return dict(
        variant=name,
        flags=f"{r['n_surface'][0]} → {r['n_surface'][-1]} ({min(r['n_surface'])}–{max(r['n_surface'])})",
        changes=f"{sum(r['flag_changes'])}",
        ever=_flipped(r),
        area_init=f"{r['area_rel_initial'][-1]:+.2e}",
        hull=f"{r['hull_rel_initial'][-1]:+.2e}",
        aspect=f"{r['aspect'][-1]:.5f}",
        min_pair=f"{np.nanmin(a(r['min_pair_over_dx'])):.4f}",
        dev_max=f"{max(r['rigid_dev_max_over_dx']):.2e}",
        dev_rms=f"{r['rigid_dev_rms_over_dx'][-1]:.2e}",
        com=f"{r['com_dev_over_dx'][-1]:+.2e}",
        vdev=f"{max(r['vdev_max_over_V']):.2e}",
        drho=f"{max(r['max_drho']):.1e}",
        wall=f"{r['wall_s']:.0f}",
    )


REST_COLS = [
    ("variant", "variant"),
    ("N", "N"),
    ("flags", "surface flags t=0 → min–max"),
    ("perimeter", "lattice perimeter (lack 4 / lack 8)"),
    ("changes", "flag changes total (max per save)"),
    ("ever", "particles ever flipped (lack 4 / corner / interior)"),
    ("area_disc", "Σm/ρ vs πd₀²/4: t=0 → end"),
    ("area_init", "max |Σm/ρ drift| vs t=0"),
    ("hull", "max |hull-area drift|"),
    ("vmax", "max |v|/V (run / last interval)"),
    ("vmax_c", "max |v|/c"),
    ("mom", "max |P|/(MV)"),
    ("aspect", "max aspect ratio"),
    ("min_pair", "min pair/Δx"),
    ("wall", "wall s"),
]
FALL_COLS = [
    ("variant", "variant"),
    ("flags", "surface flags t=0 → end (min–max)"),
    ("changes", "flag changes total"),
    ("ever", "particles ever flipped (lack 4 / corner / interior)"),
    ("area_init", "Σm/ρ drift at end"),
    ("hull", "hull-area drift at end"),
    ("aspect", "aspect ratio at end"),
    ("min_pair", "min pair/Δx"),
    ("dev_max", "max |x − x_rigid|/Δx"),
    ("dev_rms", "RMS |x − x_rigid|/Δx at end"),
    ("com", "y_com − analytic, /Δx, at end"),
    ("vdev", "max |v − v_rigid|/V"),
    ("drho", "max |ρ/ρ₀−1|"),
    ("wall", "wall s"),
]


def table(rows, cols):
    """A markdown table (a "|" inside a cell is escaped)."""

    def cell(v):
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cell(h) for _, h in cols) + " |", "|" + " --- |" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(cell(r[k]) for k, _ in cols) + " |")
    return "\n".join(lines)


def plot(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("area_rel_initial", "Σ m/ρ / initial − 1", "linear"),
        ("hull_rel_initial", "hull area / initial − 1", "linear"),
        ("n_surface", "surface-flag count", "linear"),
        (None, "max |v|/V (rest) | max |v − v_rigid|/V (fall)", "symlog"),
        ("min_pair_over_dx", "min pair distance / Δx", "linear"),
        (None, "com shift / Δx (rest) | max |x − x_rigid|/Δx (fall)", "symlog"),
    ]
    fig, axes = plt.subplots(2, len(panels), figsize=(4.2 * len(panels), 7.5), squeeze=False)
    for row, (key, fall) in enumerate((("rest", False), ("fall", True))):
        for name, r in data[key]["variants"].items():
            T = np.asarray(r["T"])
            for col, (k, label, scale) in enumerate(panels):
                ax = axes[row, col]
                if col == 3:
                    y = r["vdev_max_over_V"] if fall else r["vmax_over_V"]
                elif col == 5:
                    y = r["rigid_dev_max_over_dx"] if fall else r["com_shift_over_dx"]
                else:
                    y = r[k]
                ax.plot(T, np.asarray(y, float), label=name, lw=1.2)
                if scale == "symlog":
                    ax.set_yscale("symlog", linthresh=1e-12)
                ax.set_title(label, fontsize=9)
                ax.set_xlabel("T = t V / d₀")
        axes[row, 0].set_ylabel("resting drop (g = 0, no wall)" if not fall else "free fall")
        axes[row, -1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle(
        f"Resting drop and free fall, Δx = {data['dx']:g} m, Re = 5, Wi = 1, β = 0.1", fontsize=11
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=1e-3, help="particle spacing [m]")
    ap.add_argument("--t-end", type=float, default=4.0, help="resting-drop end time, d₀/V units")
    ap.add_argument("--save-every", type=float, default=0.02, help="save interval, d₀/V units")
    ap.add_argument(
        "--noise", type=float, nargs="*", default=[0.01, 0.1], help="velocity-noise std / V"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parts", nargs="*", default=["rest", "fall"], choices=["rest", "fall"])
    ap.add_argument("--out-dir", type=Path, default=RESULTS)
    ap.add_argument("--plot-only", action="store_true", help="figure from <out-dir>'s JSON")
    args = ap.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    if args.plot_only:
        data = json.loads((args.out_dir / "resting_drop.json").read_text())
        for part in ("rest", "fall"):
            if part in data:
                print(data[part]["table"], end="\n\n")
        plot(data, args.out_dir / "resting_drop.png")
        return
    cmd = "python benchmarks/resting_drop.py " + " ".join(sys.argv[1:] if argv is None else argv)
    data = dict(command=cmd.strip(), dx=args.dx, noise=args.noise, seed=args.seed, **VALIDATION)
    d0_over_v = DropImpact().time_scale
    save_s = args.save_every * d0_over_v

    if "rest" in args.parts:
        scene = DropImpact(dx=args.dx, g=0.0, **VALIDATION)
        opts = RunOptions(dx=args.dx, **VALIDATION, scene={"g": 0.0})
        h = 1.5 * args.dx
        dt_bound, dt_info = choose_dt(opts, scene, h)
        rest = {}
        rows = []
        variants = rest_variants(args.noise)
        for name, shifting, eps in variants:
            setup = resting_setup(args.dx, shifting=shifting, noise=eps, seed=args.seed)
            r = run_variant(
                setup,
                t_end_s=args.t_end * d0_over_v,
                save_every_s=save_s,
                v_bound=dt_info["v_bound"],
                dt_bound=dt_bound,
                fall=False,
            )
            rest[name] = r
            rows.append(summarise_rest(name, r))
            print(f"[rest] {name}: {r['wall_s']:.1f} s, {r['n_steps']} steps", flush=True)
        data["rest"] = dict(
            t_end=args.t_end, dt_info=dt_info, variants=rest, table=table(rows, REST_COLS)
        )
        print(
            f"\n### Resting drop: Δx = {args.dx:g} m, g = 0, no wall, T = {args.t_end:g}, "
            f"Δt = {rest[variants[0][0]]['dt']:.4g} s ({dt_info['active_limit']})\n"
        )
        print(data["rest"]["table"], flush=True)

    if "fall" in args.parts:
        scene, cfg, st0, _ = fall_setup(args.dx, shifting=True)
        t_stop = fall_stop_time(scene, cfg, st0)
        T_stop = math.floor(t_stop / d0_over_v / args.save_every + 1e-9) * args.save_every
        opts = RunOptions(dx=args.dx, **VALIDATION)
        dt_bound, dt_info = choose_dt(opts, scene, cfg.h)
        fall = {}
        rows = []
        for name, shifting, solver in FALL_VARIANTS:
            setup = fall_setup(args.dx, shifting=shifting, **solver)
            r = run_variant(
                setup,
                t_end_s=T_stop * d0_over_v,
                save_every_s=save_s,
                v_bound=dt_info["v_bound"],
                dt_bound=dt_bound,
                fall=True,
            )
            fall[name] = r
            rows.append(summarise_fall(name, r))
            print(f"[fall] {name}: {r['wall_s']:.1f} s, {r['n_steps']} steps", flush=True)
        first = fall[FALL_VARIANTS[0][0]]
        data["fall"] = dict(
            t_end=T_stop,
            t_stop_kinematic=t_stop / d0_over_v,
            dt_info=dt_info,
            variants=fall,
            table=table(rows, FALL_COLS),
        )
        print(
            f"\n### Free fall: Δx = {args.dx:g} m, T = 0 → {T_stop:g} (contact-free until "
            f"T = {t_stop / d0_over_v:.3f}), fall {first['fall_over_dx'][-1]:.2f} Δx, "
            f"final gap {first['final_gap_over_2h']:.2f} × 2h, Δt = {first['dt']:.4g} s\n"
        )
        print(data["fall"]["table"], flush=True)

    out = args.out_dir / "resting_drop.json"
    out.write_text(json.dumps(data, default=float))
    if "rest" in data and "fall" in data:
        plot(data, args.out_dir / "resting_drop.png")
    print(f"\nwrote {out}", flush=True)


if __name__ == "__main__":
    main()
