"""A one-page PNG of a drop-impact run (from the HDF5 file of `vesph_jax.io.write_run`).

matplotlib is imported inside the functions (Agg backend), so importing this module is cheap.
"""

from __future__ import annotations

import math

import numpy as np

#: Literature values of the validation case Re = 5, Wi = 1, β = 0.1 (2D planar Oldroyd-B drop):
#: maximum spreading width and minimum width after recoil, in units of d₀.
LITERATURE = {
    "d_max": {
        "paper (Xu & Zhou 2024)": 2.195,
        "Fang et al. 2006": 2.275,
        "Oishi et al. 2012": 2.206,
    },
    "d_min": {
        "paper (Xu & Zhou 2024)": 1.736,
        "Fang et al. 2006": 1.751,
        "Oishi et al. 2012": 1.833,
    },
}

#: (Re, Wi, beta) of the validation case.
VALIDATION_CASE = (5.0, 1.0, 0.1)

#: The paper's maximum bounce heights h_max / d₀ (Xu & Zhou 2024, as listed in physics-spec §7),
#: keyed by (Re, Wi, β); `None` where the paper reports no bounce. The Re series is at Wi = 1,
#: β = 0.1; the β series at Re = 0.2, Wi = 1 (its β = 0.1 value, 0.161, is the paper's other
#: figure of the same case, which the Re series gives as 0.162).
LITERATURE_H_MAX = {
    (2.0, 1.0, 0.1): None,
    (1.0, 1.0, 0.1): 0.077,
    (0.5, 1.0, 0.1): 0.120,
    (0.2, 1.0, 0.1): 0.162,
    (0.2, 1.0, 0.4): None,
    (0.2, 1.0, 0.2): 0.027,
    (0.2, 1.0, 0.05): 0.356,
    (0.2, 1.0, 0.02): 0.595,
    (0.2, 1.0, 0.01): 0.734,
    (0.2, 1.0, 0.0): 0.872,
}

#: The paper's snapshot times of the validation case (physics-spec §7): spreading just after
#: impact, the recoil between T = 2.55 and 3.85, slow re-spreading by T = 5.
PAPER_SNAPSHOT_TIMES = (1.5, 2.55, 3.85, 5.0)

#: The time of the paper's snapshots of the bouncing drops (Wi = 1, β = 0.1, Re ≤ 2).
PAPER_BOUNCE_TIME = 3.25

#: Colour-bar labels of the fields a snapshot or an animation can be coloured by.
FIELD_LABELS = {
    "txx": r"$\tau_{xx}$ [Pa]",
    "txy": r"$\tau_{xy}$ [Pa]",
    "tyy": r"$\tau_{yy}$ [Pa]",
    "p": r"$p$ [Pa]",
    "speed": r"$|v|$ [m/s]",
    "surface": "free-surface flag",
    "rho": r"$\rho$ [kg/m$^3$]",
    "vx": r"$v_x$ [m/s]",
    "vy": r"$v_y$ [m/s]",
}

#: Fields a snapshot or an animation can be coloured by.
COLOUR_FIELDS = tuple(FIELD_LABELS)

#: The older name of `FIELD_LABELS`.
STRESS_LABELS = FIELD_LABELS

_LINESTYLES = ["--", ":", "-."]


def is_validation_case(re: float, wi: float, beta: float) -> bool:
    """True when (Re, Wi, β) is the validation case (5, 1, 0.1)."""
    return all(
        math.isclose(float(a), b, rel_tol=1e-9, abs_tol=1e-12)
        for a, b in zip((re, wi, beta), VALIDATION_CASE, strict=True)
    )


def literature_h_max(re: float, wi: float, beta: float):
    """The paper's h_max / d₀ for (Re, Wi, β) from `LITERATURE_H_MAX`: a float, `None` where
    the paper reports no bounce, or `False` when the paper does not give this case."""
    for key, val in LITERATURE_H_MAX.items():
        if all(
            math.isclose(float(a), b, rel_tol=1e-9, abs_tol=1e-12)
            for a, b in zip((re, wi, beta), key, strict=True)
        ):
            return val
    return False


def _nearest_saves(T: np.ndarray, times) -> list[int]:
    """Index of the saved time nearest to each of `times`. A time more than one save interval
    outside the saved range is an error (the nearest snapshot would be a different stage of
    the impact)."""
    step = float(np.median(np.diff(T))) if T.size > 1 else 0.0
    out = []
    for t in times:
        t = float(t)
        if not math.isfinite(t) or t < T[0] - step or t > T[-1] + step:
            raise ValueError(
                f"snapshot time T = {t:g} is outside the saved times [{T[0]:g}, {T[-1]:g}]"
            )
        out.append(int(np.argmin(np.abs(T - t))))
    return out


def _snapshot_indices(T: np.ndarray, times, n: int = 4) -> list[int]:
    """`_nearest_saves` of `times` (default: `n` spread over the run), in order and without
    duplicates."""
    if times is None:
        times = np.linspace(T[0], T[-1], min(n, T.size))
    return list(dict.fromkeys(_nearest_saves(T, times)))


def _field_values(par, field: str) -> np.ndarray:
    """[n_save, n] values of `field` from the particle arrays `par` (a dict, or a run file's
    /particles group)."""
    if field not in FIELD_LABELS:
        raise ValueError(f"field must be one of {COLOUR_FIELDS}, got {field!r}")
    if field == "speed":
        return np.hypot(np.asarray(par["vx"]), np.asarray(par["vy"]))
    return np.asarray(par[field])


def _norm_cmap(field: str, sel: np.ndarray):
    """One colour scale for every panel: the flag in two colours; a signed field on a
    diverging map symmetric about 0; otherwise the 1st–99th percentile on viridis."""
    from matplotlib import colors

    if field == "surface":
        return colors.BoundaryNorm([-0.5, 0.5, 1.5], 2), colors.ListedColormap(["0.7", "C3"])
    sel = sel[np.isfinite(sel)]
    if sel.size == 0:
        return colors.Normalize(0.0, 1.0), "viridis"
    lim = float(np.percentile(np.abs(sel), 99.0))
    lim = lim if lim > 0 else 1.0
    lo = float(np.percentile(sel, 1.0))
    if lo < -0.05 * lim:
        return colors.Normalize(-lim, lim), "RdBu_r"
    hi = float(np.percentile(sel, 99.0))
    lo = min(lo, 0.0) if field not in ("rho",) else lo
    return colors.Normalize(lo, hi if hi > lo else lo + 1.0), "viridis"


def _snapshot_row(axs, T, x, y, val, snaps, norm, cmap, half, ybot, ytop):
    """Draw one row of drop shapes (particles coloured by `val`) at the saved indices `snaps`."""
    sc = None
    for ax, k in zip(axs, snaps, strict=False):
        ax.set_xlim(-half, half)
        ax.set_ylim(ybot, ytop)
        ax.set_aspect("equal", adjustable="box")
        ax.axhspan(ybot, 0.0, color="0.75", zorder=0)
        ax.set_title(f"T = {T[k]:.2f}", fontsize=10)
        sc = ax.scatter(
            x[k], y[k], c=val[k], s=1.0, norm=norm, cmap=cmap, linewidths=0, rasterized=True
        )
    return sc


def _particle_sized(fig, axs, half: float, dx_over_d0) -> None:
    """Marker size ≈ one particle's area; needs the final axes size."""
    fig.canvas.draw()
    for ax, dxd in zip(axs, dx_over_d0, strict=True):
        bbox = ax.get_window_extent()
        pts_per_unit = bbox.width / (2 * half) * 72.0 / fig.dpi
        for coll in ax.collections:
            if hasattr(coll, "set_sizes") and coll.get_array() is not None:
                coll.set_sizes([max((dxd * pts_per_unit) ** 2, 0.05)])


def _colourbar(fig_or_sub, sc, axs, field: str) -> None:
    if sc is None:
        return
    cb = fig_or_sub.colorbar(
        sc, ax=list(axs), shrink=0.8, pad=0.01, extend="neither" if field == "surface" else "both"
    )
    if field == "surface":
        cb.set_ticks([0, 1], labels=["interior", "surface"])
    cb.set_label(FIELD_LABELS[field])


def _run_meta(run: dict, path) -> dict:
    """d0, dx, re, wi, beta of a run file: root attributes of a finished run, the stored
    configuration (`config_toml`) of a run in progress."""
    at = run["attrs"]
    if all(k in at for k in ("d0", "dx", "re", "wi", "beta")):
        return {k: float(at[k]) for k in ("d0", "dx", "re", "wi", "beta")}
    from . import runfile

    text = at.get("config_toml")
    if text is None:
        raise ValueError(f"{path}: neither run attributes nor a stored configuration")
    text = text.decode() if isinstance(text, bytes) else str(text)
    opts = runfile.options_from(*runfile.stored_configuration(text, str(path)))
    scene = opts.drop()
    return {"d0": scene.d0, "dx": scene.dx, "re": opts.re, "wi": opts.wi, "beta": opts.beta}


def plot_run(
    h5_path,
    png_path,
    field: str = "txx",
    times=None,
    dpi: int = 130,
    *,
    stress: str | None = None,
) -> str:
    """Write a PNG with d(T), h(T) and particle snapshots coloured by `field`.

    d(T) carries the published d_max and d_min of the validation case (`LITERATURE`), h(T) the
    paper's h_max where physics-spec §7 lists this (Re, Wi, β) (`LITERATURE_H_MAX`).

    Args:
        h5_path: file written by `vesph_jax.io.write_run`.
        png_path: output PNG.
        field: one of `COLOUR_FIELDS` (τ components and p in Pa, speed |v| and v components in
            m/s, ρ in kg/m³, the free-surface flag); one colour scale for all snapshots.
        times: snapshot times in units of d₀/V (nearest saved times are shown); default 4 times
            evenly spaced over the run. A time outside the saved range is a `ValueError`.
        stress: the older name of `field`.
    Returns the PNG path.
    """
    if stress is not None:
        field = stress
    if field not in FIELD_LABELS:
        raise ValueError(f"field must be one of {COLOUR_FIELDS}, got {field!r}")
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .io import read_run

    run = read_run(h5_path)
    at, summ, ser, par = run["attrs"], run["summary"], run["series"], run["particles"]
    if not summ:
        raise ValueError(
            f"{h5_path} is a run in progress (no diagnostics yet): finish it with "
            "`vesph run --resume`, or look at it with `vesph shapes` or `vesph animate`"
        )
    T = np.asarray(ser["T"])
    Tp = np.asarray(par["T"]) if "T" in par else T
    d0, dx = float(at["d0"]), float(at["dx"])
    re, wi, beta = float(at["re"]), float(at["wi"]), float(at["beta"])
    snaps = _snapshot_indices(Tp, times)

    x, y = par["x"] / d0, par["y"] / d0
    xs = np.concatenate([x[k][np.isfinite(x[k])] for k in snaps])
    ys = np.concatenate([y[k][np.isfinite(y[k])] for k in snaps])
    half = max(float(np.max(np.abs(xs))), 0.5) + 0.15
    ytop = float(np.max(ys)) + 0.15
    ybot = -0.15
    # figure size: the snapshot row keeps equal aspect without large empty margins
    width, top_h = 13.0, 3.7
    panel_w = (width - 1.3) / max(len(snaps), 1)
    snap_h = min(max(panel_w * (ytop - ybot) / (2 * half) + 0.9, 2.2), 6.0)
    fig = plt.figure(figsize=(width, top_h + snap_h), layout="constrained")
    sub = fig.subfigures(2, 1, height_ratios=[top_h, snap_h])
    ax_d, ax_h = sub[0].subplots(1, 2)

    # d(T) ------------------------------------------------------------------------------------
    ax_d.plot(T, ser["spread"], "-", color="C0", lw=1.6, label="this run")
    if "contact_width" in ser:  # files of older versions lack it
        ax_d.plot(T, ser["contact_width"], ":", color="C0", lw=1.2, label="contact width w(T)")
    if np.isfinite(summ.get("d_max", np.nan)):
        ax_d.plot(summ["T_d_max"], summ["d_max"], "o", color="C0", ms=5)
        ax_d.annotate(
            f"{summ['d_max']:.3f}",
            (summ["T_d_max"], summ["d_max"]),
            textcoords="offset points",
            xytext=(4, 4),
            fontsize=8,
            color="C0",
        )
    if np.isfinite(summ.get("d_min", np.nan)):
        ax_d.plot(summ["T_d_min"], summ["d_min"], "s", color="C0", ms=5)
        ax_d.annotate(
            f"{summ['d_min']:.3f}",
            (summ["T_d_min"], summ["d_min"]),
            textcoords="offset points",
            xytext=(4, -11),
            fontsize=8,
            color="C0",
        )
    if is_validation_case(re, wi, beta):
        for what, colour, label in (("d_max", "C3", "max spread"), ("d_min", "C2", "min width")):
            for ls, (src, val) in zip(_LINESTYLES, LITERATURE[what].items(), strict=True):
                ax_d.axhline(
                    val, color=colour, ls=ls, lw=1.0, alpha=0.8, label=f"{label}: {src} {val:.3f}"
                )
    ax_d.set_xlabel(r"$T = tV/d_0$")
    ax_d.set_ylabel(r"spreading width $d/d_0$")
    ax_d.set_title("spreading width d(T) (largest cluster)")
    ax_d.grid(alpha=0.3)
    ax_d.legend(fontsize=7, loc="best")

    # h(T) ------------------------------------------------------------------------------------
    thr = float(summ.get("bounce_threshold", 0.5 * dx / d0))
    ax_h.plot(T, ser["height"], "-", color="C1", lw=1.6, label="this run")
    ax_h.axhline(
        thr, color="0.4", ls=":", lw=1.0, label=rf"bounce threshold $\Delta x/2d_0$ = {thr:.3g}"
    )
    lit_h = literature_h_max(re, wi, beta)
    if lit_h is None:
        ax_h.plot([], [], " ", label="paper (Xu & Zhou 2024): no bounce")
    elif lit_h is not False:
        ax_h.axhline(
            lit_h, color="C3", ls="--", lw=1.0, label=f"paper (Xu & Zhou 2024) h_max {lit_h:.3f}"
        )
    tc = summ.get("T_contact", np.nan)
    if np.isfinite(tc):
        ax_h.axvline(tc, color="0.6", ls="--", lw=0.8, label=f"first contact T = {tc:.2f}")
        if np.isfinite(summ.get("T_h_max", np.nan)):
            ax_h.plot(summ["T_h_max"], summ["h_max"], "o", color="C1", ms=5)
    ax_h.set_xlabel(r"$T = tV/d_0$")
    ax_h.set_ylabel(r"bounce height $h/d_0$")
    bounce = "bounce" if summ.get("bounce") else "no bounce"
    ax_h.set_title(f"bounce height h(T): h_max = {summ.get('h_max', float('nan')):.3g} ({bounce})")
    ax_h.grid(alpha=0.3)
    ax_h.legend(fontsize=7, loc="best")

    # snapshots -------------------------------------------------------------------------------
    val = _field_values(par, field)
    sel = np.concatenate([val[k][np.isfinite(val[k])] for k in snaps])
    norm, cmap = _norm_cmap(field, sel)
    axs = np.atleast_1d(sub[1].subplots(1, max(len(snaps), 1), sharey=True))
    sc = _snapshot_row(axs, Tp, x, y, val, snaps, norm, cmap, half, ybot, ytop)
    for ax in axs:
        ax.set_xlabel(r"$x/d_0$")
    axs[0].set_ylabel(r"$y/d_0$")
    _colourbar(sub[1], sc, axs, field)
    _particle_sized(fig, axs, half, [dx / d0] * len(axs))

    prec = at.get("precision", "")
    shifting = "shifting" if at.get("shifting", True) else "no shifting"
    fig.suptitle(
        rf"Oldroyd-B drop impact: Re = {re:g}, Wi = {wi:g}, $\beta$ = {beta:g}, "
        rf"$\Delta x$ = {dx:g} m ($d_0/\Delta x$ = {d0 / dx:.0f}), {prec}, {shifting}, "
        rf"$\Delta t$ = {float(at['dt']):.3g} s",
        fontsize=11,
    )
    fig.savefig(png_path, dpi=dpi)
    plt.close(fig)
    return str(png_path)


def plot_shapes(h5_paths, png_path, times=None, field: str = "txx", dpi: int = 130) -> str:
    """A panel figure of drop shapes like the paper's figs. 1 and 3: one row per run file, one
    column per time, particles coloured by `field` on one common scale, equal axes.

    Args:
        h5_paths: one or more files written by `vesph_jax.io.write_run` (e.g. the validation
            case, or the Re series Re = 2, 1, 0.5, 0.2 for the bouncing drops).
        png_path: output PNG.
        times: snapshot times T = tV/d₀ (the nearest saved time is drawn and its T printed over
            the panel). Default: `PAPER_SNAPSHOT_TIMES` (1.5, 2.55, 3.85, 5) when every run
            reaches T = 5, else 4 times spread over the shortest run. A time outside a run's
            saved range is a `ValueError`.
        field: one of `COLOUR_FIELDS`.
    Returns the PNG path.
    """
    if isinstance(h5_paths, (str, bytes)) or not hasattr(h5_paths, "__iter__"):
        h5_paths = [h5_paths]
    h5_paths = list(h5_paths)
    if not h5_paths:
        raise ValueError("h5_paths: give at least one run file")
    if field not in FIELD_LABELS:
        raise ValueError(f"field must be one of {COLOUR_FIELDS}, got {field!r}")
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .io import read_run

    rows = []
    for path in h5_paths:
        run = read_run(path)
        par, meta = run["particles"], _run_meta(run, path)
        d0 = meta["d0"]
        Tp = np.asarray(par["T"]) if "T" in par else np.asarray(run["series"]["T"])
        rows.append(
            {
                "T": Tp,
                "x": par["x"] / d0,
                "y": par["y"] / d0,
                "val": _field_values(par, field),
                "dxd": meta["dx"] / d0,
                "label": (
                    rf"Re = {meta['re']:g}, Wi = {meta['wi']:g}, $\beta$ = {meta['beta']:g}"
                    + ("" if run["summary"] else " (in progress)")
                ),
            }
        )
    if times is None:
        t_last = min(float(r["T"][-1]) for r in rows)
        times = (
            PAPER_SNAPSHOT_TIMES
            if t_last >= PAPER_SNAPSHOT_TIMES[-1]
            else np.linspace(min(float(r["T"][0]) for r in rows), t_last, 4)
        )
    times = [float(t) for t in times]
    for r in rows:  # every row has a column per time (no de-duplication): the panels align
        r["snaps"] = _nearest_saves(r["T"], times)
    xs = np.concatenate([r["x"][k][np.isfinite(r["x"][k])] for r in rows for k in r["snaps"]])
    ys = np.concatenate([r["y"][k][np.isfinite(r["y"][k])] for r in rows for k in r["snaps"]])
    vs = np.concatenate([r["val"][k][np.isfinite(r["val"][k])] for r in rows for k in r["snaps"]])
    half = max(float(np.max(np.abs(xs))), 0.5) + 0.15
    ytop, ybot = float(np.max(ys)) + 0.15, -0.15
    norm, cmap = _norm_cmap(field, vs)

    ncol, nrow = len(times), len(rows)
    width = min(3.2 * ncol + 1.5, 16.0)
    panel_h = (width - 1.5) / ncol * (ytop - ybot) / (2 * half) + 0.55
    fig, axs = plt.subplots(
        nrow,
        ncol,
        figsize=(width, min(panel_h * nrow + 0.6, 22.0)),
        sharex=True,
        sharey=True,
        squeeze=False,
        layout="constrained",
    )
    sc = None
    for i, r in enumerate(rows):
        sc = (
            _snapshot_row(
                axs[i], r["T"], r["x"], r["y"], r["val"], r["snaps"], norm, cmap, half, ybot, ytop
            )
            or sc
        )
        axs[i, 0].set_ylabel(r["label"] + "\n" + r"$y/d_0$", fontsize=9)
    for ax in axs[-1]:
        ax.set_xlabel(r"$x/d_0$")
    _colourbar(fig, sc, axs.ravel(), field)
    _particle_sized(fig, axs.ravel(), half, [r["dxd"] for r in rows for _ in range(ncol)])
    fig.savefig(png_path, dpi=dpi)
    plt.close(fig)
    return str(png_path)


def plot_sweep(h5_path, png_path) -> str:
    """PNG of a sweep file: h(T) and d(T) of every member, and h_max against the varied
    parameter(s) (Wi on the x axis when it varies, else β, else Re)."""
    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(h5_path, "r") as f:
        T = f["series/T"][()]
        d = f["series/spread"][()]
        h = f["series/height"][()]
        mem = {k: f["members"][k][()] for k in f["members"]}
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.2))
    labels = [
        f"Re={r:g} Wi={w:g} β={b:g}"
        for r, w, b in zip(mem["re"], mem["wi"], mem["beta"], strict=True)
    ]
    for k, lab in enumerate(labels):
        axs[0].plot(T, d[k], lw=1, label=lab if len(labels) <= 12 else None)
        axs[1].plot(T, h[k], lw=1)
    axs[0].set(xlabel="T = tV/d0", ylabel="d/d0", title="spreading width")
    axs[1].set(xlabel="T = tV/d0", ylabel="h/d0", title="bounce height")
    if len(labels) <= 12:
        axs[0].legend(fontsize=7)
    varied = [k for k in ("wi", "beta", "re") if np.unique(mem[k]).size > 1]
    xkey = varied[0] if varied else "wi"
    groups = [k for k in ("re", "wi", "beta") if k != xkey]
    keys = sorted({tuple(mem[g][i] for g in groups) for i in range(len(labels))})
    for key in keys:
        sel = np.all([mem[g] == v for g, v in zip(groups, key, strict=True)], axis=0)
        order = np.argsort(mem[xkey][sel])
        axs[2].plot(
            mem[xkey][sel][order],
            mem["h_max"][sel][order],
            "o-",
            label=", ".join(f"{g}={v:g}" for g, v in zip(groups, key, strict=True)),
        )
    if xkey in ("wi", "re") and np.all(mem[xkey] > 0):
        axs[2].set_xscale("log")
    axs[2].set(xlabel=xkey, ylabel="h_max/d0", title="maximum bounce height")
    axs[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return str(png_path)


def animate_run(h5_path, out_path, field: str = "txx", fps: int = 12, dpi: int = 90) -> str:
    """Animation of a run file's particles coloured by `field` (one of `COLOUR_FIELDS`).

    Writes MP4 when `out_path` ends in .mp4 (needs ffmpeg on the PATH) and GIF otherwise (Pillow,
    which matplotlib depends on). The colour scale is common to all frames (1st–99th percentile).
    """
    import shutil

    import h5py
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    if field not in COLOUR_FIELDS:
        raise ValueError(f"field must be one of {COLOUR_FIELDS}, got {field!r}")
    out_path = str(out_path)
    mp4 = out_path.lower().endswith(".mp4")
    if mp4 and shutil.which("ffmpeg") is None:
        raise RuntimeError("MP4 needs ffmpeg on the PATH; write a .gif instead")
    with h5py.File(h5_path, "r") as f:
        T = f["particles/T"][()]
        x = f["particles/x"][()]
        y = f["particles/y"][()]
        val = _field_values(f["particles"], field)
        d0 = float(f.attrs["d0"]) if "d0" in f.attrs else 1.0
    x, y = x / d0, y / d0
    finite = np.isfinite(val)
    lo, hi = np.percentile(val[finite], [1, 99]) if finite.any() else (0.0, 1.0)
    if hi <= lo:
        hi = lo + 1.0
    half = np.nanmax(np.abs(x)) * 1.05
    fig, ax = plt.subplots(figsize=(8, 8 * (np.nanmax(y) * 1.05 + 0.1) / (2 * half) + 0.8))
    sc = ax.scatter(x[0], y[0], c=val[0], s=4, cmap="viridis", vmin=lo, vmax=hi)
    ax.axhline(0.0, color="0.3", lw=2)
    ax.set(xlim=(-half, half), ylim=(-0.1, np.nanmax(y) * 1.05), xlabel="x/d0", ylabel="y/d0")
    ax.set_aspect("equal")
    fig.colorbar(sc, ax=ax, shrink=0.7, label=FIELD_LABELS[field])
    title = ax.set_title(f"T = {T[0]:.2f}")

    def frame(k):
        sc.set_offsets(np.stack([x[k], y[k]], axis=1))
        sc.set_array(val[k])
        title.set_text(f"T = {T[k]:.2f}")
        return sc, title

    anim = animation.FuncAnimation(fig, frame, frames=len(T), blit=False)
    writer = animation.FFMpegWriter(fps=fps) if mp4 else animation.PillowWriter(fps=fps)
    anim.save(out_path, writer=writer, dpi=dpi)
    plt.close(fig)
    return out_path
