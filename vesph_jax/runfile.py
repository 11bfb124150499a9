"""Run files: a drop-impact run described by a TOML file with the names of the `vesph run` flags.

    # run.toml
    re = 5.0
    wi = 1.0
    beta = 0.1
    dx = 4e-4
    t-end = 6.0
    dt = "auto"            # "auto", "paper" or seconds
    precision = "float32"
    shifting = true
    out = "vesph_run.h5"

    [set]                  # the --set KEY=VALUE items (scene, solver and run choices)
    shift_a = 5.0
    artificial_viscosity = 0.2

`vesph run --config run.toml` reads it; flags given on the command line override the file. An
unknown key is an error with a did-you-mean; the CLI passes the values on as flags, so argparse
checks their types and choices. `vesph sweep --config` and `vesph fit --config` read files whose
top-level keys are their own flags (`parse_text(..., flag_keys=...)`, from `cli._flag_table`).
Every run writes its *resolved* configuration (every
flag and every scene, solver and run choice, defaults included) as TOML into the HDF5 file
(root attribute `config_toml`), and `vesph run --config RUN.h5` reloads it: the same options,
hence the same run, even if a later version changes a default.

Reading uses the standard library's `tomllib` (Python ≥ 3.11); the writer below covers the flat
value types these files hold (numbers, strings, booleans).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from typing import Any

#: Top-level keys (the `vesph run` flags) and their types.
FLAG_KEYS: dict[str, Any] = {
    "re": float,
    "wi": float,
    "beta": float,
    "dx": float,
    "t-end": float,
    "dt": (str, float),
    "precision": str,
    "shifting": bool,
    "out": str,
    "png": str,
    "no-png": bool,
    "field": str,
    "quiet": bool,
}
#: Older names of top-level keys: the flag `--field` was `--stress` before session 10.
KEY_ALIASES = {"stress": "field"}
#: The table of `--set` items.
SET_TABLE = "set"


class RunFileError(ValueError):
    """A run file that cannot be read or holds an unknown or mistyped key."""


def _hint(key: str, valid) -> str:
    close = difflib.get_close_matches(key, sorted(valid), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_type(where: str, key: str, value, typ) -> Any:
    types = typ if isinstance(typ, tuple) else (typ,)
    if isinstance(value, bool) and bool not in types:
        raise RunFileError(f"{where}{key}: expected {_tname(typ)}, got a boolean")
    if float in types and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, types):
        raise RunFileError(f"{where}{key}: expected {_tname(typ)}, got {value!r}")
    if isinstance(value, float) and not math.isfinite(value):
        raise RunFileError(f"{where}{key}: must be a finite number, got {value!r}")
    return value


def _tname(typ) -> str:
    types = typ if isinstance(typ, tuple) else (typ,)
    names = {bool: "a boolean", float: "a number", int: "an integer", str: "a string"}
    return " or ".join(names[t] for t in types)


def set_tables() -> dict[str, Any]:
    """All `--set` keys with their types (scene, solver and run choices)."""
    from .drop_run import RUN_CHOICES, SCENE_CHOICES, SOLVER_CHOICES

    return {**SCENE_CHOICES, **SOLVER_CHOICES, **RUN_CHOICES}


def parse_text(
    text: str, source: str = "<string>", flag_keys: dict[str, Any] | None = None
) -> tuple[dict, dict]:
    """TOML text -> (flags, settings): flag values by key, and the `[set]` items by key.

    `flag_keys`: the top-level keys and their types (default `FLAG_KEYS`, the `vesph run`
    flags; the CLI passes those of `vesph sweep` and `vesph fit` for their files). Raises
    `RunFileError` for invalid TOML, unknown keys (with a did-you-mean) or wrong types.
    """
    flag_keys = FLAG_KEYS if flag_keys is None else flag_keys
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RunFileError(f"{source}: not valid TOML: {e}") from None
    valid_set = set_tables()
    flags: dict = {}
    settings: dict = {}
    for key, value in data.items():
        if key == SET_TABLE:
            if not isinstance(value, dict):
                raise RunFileError(f"{source}: [{SET_TABLE}] must be a table")
            for k, v in value.items():
                if k not in valid_set:
                    raise RunFileError(
                        f"{source}: unknown [set] key {k!r}{_hint(k, valid_set)}; valid keys: "
                        + ", ".join(sorted(valid_set))
                    )
                typ = valid_set[k]
                settings[k] = _check_type(f"{source}: [set] ", k, v, typ)
            continue
        if key in KEY_ALIASES and KEY_ALIASES[key] in flag_keys:
            key = KEY_ALIASES[key]
        if key not in flag_keys:
            alt = key.replace("_", "-")
            if alt in flag_keys:
                hint = f" (did you mean {alt!r}?)"
            elif key in valid_set:
                hint = f" (it is a choice: put it under [{SET_TABLE}])"
            else:
                hint = _hint(key, flag_keys)
            raise RunFileError(
                f"{source}: unknown key {key!r}{hint}; valid keys: "
                + ", ".join(sorted(flag_keys))
                + f", and the table [{SET_TABLE}]"
            )
        flags[key] = _check_type(f"{source}: ", key, value, flag_keys[key])
    return flags, settings


def load(path: str, flag_keys: dict[str, Any] | None = None) -> tuple[dict, dict]:
    """Read a run file: a `.toml` file (top-level keys `flag_keys`, see `parse_text`), or the
    resolved configuration stored in a run's HDF5 file."""
    if str(path).endswith((".h5", ".hdf5")):
        import h5py

        try:
            with h5py.File(path, "r") as f:
                if "config_toml" not in f.attrs:
                    raise RunFileError(f"{path}: no stored configuration (attribute config_toml)")
                text = f.attrs["config_toml"]
        except OSError as e:
            raise RunFileError(f"{path}: cannot read: {e}") from None
        text = text.decode() if isinstance(text, bytes) else str(text)
        return stored_configuration(text, str(path))
    else:
        try:
            with open(path, "rb") as fh:
                text = fh.read().decode("utf-8")
        except OSError as e:
            raise RunFileError(f"{path}: cannot read: {e.strerror}") from None
        except UnicodeDecodeError:
            raise RunFileError(f"{path}: not a UTF-8 text file") from None
    return parse_text(text, str(path), flag_keys)


def stored_configuration(text: str, source: str) -> tuple[dict, dict]:
    """(flags, settings) of a resolved configuration stored in a run file (`config_toml`).

    Files written before `mirror_x` existed ran the whole drop; their configuration has no
    `mirror_x` key, and reading it as today's default (the half drop) would run another
    model, so a missing key means `mirror_x = false`. Likewise files written before
    `time_scheme` existed (session 9) ran the first-order step: a missing key means
    `time_scheme = "end"`, and files written before `shift_anticlump_form` (session 20)
    ran Lind's form: `"lind"`; files before `pair_repulsion` and `shift_speed_time`
    (session 21) ran without the first and with the end-of-step speed: 0 and `"end"`; files
    before `wall_row_window` (session 24) read every wall row: 0 (the same results to
    round-off, and the same program as the run that wrote them).
    """
    flags, settings = parse_text(text, source)
    settings.setdefault("mirror_x", False)
    settings.setdefault("time_scheme", "end")
    settings.setdefault("shift_anticlump_form", "lind")
    settings.setdefault("pair_repulsion", 0.0)
    settings.setdefault("shift_speed_time", "end")
    settings.setdefault("wall_row_window", 0.0)
    return flags, settings


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)  # shortest repr that round-trips exactly
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"cannot write {v!r} to TOML")


def resolved(opts) -> tuple[dict, dict]:
    """(flags, settings) of a `RunOptions` with every scene, solver and run choice made explicit."""
    from .config import SolverConfig
    from .drop_run import DROP_SOLVER_DEFAULTS, RUN_CHOICES, SCENE_CHOICES, SOLVER_CHOICES

    flags = {
        "re": float(opts.re),
        "wi": float(opts.wi),
        "beta": float(opts.beta),
        "dx": float(opts.dx),
        "t-end": float(opts.t_end),
        "dt": opts.dt if isinstance(opts.dt, str) else float(opts.dt),
        "precision": opts.precision,
        "shifting": bool(opts.shifting),
    }
    scene = opts.drop()
    settings = {k: getattr(scene, k) for k in SCENE_CHOICES}
    defaults = {f.name: f.default for f in dataclasses.fields(SolverConfig)}
    solver = {**defaults, **DROP_SOLVER_DEFAULTS, **opts.solver}
    settings.update({k: solver[k] for k in SOLVER_CHOICES})
    settings.update({k: getattr(opts, k) for k in RUN_CHOICES})
    types = set_tables()
    for k, v in settings.items():
        settings[k] = types[k](v)
    return flags, settings


def to_text(flags: dict, settings: dict, header: str = "") -> str:
    """TOML text of (flags, settings)."""
    lines = [f"# {line}" for line in header.splitlines()] if header else []
    lines += [f"{k} = {_toml_value(v)}" for k, v in flags.items()]
    lines += ["", f"[{SET_TABLE}]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in settings.items()]
    return "\n".join(lines) + "\n"


def options_from(flags: dict, settings: dict):
    """`RunOptions` from (flags, settings) as `parse_text` returns them (not yet validated)."""
    from .drop_run import RUN_CHOICES, SCENE_CHOICES, RunOptions

    kw = {}
    for key in ("re", "wi", "beta", "dx", "dt", "precision", "shifting"):
        if key in flags:
            kw[key] = flags[key]
    if "t-end" in flags:
        kw["t_end"] = flags["t-end"]
    scene = {k: v for k, v in settings.items() if k in SCENE_CHOICES}
    run = {k: v for k, v in settings.items() if k in RUN_CHOICES}
    solver = {k: v for k, v in settings.items() if k not in SCENE_CHOICES and k not in RUN_CHOICES}
    return RunOptions(**kw, **run, scene=scene, solver=solver)


__all__ = [
    "RunFileError",
    "parse_text",
    "load",
    "stored_configuration",
    "resolved",
    "to_text",
    "options_from",
]
