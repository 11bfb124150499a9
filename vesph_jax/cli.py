"""The `vesph` command line.

    vesph run [--re 5] [--wi 1] [--beta 0.1] [--dx 4e-4] [--t-end 6] [--dt auto|paper|SECONDS]
              [--precision float32|float64] [--shifting|--no-shifting] [--out PATH] [--png PATH]
              [--set KEY=VALUE ...] [--config FILE.toml|RUN.h5] [--resume RUN.h5] [--quiet]
              [--accuracy TOL]
    vesph sweep (the same flags; --re, --wi, --beta take comma-separated lists)
    vesph plot RUN.h5 | vesph shapes RUN.h5 [RUN2.h5 ...] | vesph animate RUN.h5

Arguments are checked before jax is imported: a bad value prints one line
``vesph: error: ...`` to stderr and exits with status 2. A failed simulation exits with status 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import os
import sys
import textwrap
import time

from . import __version__
from .paraview import xdmf_path_of

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

_BOOL_WORDS = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}


class UsageError(Exception):
    """Bad command-line input (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``vesph: error: <message>`` and exit status 2; no
    abbreviated flags (`--resume` and run files check flag names literally)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):  # noqa: D401 - argparse API
        raise UsageError(message)


def _options_defaults() -> dict:
    from .drop_run import RunOptions  # jax-free at import (jax is imported inside functions)

    return {
        f.name: f.default
        for f in dataclasses.fields(RunOptions)
        if f.default is not dataclasses.MISSING
    }


def _dt_arg(text: str):
    if text in ("auto", "paper"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be 'auto', 'paper' or a number of seconds > 0, got {text!r}"
        ) from None


def _add_run_flags(
    p, d: dict, *, lists: bool, out_default: str, resume: bool | None = None
) -> None:
    """The flags shared by `run`, `sweep` and `fit` (`lists`: --re, --wi, --beta take comma
    lists; `resume`: add --resume, default: when not `lists`)."""
    num = _float_list if lists else float
    p.add_argument(
        "--re",
        type=num,
        default=d["re"],
        help="Reynolds number rho0 V d0/eta0, > 0 (default: %(default)s)",
    )
    p.add_argument(
        "--wi",
        type=num,
        default=d["wi"],
        help="Weissenberg number lambda V/d0, >= 0 (default: %(default)s)",
    )
    p.add_argument(
        "--beta",
        type=num,
        default=d["beta"],
        help="viscosity ratio eta_s/eta0, in [0, 1] (default: %(default)s)",
    )
    p.add_argument(
        "--dx",
        type=float,
        default=d["dx"],
        help="particle spacing [m], < d0/5 (default: %(default)s)",
    )
    p.add_argument(
        "--t-end",
        type=float,
        default=d["t_end"],
        help="end time in units of d0/V, > 0 (default: %(default)s)",
    )
    p.add_argument(
        "--dt",
        type=_dt_arg,
        default=d["dt"],
        help="time step: 'auto' (stability limits), 'paper' (1e-6 s) or seconds "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--precision",
        choices=("float32", "float64"),
        default=d["precision"],
        help="floating-point precision (default: %(default)s)",
    )
    p.add_argument(
        "--shifting",
        action=argparse.BooleanOptionalAction,
        default=d["shifting"],
        help="particle shifting (default: on)"
        if d["shifting"]
        else "particle shifting (default: off)",
    )
    p.add_argument("--out", default=out_default, help="output HDF5 file (default: %(default)s)")
    p.add_argument("--png", default=None, help="output PNG (default: --out with suffix .png)")
    p.add_argument("--no-png", action="store_true", help="do not write the PNG")
    if (not lists) if resume is None else resume:  # `vesph run` only: its PNG has snapshots
        _add_field_flag(p, "field colouring the PNG's particle snapshots")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="settings",
        help="override a scene, solver or run item (repeatable); keys listed below",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    if (not lists) if resume is None else resume:
        p.add_argument(
            "--resume",
            default=None,
            metavar="RUN.h5",
            help="go on from an interrupted run: RUN.h5 (its run in progress, RUN.partial.h5) "
            "or the partial file itself, with its stored configuration; writes the finished "
            "run to RUN.h5 unless --out is given (only --out, --png, --no-png, --field and "
            "--quiet go with it)",
        )
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="read the run from a TOML file with the names of these flags (and a [set] table), or "
        "from the configuration stored in a run's HDF5 file; flags given here override it",
    )


def _float_list(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not vals:
        raise argparse.ArgumentTypeError(f"expected at least one number, got {text!r}")
    return vals


def build_parser() -> argparse.ArgumentParser:
    """The `vesph` argument parser with its subcommands run, sweep, fit, plot, shapes, animate."""
    d = _options_defaults()
    parser = _Parser(
        prog="vesph",
        description="JAX SPH simulator of an Oldroyd-B drop impacting a wall (2D planar).",
    )
    parser.add_argument("--version", action="version", version=f"vesph {__version__}")
    subs = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    r = subs.add_parser(
        "run",
        help="run one drop impact and write an HDF5 file and a PNG",
        description=(
            "Run one drop impact (defaults: the validation case Re = 5, Wi = 1, beta = 0.1) and\n"
            "write the particles, diagnostics and metadata to one HDF5 file plus a PNG."
        ),
        epilog=_set_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_run_flags(r, d, lists=False, out_default="vesph_run.h5")
    r.add_argument(
        "--accuracy",
        type=float,
        default=None,
        metavar="TOL",
        help="pick --dx for a relative error TOL of one run's d_max and d_min (e.g. 0.05; "
        "95 %%), from the measured speed-accuracy front of the validation case at the run's "
        "--precision (vesph_jax/data/accuracy_front.json); not with --dx, needs --dt auto and "
        "the drop's default choices",
    )
    sw = subs.add_parser(
        "sweep",
        help="run a vmapped batch of drop impacts over lists of Re, Wi, beta",
        description=(
            "Run the Cartesian product of the comma-separated --re, --wi, --beta lists as one\n"
            "compiled, vmapped program and write one HDF5 file (series of shape [member, time],\n"
            "/members/re, wi, beta, h_max, spread_max) plus a PNG."
        ),
        epilog=_set_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_run_flags(sw, d, lists=True, out_default="vesph_sweep.h5")
    sw.add_argument(
        "--particles", action="store_true", help="also store every member's particle fields"
    )
    sw.add_argument(
        "--batch-mode",
        choices=("auto", "vmap", "map"),
        default="auto",
        help="vmap: members advanced together; map: one after another in the same program "
        "(faster per member on a CPU); auto: map on a CPU, vmap otherwise (default)",
    )
    sw.add_argument(
        "--max-batch",
        type=int,
        default=None,
        metavar="N",
        help="at most N members per compiled program: sub-batches run one after another, with "
        "the whole sweep's dt and save grid (for batches too large for the device's memory; "
        "default: one program for all members)",
    )
    sw.add_argument(
        "--cpu-devices",
        default="auto",
        metavar="N|auto",
        help="on a CPU, spread the members over N host devices, one per core, each running its "
        "members as a batch of its own (a batch of 8 on this project's 2-core CPU, per member "
        "against the best single run: map 1.33x on two devices against 0.92x on one, vmap "
        "1.04x against 0.81x; benchmarks/results/README.md, session 16); auto: the usable "
        "cores (affinity and cgroup quota), unless XLA_FLAGS already sets "
        "--xla_force_host_platform_device_count (default: auto)",
    )
    parser.sweep_parser = sw
    ft = subs.add_parser(
        "fit",
        help="fit Wi (optionally beta) to an observed d(T)/h(T) curve by gradient descent",
        description=(
            "Fit the Weissenberg number (and optionally beta) of the drop-impact scene to an\n"
            "observed spreading width d(T) and/or bounce height h(T): an HDF5 run file, or a\n"
            "CSV with the header T,spread,height (units of d0 and d0/V, spread as an edge-to-\n"
            "edge width, blank: not observed; a run file's spread gets + dx/d0 to match).\n"
            "optax L-BFGS with a backtracking line search on ln Wi (logit beta), gradients by\n"
            "forward-mode jax.jvp through the whole rollout. Points with T > --t-end are left\n"
            "out. Writes OUT (JSON: fitted values, loss history, curves) and a PNG; prints\n"
            "the fitted value on its last line as 'wi = VALUE'. Use --precision float64."
        ),
        epilog=_set_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_run_flags(ft, d, lists=False, out_default="vesph_fit.json", resume=False)
    # checked in `fit_from_args`, not by argparse: a run file (--config) may give it
    ft.add_argument("--observed", default=None, help="observed curve: run .h5 or .csv (required)")
    ft.add_argument(
        "--param", default="wi", help="fitted parameter(s): wi, beta or wi,beta (default: wi)"
    )
    ft.add_argument(
        "--init",
        type=_float_list,
        default="0.3",
        help="start value(s), comma-separated in the order of --param (default: 0.3)",
    )
    ft.add_argument("--max-iter", type=int, default=20, help="iterations (default: 20)")
    ft.add_argument(
        "--optimizer", choices=("lbfgs", "adam"), default="lbfgs", help="optax optimiser"
    )
    ft.add_argument(
        "--learning-rate", type=float, default=0.1, help="adam's step in ln Wi (default: 0.1)"
    )
    ft.add_argument(
        "--gradient",
        choices=("forward", "reverse", "reverse-nested"),
        default="forward",
        help="jax.jvp (default), jax.grad with per-step or nested checkpointing",
    )
    ft.add_argument(
        "--height-weight", type=float, default=1.0, help="weight of h(T) in the loss (default 1)"
    )
    ft.add_argument(
        "--t-min", type=float, default=0.0, help="leave out observed points with T < T_MIN"
    )
    parser.fit_parser = ft
    pl = subs.add_parser("plot", help="PNG of a run file: d(T), h(T) and coloured snapshots")
    pl.add_argument("run", help="HDF5 file of `vesph run`")
    pl.add_argument("--out", default=None, help="PNG path (default: RUN with suffix .png)")
    _add_field_flag(pl, "colour of the snapshots")
    pl.add_argument(
        "--times",
        type=_float_list,
        default=None,
        help="comma-separated snapshot times T (default: 4 spread out)",
    )
    sh = subs.add_parser(
        "shapes",
        help="panel figure of drop shapes (rows: run files, columns: times), like the paper's "
        "figs. 1 and 3",
    )
    sh.add_argument("runs", nargs="+", help="HDF5 files of `vesph run` (one row each)")
    sh.add_argument("--out", default=None, help="PNG path (default: FIRST_RUN-shapes.png)")
    _add_field_flag(sh, "colour of the particles")
    sh.add_argument(
        "--times",
        type=_float_list,
        default=None,
        help="comma-separated times T (default: the paper's 1.5,2.55,3.85,5 when every run "
        "reaches T = 5)",
    )
    an = subs.add_parser("animate", help="animation of a run file (MP4 with ffmpeg, else GIF)")
    an.add_argument("run", help="HDF5 file of `vesph run`")
    an.add_argument("--out", default=None, help="output .gif or .mp4 (default: RUN.gif)")
    an.add_argument(
        "--field",
        default="txx",
        choices=_colour_fields(),
        help="colour of the particles (default: %(default)s)",
    )
    an.add_argument("--fps", type=int, default=12)
    parser.run_parser = r
    return parser


def _colour_fields() -> tuple[str, ...]:
    # the same list as `plotting.COLOUR_FIELDS`, without importing matplotlib's module chain
    # before argument parsing (plotting imports numpy only, at module level)
    from .plotting import COLOUR_FIELDS

    return COLOUR_FIELDS


def _add_field_flag(p, what: str) -> None:
    # `--stress` is the flag's name before session 10 (it took τ components and p only)
    p.add_argument(
        "--field",
        "--stress",
        dest="field",
        choices=_colour_fields(),
        default="txx",
        help=f"{what} (default: %(default)s)",
    )


def _set_help() -> str:
    from .drop_run import RUN_CHOICES, SCENE_CHOICES, SOLVER_CHOICES

    def fmt(title, table):
        items = ", ".join(f"{k} ({t.__name__})" for k, t in table.items())
        return textwrap.fill(
            items, width=78, initial_indent=f"  {title}: ", subsequent_indent="    "
        )

    return "\n".join(
        [
            "--set keys (bool: true/false/1/0/yes/no):",
            fmt("scene", SCENE_CHOICES),
            fmt("solver", SOLVER_CHOICES),
            fmt("run", RUN_CHOICES),
        ]
    )


# ------------------------------------------------------------------------------------------------
# argument checks (no jax)
# ------------------------------------------------------------------------------------------------


def _convert(key: str, typ, text: str):
    if typ is bool:
        word = text.strip().lower()
        if word not in _BOOL_WORDS:
            raise UsageError(
                f"--set {key}: expected a boolean (true/false/1/0/yes/no), got {text!r}"
            )
        return _BOOL_WORDS[word]
    if typ is int:
        try:
            return int(text)
        except ValueError:
            raise UsageError(f"--set {key}: expected an integer, got {text!r}") from None
    if typ is float:
        try:
            v = float(text)
        except ValueError:
            raise UsageError(f"--set {key}: expected a number, got {text!r}") from None
        if not math.isfinite(v):
            raise UsageError(f"--set {key}: must be a finite number, got {text!r}")
        return v
    return typ(text)


def parse_settings(settings: list[str]) -> tuple[dict, dict, dict]:
    """`KEY=VALUE` strings -> (scene, solver, run) dicts of converted values."""
    from .drop_run import RUN_CHOICES, SCENE_CHOICES, SOLVER_CHOICES

    tables = (("scene", SCENE_CHOICES), ("solver", SOLVER_CHOICES), ("run", RUN_CHOICES))
    valid = sorted(k for _, t in tables for k in t)
    out: dict = {"scene": {}, "solver": {}, "run": {}}
    for item in settings:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set expects KEY=VALUE, got {item!r}")
        for where, table in tables:
            if key in table:
                out[where][key] = _convert(key, table[key], text.strip())
                break
        else:
            close = difflib.get_close_matches(key, valid, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise UsageError(f"--set: unknown key {key!r}{hint}; valid keys: {', '.join(valid)}")
    return out["scene"], out["solver"], out["run"]


def _check_output(path: str, flag: str) -> str:
    if not path:
        raise UsageError(f"{flag}: empty path")
    if os.path.isdir(path):
        raise UsageError(f"{flag} {path!r} is a directory; give a file name")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise UsageError(f"{flag} {path!r}: directory {directory!r} does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path!r}: directory {directory!r} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise UsageError(f"{flag} {path!r} exists and is not writable")
    return path


def _given(tokens: list[str], flag: str) -> bool:
    return any(t == flag or t.startswith(flag + "=") for t in tokens)


#: run keys of `--set` that change neither the model nor the diagnostics (the rest must stay at
#: the drop's defaults for `--accuracy`; `save_every` sets the grid d_max and d_min are read on
#: and rounds Δt to it)
# choices that change neither the model nor the diagnostics (beyond round-off): the front holds
_ACCURACY_FREE = {"chunk_steps", "wall_row_window"}


def _apply_accuracy(args, opts) -> None:
    """`--accuracy TOL`: set `opts.dx` from the measured front of `opts.precision` (`accuracy`).

    Refused with `--dx` on the command line, with `--dt` other than auto, with shifting off and
    with scene, solver or run choices other than the drop's defaults (the front was measured
    with them). A --config file's dx gives way to `--accuracy` on the command line."""
    from . import accuracy, runfile
    from .drop_run import RunOptions

    cmd = getattr(args, "cli_tokens", [])
    file = getattr(args, "file_tokens", [])
    where = "" if _given(cmd, "--accuracy") else " (accuracy from --config)"
    if _given(cmd, "--dx"):
        raise UsageError(f"--accuracy picks --dx: drop --dx or --accuracy{where}")
    if _given(file, "--dx") and not _given(cmd, "--accuracy"):
        raise UsageError("--config: the file sets both dx and accuracy; drop one of them")
    if opts.dt != "auto":
        raise UsageError(f"--accuracy was measured with --dt auto, got dt {opts.dt!r}{where}")
    if not opts.shifting:
        raise UsageError(f"--accuracy was measured with shifting on, got shifting off{where}")
    plain = RunOptions(
        re=opts.re, wi=opts.wi, beta=opts.beta, dx=opts.dx, t_end=opts.t_end,
        precision=opts.precision,
    )  # fmt: skip
    mine, ref = runfile.resolved(opts)[1], runfile.resolved(plain)[1]
    changed = sorted(k for k in mine if k not in _ACCURACY_FREE and mine[k] != ref[k])
    if changed:
        raise UsageError(
            "--accuracy was measured with the drop's defaults; these choices differ: "
            + ", ".join(f"{k}={mine[k]!r} (default {ref[k]!r})" for k in changed)
        )
    try:
        front = accuracy.load_front()
        row = accuracy.pick(args.accuracy, opts.precision, front)
    except ValueError as e:
        raise UsageError(str(e)) from None
    opts.dx = row["dx"]
    # recorded in the run's HDF5 file (root attribute `accuracy_pick`)
    args.accuracy_pick = {
        "tolerance": args.accuracy,
        "row": row,
        "front_commit": front.get("commit"),
        "front_date": front.get("date"),
    }
    # printed with --quiet too: what was picked, and when it is not a measurement
    print(f"vesph: --accuracy {args.accuracy:g}: {accuracy.describe(row)}", file=sys.stderr)
    case = RunOptions()
    if (opts.re, opts.wi, opts.beta, opts.t_end) != (case.re, case.wi, case.beta, case.t_end):
        print(
            f"vesph: note: the front was measured for Re = {case.re:g}, Wi = {case.wi:g}, "
            f"beta = {case.beta:g}, T_end = {case.t_end:g}; for this run it is a guide, "
            "not a measurement",
            file=sys.stderr,
        )


def options_from_args(args):
    """Check the `run` arguments and build `RunOptions` (raises UsageError)."""
    for flag, v in (
        ("--re", args.re),
        ("--wi", args.wi),
        ("--beta", args.beta),
        ("--dx", args.dx),
        ("--t-end", args.t_end),
    ):
        if not math.isfinite(v):
            raise UsageError(f"{flag} must be a finite number, got {v!r}")
    if isinstance(args.dt, float) and not (math.isfinite(args.dt) and args.dt > 0):
        raise UsageError(
            f"--dt must be 'auto', 'paper' or a finite number of seconds > 0, got {args.dt!r}"
        )
    scene, solver, run = parse_settings(args.settings)
    from .drop_run import RunOptions

    opts = RunOptions(
        re=args.re,
        wi=args.wi,
        beta=args.beta,
        dx=args.dx,
        t_end=args.t_end,
        dt=args.dt,
        precision=args.precision,
        shifting=args.shifting,
        scene=scene,
        solver=solver,
    )
    for k, v in run.items():
        setattr(opts, k, v)
    if opts.chunk_steps < 0:
        raise UsageError(f"chunk_steps must be >= 0 (0: automatic), got {opts.chunk_steps}")
    out = _check_output(args.out, "--out")
    png = None
    if not args.no_png:
        png = args.png if args.png is not None else os.path.splitext(out)[0] + ".png"
        png = _check_output(png, "--png")
        if os.path.abspath(png) == os.path.abspath(out):
            raise UsageError("--png and --out name the same file")
    try:
        if getattr(args, "accuracy", None) is not None:
            # checks the choices it was measured with and sets dx (a run file's dx gives way)
            _apply_accuracy(args, opts)
        opts.validate()
    except ValueError as e:
        raise UsageError(str(e)) from None
    return opts, out, png


# ------------------------------------------------------------------------------------------------
# progress and summary
# ------------------------------------------------------------------------------------------------


class ProgressBar:
    """Text progress bar on stderr, updated once per compiled chunk."""

    def __init__(self, time_scale: float, stream=None, width: int = 30):
        self.time_scale = time_scale
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.t0 = time.perf_counter()
        self.first = None  # (time, done) of the first update (the first chunk includes compile)
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last_len = 0

    def start(self, text: str):
        self._emit(text, final=not self.tty)

    def __call__(self, done: int, total: int, t: float):
        now = time.perf_counter()
        elapsed = now - self.t0
        if self.first is None:
            self.first = (now, done)
        frac = done / total if total else 1.0
        n = int(round(frac * self.width))
        bar = "#" * n + "." * (self.width - n)
        eta = ""
        f_t, f_done = self.first
        if done > f_done and done < total:
            rate = (now - f_t) / (done - f_done)
            eta = f"  eta {rate * (total - done):.0f} s"
        text = (
            f"[{bar}] {done}/{total} saves  T = {t / self.time_scale:.2f}  "
            f"elapsed {elapsed:.1f} s{eta}"
        )
        self._emit(text, final=(done >= total) or not self.tty)

    def _emit(self, text: str, final: bool):
        if self.tty:
            pad = max(0, self._last_len - len(text))
            self.stream.write("\r" + text + " " * pad + ("\n" if final else ""))
            self._last_len = 0 if final else len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def format_summary(res, out: str, png: str | None) -> str:
    """The console summary of a finished run (diagnostics against the literature, timing)."""
    from .plotting import LITERATURE, is_validation_case

    s = res.summary
    o = res.options
    lines = [
        f"vesph run: Re = {o.re:g}, Wi = {o.wi:g}, beta = {o.beta:g}, dx = {o.dx:g} m, "
        f"T_end = {o.t_end:g}, {o.precision}, shifting {'on' if o.shifting else 'off'}"
    ]
    lit = is_validation_case(o.re, o.wi, o.beta)

    def ref(what):
        if not lit:
            return ""
        vals = " / ".join(f"{v:.3f}" for v in LITERATURE[what].values())
        return f"   [paper / Fang 2006 / Oishi 2012: {vals}]"

    lines.append(f"  d_max            {s['d_max']:.4f} at T = {s['T_d_max']:.2f}{ref('d_max')}")
    lines.append(f"  d_min            {s['d_min']:.4f} at T = {s['T_d_min']:.2f}{ref('d_min')}")
    lines.append(
        f"  h_max            {s['h_max']:.4f} (bounce: {'yes' if s['bounce'] else 'no'}; "
        f"threshold {s['bounce_threshold']:.3g}, first contact T = {s['T_contact']:.2f})"
    )
    lines.append(f"  min pair / dx    {s['min_pair_over_dx']:.3f}")
    lines.append(f"  max Mach         {s['max_mach']:.4f}")
    lines.append(f"  max |rho/rho0-1| {s['max_density_variation']:.4g}")
    lines.append(f"  min det A        {s['min_det_A']:.4g}")
    info = res.dt_info
    lines.append(
        f"  dt               {res.dt:.4g} s (policy {info.get('policy')}, active limit "
        f"{info.get('active_limit')} = {info['limits'][info['active_limit']]:.4g} s, "
        f"{info.get('steps_per_save')} steps/save)"
    )
    lines.append(f"  steps            {res.n_steps}")
    tm = res.timing
    lines.append(
        f"  wall time        compile {tm.get('compile', 0):.1f} s, run {tm.get('run', 0):.1f} s, "
        f"total {tm.get('simulate_wall', 0):.1f} s"
    )
    if res.warnings:
        lines.append(f"  warnings         {len(res.warnings)}:")
        lines.extend(f"    - {w}" for w in res.warnings)
    else:
        lines.append("  warnings         none")
    lines.append(f"  output           {out}")
    lines.append(f"  paraview         {xdmf_path_of(out)}")
    if png:
        lines.append(f"  plot             {png}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------
# commands
# ------------------------------------------------------------------------------------------------


#: Flags a run file cannot hold (they name files to read, or are the set table).
_NOT_IN_FILES = {"config", "resume", "help", "set"}


def _flag_table(sub) -> dict:
    """The top-level keys of a run file for subcommand parser `sub` and their TOML types: its
    long flags without the dashes (`t-end`, `no-png`, `batch-mode`, ...)."""
    table = {}
    for a in sub._actions:
        names = [o[2:] for o in a.option_strings if o.startswith("--")]
        if not names or names[0] in _NOT_IN_FILES:
            continue
        if a.nargs == 0:
            typ = bool
        elif a.type is int:
            typ = int
        elif a.type is float:
            typ = float
        elif a.type is _float_list:
            typ = (float, list, str)  # a number, a list of numbers, or "0.5,1,2"
        elif a.type is _dt_arg:
            typ = (str, float)
        else:
            typ = str
        # the first long name only: `--stress` is the older `--field` (runfile.KEY_ALIASES)
        # and `--no-shifting` is `shifting = false`
        table[names[0]] = typ
    return table


def _flag_tokens(sub, flags: dict) -> list[str]:
    """The command-line tokens of a run file's top-level values, so that argparse checks their
    types and choices as it checks typed flags."""
    actions = {o[2:]: a for a in sub._actions for o in a.option_strings if o.startswith("--")}
    out: list[str] = []
    for key, value in flags.items():
        a = actions[key]
        if isinstance(a, argparse.BooleanOptionalAction):
            out.append(("--" if value else "--no-") + a.option_strings[0][2:])
        elif a.nargs == 0:
            if not isinstance(value, bool):
                raise UsageError(f"--config: {key} must be true or false, got {value!r}")
            if value:
                out.append("--" + key)
        elif isinstance(value, list):
            if not value or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
            ):
                raise UsageError(f"--config: {key} must be a list of numbers, got {value!r}")
            out.append(f"--{key}=" + ",".join(repr(float(v)) for v in value))
        else:
            # one `--key=value` token: argparse would take a separate "-1e-3" or "-x.h5" for
            # an option
            out.append(f"--{key}=" + (repr(value) if isinstance(value, float) else str(value)))
    return out


def _apply_config(parser, argv: list[str], path: str, sub=None):
    """Parse the run file's values as flags given before `argv`'s own (which override them);
    its [set] items come before the command line's."""
    from .runfile import RunFileError, load

    sub = parser.run_parser if sub is None else sub
    try:
        flags, settings = load(path, _flag_table(sub))
    except RunFileError as e:
        raise UsageError(f"--config: {e}") from None
    tokens = [argv[0], *_flag_tokens(sub, flags), *argv[1:]]
    args = parser.parse_args(tokens)
    args.cli_tokens, args.file_tokens = list(argv), _flag_tokens(sub, flags)
    args.settings = [f"{k}={v}" for k, v in settings.items()] + list(args.settings)
    return args


def cmd_run(args, argv: list[str]) -> int:
    """`vesph run`: one drop impact to an HDF5 file (+ PNG, XDMF); returns the exit status."""
    if args.resume is not None:
        return cmd_resume(args, argv)
    opts, out, png = options_from_args(args)  # raises UsageError before any jax import
    if _is_partial(out):
        raise UsageError(f"--out {out!r}: names ending in .partial are for runs in progress")

    from .drop_run import run_drop
    from .integrator import SimulationError

    progress = None
    if not args.quiet:
        progress = ProgressBar(opts.drop().time_scale)
        progress.start(
            f"vesph: compiling and running (Re = {opts.re:g}, Wi = {opts.wi:g}, "
            f"beta = {opts.beta:g}, dx = {opts.dx:g} m, T_end = {opts.t_end:g}) ..."
        )
    # the run in progress goes to OUT.partial.h5 (flushed per chunk, resumable); the finished
    # run is written to OUT atomically and the partial file removed, so an earlier OUT stays
    # intact until then
    partial = partial_path(out)
    try:
        res = run_drop(opts, progress=progress, checkpoint=partial)
    except SimulationError as e:
        print(f"vesph: error: {e} (the run so far: {partial})", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(
            f"vesph: interrupted; the run so far is in {partial}: go on with "
            f"`vesph run --resume {out}`",
            file=sys.stderr,
        )
        return 130
    return _finish_run(res, args, argv, out, png, partial=partial)


def partial_path(out: str) -> str:
    """Where `vesph run --out OUT` keeps the run in progress: OUT with `.partial` before its
    suffix (`vesph_run.h5` → `vesph_run.partial.h5`; `run` → `run.partial`)."""
    stem, ext = os.path.splitext(out)
    return stem + ".partial" + ext


def _is_partial(path: str) -> bool:
    return os.path.splitext(path)[0].endswith(".partial") or path.endswith(".partial")


def final_path(partial: str) -> str:
    """The OUT of a run in progress `partial_path(OUT)`."""
    if partial.endswith(".partial"):
        return partial[: -len(".partial")]
    stem, ext = os.path.splitext(partial)
    return stem[: -len(".partial")] + ext


def cmd_resume(args, argv: list[str]) -> int:
    """`vesph run --resume FILE`: go on from an interrupted run's file (its stored options)."""
    path = args.resume
    allowed = {"--resume", "--out", "--png", "--no-png", "--field", "--stress", "--quiet"}
    for a in argv[1:]:
        flag = a.split("=", 1)[0]
        if flag.startswith("--") and flag not in allowed:
            raise UsageError(
                f"{flag} cannot go with --resume: the run goes on with its stored configuration"
            )
    if not _is_partial(path) and os.path.isfile(partial_path(path)):
        # `--resume RUN.h5`: the run in progress of `--out RUN.h5` (RUN.h5 itself, if it exists,
        # is an earlier, finished run)
        path = partial_path(path)
    if not os.path.isfile(path):
        raise UsageError(f"--resume {path!r}: no such file")
    explicit_out = _given(argv, "--out")
    default_out = final_path(path) if _is_partial(path) else path
    out = _check_output(args.out if explicit_out else default_out, "--out")
    if _is_partial(out):
        raise UsageError(f"--out {out!r}: names ending in .partial are for runs in progress")
    png = None
    if not args.no_png:
        png = _check_output(args.png or os.path.splitext(out)[0] + ".png", "--png")
    from .drop_run import run_drop
    from .integrator import SimulationError
    from .io import read_restart

    try:
        stored = read_restart(path)["options"]
    except (ValueError, OSError, KeyError) as e:
        raise UsageError(f"--resume: {e}") from None
    progress = None
    if not args.quiet:
        progress = ProgressBar(stored.drop().time_scale)
        progress.start(f"vesph: resuming {path} ...")
    try:
        res = run_drop(stored, progress=progress, resume=path)
    except SimulationError as e:
        print(f"vesph: error: {e} (the run so far: {path})", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"vesph: interrupted; go on with `vesph run --resume {path}`", file=sys.stderr)
        return 130
    return _finish_run(res, args, argv, out, png, partial=path)


def _finish_run(res, args, argv, out, png, partial: str | None = None) -> int:
    from .io import write_run

    try:
        pick = getattr(args, "accuracy_pick", None)
        write_run(out, res, ["vesph", *argv], extra_attrs={"accuracy_pick": pick} if pick else None)
    except OSError as e:
        print(f"vesph: error: could not write {out!r}: {e}", file=sys.stderr)
        return EXIT_FAILED
    if partial is not None and os.path.abspath(partial) != os.path.abspath(out):
        for leftover in (partial, xdmf_path_of(partial)):
            try:
                os.remove(leftover)
            except FileNotFoundError:
                pass
    if png:
        from .plotting import plot_run

        try:
            plot_run(out, png, field=args.field)
        except Exception as e:  # the HDF5 file is written: report and fail softly
            print(f"vesph: error: could not write the plot {png!r}: {e}", file=sys.stderr)
            print(format_summary(res, out, None))
            return EXIT_FAILED
    print(format_summary(res, out, png))
    return EXIT_OK


def sweep_from_args(args):
    """Check the `sweep` arguments: (base RunOptions, member points, out, png)."""
    lists = {}
    for flag in ("re", "wi", "beta"):
        v = getattr(args, flag)
        v = list(v) if isinstance(v, (list, tuple)) else [v]
        for x in v:
            if not math.isfinite(x):
                raise UsageError(f"--{flag} must hold finite numbers, got {x!r}")
        lists[flag] = v
    base = argparse.Namespace(**vars(args))
    base.re, base.wi, base.beta = lists["re"][0], lists["wi"][0], lists["beta"][0]
    opts, out, png = options_from_args(base)
    from .sweep import product, validate_members

    points = product(lists["re"], lists["wi"], lists["beta"])
    try:
        validate_members(points)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.max_batch is not None and args.max_batch < 1:
        raise UsageError(f"--max-batch must be >= 1, got {args.max_batch}")
    cpu_devices(args.cpu_devices)  # checked before any compute
    return opts, points, out, png


def cpu_devices(value) -> int | None:
    """The host device count `--cpu-devices` asks for (None: leave jax's own setting).

    "auto": the cores this process may run on (its CPU affinity, capped by a cgroup v2 CPU
    quota), unless `XLA_FLAGS` sets `--xla_force_host_platform_device_count` (then that flag
    decides)."""
    if value == "auto":
        if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
            return None
        return usable_cores()
    try:
        n = int(value)
    except (TypeError, ValueError):
        n = 0
    if isinstance(value, bool) or n < 1 or str(n) != str(value).strip():
        raise UsageError(f"--cpu-devices must be a positive integer or 'auto', got {value!r}")
    return n


def usable_cores(cpu_max: str = "/sys/fs/cgroup/cpu.max") -> int:
    """The cores this process may use: its CPU affinity, capped by the cgroup v2 quota in
    `cpu_max` ("QUOTA PERIOD", or "max PERIOD" for none), rounded up."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        with open(cpu_max) as f:
            quota, period = f.read().split()[:2]
        if quota != "max":
            n = min(n, max(1, math.ceil(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return n


def use_cpu_devices(n: int | None, explicit: bool) -> None:
    """Ask jax for `n` host devices. It takes the setting only before its first operation; in
    a process where jax has already run (an in-process call of `main`) the devices stay as
    they are, with a note on stderr when `n` was asked for explicitly."""
    if n is None:
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:
        if explicit and len(jax.devices("cpu")) != n:
            print(
                f"vesph: note: --cpu-devices {n} has no effect: jax already started in this "
                f"process with {len(jax.devices('cpu'))} CPU device(s)",
                file=sys.stderr,
            )


def cmd_sweep(args, argv: list[str]) -> int:
    """`vesph sweep`: the batch to one HDF5 file and a PNG; returns the exit status."""
    opts, points, out, png = sweep_from_args(args)  # before any jax import
    use_cpu_devices(cpu_devices(args.cpu_devices), explicit=args.cpu_devices != "auto")

    from .integrator import SimulationError
    from .sweep import run_sweep

    progress = None
    if not args.quiet:
        progress = ProgressBar(opts.drop().time_scale)
        progress.start(f"vesph: compiling and running a batch of {len(points)} members ...")
    try:
        res = run_sweep(
            opts, points=points, progress=progress, mode=args.batch_mode, max_batch=args.max_batch
        )
    except SimulationError as e:
        print(f"vesph: error: {e}", file=sys.stderr)
        return EXIT_FAILED
    from .io import write_sweep

    try:
        write_sweep(out, res, ["vesph", *argv], particles=args.particles)
    except OSError as e:
        print(f"vesph: error: could not write {out!r}: {e}", file=sys.stderr)
        return EXIT_FAILED
    if png:
        from .plotting import plot_sweep

        plot_sweep(out, png)
    m = res.members
    lines = [
        f"vesph sweep: {len(points)} members, dx = {opts.dx:g} m, T_end = {opts.t_end:g}, "
        f"{opts.precision}, dt = {res.dt:.4g} s (smallest member's), {res.n_steps} steps"
        + (f", members spread over {res.devices} devices" if res.devices > 1 else ""),
        f"  {'Re':>8} {'Wi':>8} {'beta':>8} {'d_max':>8} {'d_min':>8} {'h_max':>8} bounce",
    ]
    for k in range(len(points)):
        lines.append(
            f"  {m['re'][k]:8g} {m['wi'][k]:8g} {m['beta'][k]:8g} {m['spread_max'][k]:8.4f} "
            f"{m['d_min'][k]:8.4f} {m['h_max'][k]:8.4f} {'yes' if m['bounce'][k] else 'no'}"
        )
    tm = res.timing
    lines.append(
        f"  wall time compile {tm.get('compile', 0):.1f} s, run {tm.get('run', 0):.1f} s; "
        f"output {out}" + (f", plot {png}" if png else "")
    )
    print("\n".join(lines))
    return EXIT_OK


def fit_from_args(args):
    """Check the `fit` arguments: (RunOptions, params, init, out, png)."""
    if args.observed is None:
        raise UsageError("--observed is required (on the command line or in the --config file)")
    params = [p.strip() for p in args.param.split(",") if p.strip()]
    valid = ("wi", "beta")
    if not params or len(set(params)) != len(params) or not set(params) <= set(valid):
        raise UsageError(f"--param must name distinct items of {valid}, got {args.param!r}")
    init = list(args.init)  # `_float_list`
    if len(init) != len(params):
        raise UsageError(f"--init gives {len(init)} value(s) for {len(params)} --param item(s)")
    for p, v in zip(params, init, strict=True):
        if p == "wi" and not (math.isfinite(v) and v > 0):
            raise UsageError(f"--init: wi must be > 0, got {v!r}")
        if p == "beta" and not (math.isfinite(v) and 0 < v < 1):
            raise UsageError(f"--init: beta must lie in (0, 1), got {v!r}")
    if args.max_iter < 1:
        raise UsageError(f"--max-iter must be >= 1, got {args.max_iter}")
    if not (math.isfinite(args.learning_rate) and args.learning_rate > 0):
        raise UsageError(f"--learning-rate must be > 0, got {args.learning_rate!r}")
    if not (math.isfinite(args.height_weight) and args.height_weight >= 0):
        raise UsageError(f"--height-weight must be >= 0, got {args.height_weight!r}")
    if not os.path.isfile(args.observed):
        raise UsageError(f"--observed {args.observed!r} is not a file")
    opts, out, png = options_from_args(args)
    return opts, params, dict(zip(params, init, strict=True)), out, png


def cmd_fit(args, argv: list[str]) -> int:
    """`vesph fit`: fit Wi (and β) to an observation; 0 if converged, 1 if not, 2 on bad input."""
    opts, params, init, out, png = fit_from_args(args)  # before any jax import
    from .fit import FitProblem, fit, plot_fit, read_observation, write_fit

    try:
        obs = read_observation(args.observed).window(args.t_min, opts.t_end)
        if obs.T.size == 0:
            raise ValueError(f"no observed point with {args.t_min} <= T <= {opts.t_end}")
        prob = FitProblem(
            opts, obs, params, height_weight=args.height_weight, gradient=args.gradient
        )
    except (ValueError, OSError) as e:
        raise UsageError(f"--observed: {e}") from None
    if opts.precision != "float64":
        print(
            "vesph fit: warning: float32 gradients through a long rollout are noisy; "
            "use --precision float64",
            file=sys.stderr,
        )
    start = ", ".join(f"{k} = {v:g}" for k, v in init.items())
    print(
        f"vesph fit: {len(obs.T)} observed times up to T = {obs.T[-1]:g} from {args.observed}; "
        f"start {start}; dt = {prob.dt:.4g} s, {prob.steps_per_save * prob.n_saves} steps "
        f"per run"
    )

    def progress(row):
        if args.quiet:
            return
        vals = ", ".join(f"{k} = {row[k]:.6g}" for k in params)
        print(
            f"  iter {row['iter']:3d}  {vals}  loss {row['loss']:.4e}  "
            f"grad {', '.join(f'{g:.3e}' for g in row['grad'])}  ({row['wall']:.0f} s)",
            flush=True,
        )

    res = fit(
        prob,
        init,
        optimizer=args.optimizer,
        max_iter=args.max_iter,
        learning_rate=args.learning_rate,
        progress=progress,
    )
    try:
        write_fit(os.path.splitext(out)[0], res, ["vesph", *argv])
        if png and os.path.abspath(png) != os.path.abspath(os.path.splitext(out)[0] + ".png"):
            plot_fit(res, png)
    except OSError as e:
        print(f"vesph: error: could not write {out!r}: {e}", file=sys.stderr)
        return EXIT_FAILED
    status = "converged" if res.converged else "NOT converged"
    print(
        f"vesph fit: {status}: {res.message}; {res.n_simulations} simulations, "
        f"{res.wall:.0f} s; history {os.path.splitext(out)[0]}.json"
    )
    if not res.converged:
        print(f"vesph fit: warning: the fit did not converge: {res.message}", file=sys.stderr)
    for k in sorted(params, key=lambda p: p == "wi"):
        print(f"{k} = {res.params[k]:.6g}")
    return EXIT_OK if res.converged else EXIT_FAILED


def _check_run_file(path: str) -> None:
    if not os.path.isfile(path):
        raise UsageError(f"{path!r} is not a file")
    try:
        import h5py

        with h5py.File(path, "r") as f:
            if "particles" not in f:
                raise UsageError(f"{path!r} is not a vesph run file (no /particles)")
    except OSError as e:
        raise UsageError(f"{path!r} is not an HDF5 file: {e}") from None


def cmd_picture(args) -> int:
    """`vesph plot RUN.h5`, `vesph shapes RUN.h5 [RUN2.h5 ...]` and `vesph animate RUN.h5`."""
    runs = args.runs if args.command == "shapes" else [args.run]
    for path in runs:
        _check_run_file(path)
    stem = os.path.splitext(runs[0])[0]
    if args.command in ("plot", "shapes"):
        from .plotting import plot_run, plot_shapes

        default = stem + (".png" if args.command == "plot" else "-shapes.png")
        out = _check_output(args.out or default, "--out")
        try:
            if args.command == "plot":
                plot_run(args.run, out, field=args.field, times=args.times)
            else:
                plot_shapes(runs, out, times=args.times, field=args.field)
        except ValueError as e:  # a snapshot time outside the run; plot of a run in progress
            raise UsageError(str(e)) from None
    else:
        import shutil

        from .plotting import animate_run

        default = stem + (".mp4" if shutil.which("ffmpeg") else ".gif")
        out = _check_output(args.out or default, "--out")
        if args.fps <= 0:
            raise UsageError(f"--fps must be > 0, got {args.fps}")
        try:
            animate_run(args.run, out, field=args.field, fps=args.fps)
        except RuntimeError as e:
            raise UsageError(str(e)) from None
    print(f"vesph: wrote {out}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `vesph` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return EXIT_USAGE
        if args.command == "run":
            args.cli_tokens = list(argv)
            if args.config is not None:
                args = _apply_config(parser, argv, args.config)
            return cmd_run(args, argv)
        if args.command in ("plot", "shapes", "animate"):
            return cmd_picture(args)
        if args.command == "sweep":
            if args.config is not None:
                args = _apply_config(parser, argv, args.config, parser.sweep_parser)
            return cmd_sweep(args, argv)
        if args.command == "fit":
            if args.config is not None:
                args = _apply_config(parser, argv, args.config, parser.fit_parser)
            return cmd_fit(args, argv)
        raise UsageError(f"unknown command {args.command!r}")  # pragma: no cover
    except UsageError as e:
        print(f"vesph: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("vesph: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
