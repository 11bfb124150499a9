"""One HDF5 file per drop-impact run: `write_run` and `read_run`.

Layout (n_save save times, the initial state included; n_fluid fluid particles of the whole drop:
with mirror symmetry (`SolverConfig.mirror_x`) the run's real particles, then their images, so
twice the `n_fluid` of the stored solver configuration):

* ``/particles/<field>`` [n_save, n_fluid]: x, y [m], vx, vy [m/s], rho [kg/m³], txx, txy, tyy [Pa],
  surface [-], p [Pa] (p = c²(ρ − ρ₀)); ``/particles/id`` [n_fluid] (stable particle ids: the array
  index, particles are never reordered) and ``/particles/T`` [n_save] (save times, units d₀/V).
* ``/series/T``, ``/series/spread``, ``/series/height``, ``/series/cluster_size``,
  ``/series/contact_width`` and ``/series/energy_<name>`` [n_save] (one value per save time;
  the in-progress file of `ProgressFile` holds T, spread and height only).
* ``/monitor/<name>`` [n_save − 1]: per-interval extremes; entry k belongs to the save interval
  (T[k], T[k+1]], i.e. to the interval ending at T[k+1].
* root attributes: the `RunOptions` fields (`dt_option` for `RunOptions.dt`, since ``dt`` is the
  time step actually used), the `DropImpact` fields, the derived parameters, dt, dt_info, n_steps,
  timing, warnings, versions, command line, solver config and creation time. Dicts and lists are
  JSON strings; the root attribute ``json_attributes`` lists which ones (`read_run` decodes them).
* ``/summary`` and ``/conventions`` groups: `DropResult.summary` and `diagnostics.CONVENTIONS` as
  attributes.

The file is written to a temporary file in the target directory and renamed into place, so a crash
never leaves a partial file under the target name.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
import sys
import tempfile
from importlib import metadata
from typing import Any

import numpy as np

#: Format version of the file layout (bump on incompatible changes).
FORMAT_VERSION = 1

#: Units of the datasets (stored as a `units` attribute on each).
UNITS = {
    "x": "m",
    "y": "m",
    "vx": "m/s",
    "vy": "m/s",
    "rho": "kg/m^3",
    "txx": "Pa",
    "txy": "Pa",
    "tyy": "Pa",
    "p": "Pa",
    "surface": "1 (flag: 1 surface, 0 interior)",
    "id": "1",
    "T": "d0/V",
    "spread": "d0",
    "height": "d0",
    "cluster_size": "particles",
    "contact_width": "d0",
    "vmax": "m/s",
    "drho": "1 (max |rho/rho0 - 1|)",
    "min_pair": "m",
    "min_det": "1",
    "min_eig": "1",
    "n_rebuild": "rebuilds per interval",
    "err": "error bits (sticky)",
    "err_step": "step (-1: none)",
    "warn": "warning bits (sticky)",
}

_DISTRIBUTIONS = {
    "vesph_jax": "vesph-jax",
    "jax": "jax",
    "jaxlib": "jaxlib",
    "jax_md": "jax-md",
    "numpy": "numpy",
    "h5py": "h5py",
    "equinox": "equinox",
    "scipy": "scipy",
}


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    return repr(o)


def _dumps(obj) -> str:
    # Python's json writes inf/nan as Infinity/NaN (read back by `json.loads`).
    return json.dumps(obj, default=_json_default, sort_keys=True)


def versions() -> dict:
    """Versions of the packages that define a run (from the installed metadata: no imports)."""
    out = {}
    for key, dist in _DISTRIBUTIONS.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = "not installed"
    try:
        from . import __version__

        out["vesph_jax_module"] = __version__
    except ImportError:  # pragma: no cover
        pass
    out["python"] = platform.python_version()
    out["platform"] = platform.platform()
    if "jax" in sys.modules:  # the run imported it already: record where it ran
        try:
            jax = sys.modules["jax"]
            out["jax_backend"] = jax.default_backend()
            out["jax_devices"] = [str(d) for d in jax.devices()]
        except Exception:  # pragma: no cover - informational only
            pass
    return out


class _Attrs:
    """Attribute writer that JSON-encodes dicts/lists/None and remembers which it encoded."""

    def __init__(self, node):
        self.node = node
        self.json_keys: list[str] = []

    def __setitem__(self, key: str, value: Any):
        if isinstance(value, (dict, list, tuple)) or value is None:
            self.node.attrs[key] = _dumps(value)
            self.json_keys.append(key)
        elif isinstance(value, (bool, np.bool_)):
            self.node.attrs[key] = np.bool_(value)
        elif isinstance(value, (int, float, str, np.generic)):
            self.node.attrs[key] = value
        else:
            self.node.attrs[key] = _dumps(value)
            self.json_keys.append(key)

    def finish(self):
        self.node.attrs["json_attributes"] = _dumps(sorted(self.json_keys))


def _dataset(group, name, data, **kw):
    ds = group.create_dataset(name, data=np.asarray(data), **kw)
    if name in UNITS:
        ds.attrs["units"] = UNITS[name]
    elif name.startswith("energy_"):
        ds.attrs["units"] = "J/m (per unit depth)"
    return ds


def _common_attrs(f, fmt: str, command_line: list[str]) -> _Attrs:
    """The /conventions group and the root attributes every vesph file has; returns the root's
    `_Attrs` (the caller adds its own and calls `finish`)."""
    from . import diagnostics

    c = _Attrs(f.create_group("conventions"))
    for k, v in diagnostics.CONVENTIONS.items():
        c[k] = v
    c.finish()
    a = _Attrs(f)
    a["format"] = fmt
    a["format_version"] = FORMAT_VERSION
    a["created"] = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    a["command_line"] = " ".join(command_line)
    return a


def _write(f, result, command_line: list[str], extra_attrs: dict) -> None:

    scene = result.scene
    opts = result.options
    fields = result.fields
    T = np.asarray(result.T, dtype=np.float64)
    n_save = T.size
    n_fluid = int(np.asarray(fields["x"]).shape[1])

    from . import runfile

    f.attrs["config_toml"] = runfile.to_text(
        *runfile.resolved(opts),
        header="resolved configuration of this run: `vesph run --config THIS_FILE.h5` repeats it",
    )

    # particles -----------------------------------------------------------------------------
    gp = f.create_group("particles")
    gp.attrs["description"] = (
        "fluid particles at the save times; row k is the state at T[k] (T[0] = initial state)"
    )
    chunks = (1, n_fluid) if n_fluid else None
    for name, arr in fields.items():
        arr = np.asarray(arr)
        if arr.shape != (n_save, n_fluid):
            raise ValueError(f"field {name!r} has shape {arr.shape}, expected {(n_save, n_fluid)}")
        _dataset(gp, name, arr, chunks=chunks, compression="gzip", compression_opts=4)
    rho = np.asarray(fields["rho"])
    p = (scene.c**2 * (rho.astype(np.float64) - scene.rho0)).astype(rho.dtype)
    ds = _dataset(gp, "p", p, chunks=chunks, compression="gzip", compression_opts=4)
    ds.attrs["definition"] = "p = c^2 (rho - rho0)"
    _dataset(gp, "id", np.arange(n_fluid, dtype=np.int64))
    _dataset(gp, "T", T)
    gv = f.create_group("paraview")
    gv.attrs["description"] = "helpers of the XDMF description (see vesph_jax.paraview)"
    gv.create_dataset("zero", data=np.zeros(n_fluid, dtype=np.asarray(fields["x"]).dtype))

    # series ----------------------------------------------------------------------------------
    gs = f.create_group("series")
    gs.attrs["description"] = "one value per save time T (units d0/V); conventions in /conventions"
    _dataset(gs, "T", T)
    _dataset(gs, "spread", np.asarray(result.spread, dtype=np.float64))
    _dataset(gs, "height", np.asarray(result.height, dtype=np.float64))
    _dataset(gs, "cluster_size", np.asarray(result.cluster_size, dtype=np.int64))
    _dataset(gs, "contact_width", np.asarray(result.contact_width, dtype=np.float64))
    for name, arr in result.energies.items():
        _dataset(gs, f"energy_{name}", np.asarray(arr, dtype=np.float64))
    gs.attrs["energy_note"] = (
        "kinetic, gravitational, elastic energy per unit depth; dissipated = E(0) - their sum"
    )

    # monitor ---------------------------------------------------------------------------------
    gm = f.create_group("monitor")
    gm.attrs["description"] = (
        "per-interval extremes: entry k belongs to the save interval (T[k], T[k+1]], i.e. to the "
        "interval ending at T[k+1]; length n_save - 1"
    )
    gm.attrs["T_end"] = T[1:]
    for name, arr in result.monitor.items():
        arr = np.asarray(arr)
        if arr.shape[0] != n_save - 1:
            raise ValueError(f"monitor {name!r} has length {arr.shape[0]}, expected {n_save - 1}")
        _dataset(gm, name, arr)

    # summary, conventions ------------------------------------------------------------------
    a = _Attrs(f.create_group("summary"))
    for k, v in result.summary.items():
        a[k] = v
    a.finish()
    # root attributes ---------------------------------------------------------------------------
    a = _common_attrs(f, "vesph_jax drop-impact run", command_line)
    a["command_argv"] = list(command_line)
    scene_fields = dataclasses.asdict(scene)
    for k, v in scene_fields.items():
        a[k] = v
    a["scene_fields"] = scene_fields
    opt_fields = dataclasses.asdict(opts)
    for k, v in opt_fields.items():
        if k in scene_fields:  # re, wi, beta, dx: the scene is built from them
            continue
        a["dt_option" if k == "dt" else k] = v
    a["run_options"] = opt_fields
    a["time_scale"] = float(scene.time_scale)
    a["impact_speed"] = float(scene.impact_speed)
    a["params"] = dict(result.params)
    for k, v in result.params.items():
        a[f"param_{k}"] = float(v)
    a["dt"] = float(result.dt)
    a["dt_info"] = dict(result.dt_info)
    a["n_steps"] = int(result.n_steps)
    a["n_save"] = int(n_save)
    a["n_fluid"] = int(n_fluid)
    a["timing"] = dict(result.timing)
    a["warnings"] = [str(w) for w in result.warnings]
    a["versions"] = versions()
    cfg = result.solver_config
    a["solver_config"] = dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else repr(cfg)
    for k, v in extra_attrs.items():
        a[k] = v
    a.finish()


def _write_atomic(path: str, fill) -> None:
    """Create the HDF5 file `path` atomically: `fill(h5py.File)` writes a temporary file in the
    same directory, which is renamed over `path` only when complete."""
    import h5py

    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=directory)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            fill(f)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_run(
    path,
    result,
    command_line: list[str] | None = None,
    *,
    xdmf: bool = True,
    extra_attrs: dict | None = None,
) -> str:
    """Write `result` (a `drop_run.DropResult`) to the HDF5 file `path`; returns the path.

    The file appears atomically: it is written to a temporary file in the same directory and
    renamed over `path` only when complete. With `xdmf`, the ParaView description `path` with
    suffix `.xdmf` is written next to it (`paraview.write_xdmf`). `extra_attrs` are added to the
    root attributes (dicts and lists JSON-encoded), e.g. `accuracy_pick` of `vesph run
    --accuracy`.
    """
    path = os.fspath(path)
    if command_line is None:
        command_line = list(sys.argv)
    _write_atomic(path, lambda f: _write(f, result, command_line, extra_attrs or {}))
    if xdmf:
        from .paraview import write_xdmf

        write_xdmf(path)
    return path


def _decode_attrs(node) -> dict:
    raw = {k: node.attrs[k] for k in node.attrs}
    json_keys = set(json.loads(raw.pop("json_attributes", "[]")))
    out = {}
    for k, v in raw.items():
        if isinstance(v, bytes):
            v = v.decode()
        if k in json_keys:
            v = json.loads(v)
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def read_run(path, particles: bool = True) -> dict:
    """Read a file written by `write_run`.

    Returns a dict with
      * "attrs": root attributes (JSON ones decoded: dicts, lists),
      * "summary", "conventions": the attributes of those groups ({} for a run in progress),
      * "series": name -> array [n_save] (T, spread, height, cluster_size, contact_width, energy_*),
      * "monitor": name -> array [n_save − 1] (intervals ending at T[1:]),
      * "particles": name -> array [n_save, n_fluid] (plus id, T), only if `particles`.
    """
    import h5py

    with h5py.File(os.fspath(path), "r") as f:
        out = {
            "attrs": _decode_attrs(f),
            # a run in progress (`ProgressFile`) has neither yet
            "summary": _decode_attrs(f["summary"]) if "summary" in f else {},
            "conventions": _decode_attrs(f["conventions"]) if "conventions" in f else {},
            "series": {k: f["series"][k][()] for k in f["series"]},
            "monitor": {k: f["monitor"][k][()] for k in f["monitor"]},
        }
        if particles:
            out["particles"] = {k: f["particles"][k][()] for k in f["particles"]}
    return out


def write_sweep(path, result, command_line: list[str] | None = None, *, particles: bool = False):
    """Write a `sweep.SweepResult` to one HDF5 file (atomically); returns the path.

    Layout (B members, n_save save times):

    * ``/series/T`` [n_save]; ``/series/spread`` and ``/series/height`` [B, n_save];
    * ``/members/<name>`` [B]: re, wi, beta, h_max, spread_max (= d_max), d_min, bounce,
      min_pair_over_dx, max_mach, dt_bound (each member's own stable Δt bound; the batch ran with
      the smallest, the root attribute ``dt``);
    * ``/monitor/<name>`` [B, n_save − 1];
    * with `particles`: ``/particles/<field>`` [B, n_save, n_fluid];
    * root attributes: ``config_toml`` (the resolved base configuration; the members' re, wi, beta
      are in /members), dt, n_steps, timing, sharded_over_devices (the most devices a
      (sub-)batch's members were spread over; 1: none was spread), warnings (per member),
      versions, command line.
    """
    from . import runfile

    path = os.fspath(path)
    if command_line is None:
        command_line = list(sys.argv)

    def fill(f):
        f.attrs["config_toml"] = runfile.to_text(
            *runfile.resolved(result.options),
            header="resolved base configuration of this sweep (members in /members)",
        )
        gs = f.create_group("series")
        gs.attrs["description"] = "row b is member b of /members; columns are the save times T"
        _dataset(gs, "T", np.asarray(result.T, np.float64))
        _dataset(gs, "spread", np.asarray(result.spread, np.float64))
        _dataset(gs, "height", np.asarray(result.height, np.float64))
        gm = f.create_group("members")
        for k, v in result.members.items():
            gm.create_dataset(k, data=np.asarray(v))
        gmon = f.create_group("monitor")
        for k, v in result.monitor.items():
            _dataset(gmon, k, np.asarray(v))
        if particles:
            gp = f.create_group("particles")
            for k, v in result.fields.items():
                _dataset(gp, k, np.asarray(v), compression="gzip", compression_opts=4)
        a = _common_attrs(f, "vesph_jax drop-impact sweep", command_line)
        a["n_members"] = int(len(result.members["re"]))
        a["dt"] = float(result.dt)
        a["n_steps"] = int(result.n_steps)
        a["timing"] = dict(result.timing)
        a["sharded_over_devices"] = int(result.devices)
        a["warnings"] = [list(w) for w in result.warnings]
        a["versions"] = versions()
        a["scene_fields"] = dataclasses.asdict(result.scene)
        a.finish()

    _write_atomic(path, fill)
    return path


class ProgressFile:
    """The output file of a run in progress, flushed after every chunk (`drop_run.run_drop`).

    Holds ``/particles/<field>`` and ``/particles/T`` for every finished save, ``/series/T``,
    ``/series/spread``, ``/series/height``, ``/monitor/<name>``, and in ``/restart`` everything a
    run needs to go on from the last chunk end: every particle's state (fluid and wall), the
    monitor, the saves done, the step, t, Δt, the steps per save, and the neighbour list's
    static capacities (attributes ``list_max_occupancy``, ``list_cell_capacity``,
    ``list_extra``; the list itself is rebuilt from the positions at every chunk start, so its
    arrays need not be stored). The root attribute ``status`` is "running"; the finished run replaces the file atomically (`write_run`). An
    interrupted run (Ctrl-C, kill) leaves this file readable with every finished chunk, and
    `vesph run --resume FILE` goes on from it. After every chunk the XDMF description of the
    saves so far is rewritten next to it (`paraview.write_xdmf`), so ParaView opens it too.
    """

    def __init__(
        self, path, *, opts, scene, cfg, dt, steps_per_save, n_saves, first, t0, append=False
    ):
        import h5py

        from . import runfile

        self.path = os.fspath(path)
        self.scene, self.cfg = scene, cfg
        if append:
            f = self.f = h5py.File(self.path, "a")
            done = int(f["restart"].attrs["saves_done"])
            # drop rows an interruption may have left beyond the last finished chunk
            for g, n in (("particles", done + 1), ("series", done + 1), ("monitor", done)):
                for k, ds in f[g].items():
                    if k != "id" and ds.shape[0] > n:
                        ds.resize(n, axis=0)
            return
        f = self.f = h5py.File(self.path, "w")
        f.attrs["format"] = "vesph_jax drop-impact run (in progress)"
        f.attrs["status"] = "running"
        f.attrs["config_toml"] = runfile.to_text(*runfile.resolved(opts))
        f.attrs["dt"] = float(dt)
        f.attrs["steps_per_save"] = int(steps_per_save)
        f.attrs["n_save_total"] = int(n_saves) + 1
        f.attrs["d0"] = float(scene.d0)
        gp = f.create_group("particles")
        nf = int(np.asarray(first["x"]).shape[-1])  # 2 n_fluid with mirror images (unfolded)
        for k, v in first.items():
            v = np.asarray(v)
            gp.create_dataset(k, data=v[None], maxshape=(None, nf), chunks=(1, nf))
        gp.create_dataset("T", data=[t0 / scene.time_scale], maxshape=(None,))
        gp.create_dataset("id", data=np.arange(nf, dtype=np.int64))
        gs = f.create_group("series")
        from . import diagnostics

        sp, hh, _, _ = diagnostics.spread_and_height(
            np.asarray(first["x"])[None],
            np.asarray(first["y"])[None],
            d0=scene.d0,
            dx=scene.dx,
            h=cfg.h,
        )
        for k, v in (("T", [t0 / scene.time_scale]), ("spread", sp), ("height", hh)):
            gs.create_dataset(k, data=np.asarray(v, np.float64), maxshape=(None,))
        f.create_group("monitor")
        f.create_group("restart")
        f.flush()

    def set_first(self, first) -> None:
        """Replace the t0 row with the initialised state's fields (its surface flags); flush."""
        for k, v in first.items():
            self.f["particles"][k][0] = np.asarray(v)
        self.f.flush()

    def chunk(self, st, mon, snaps, mons, done: int, capacity: dict | None = None) -> None:
        """Append a finished chunk's saves and replace the restart state (with the neighbour
        list's static capacities `capacity`, `integrator.list_capacity`); flush."""
        from . import diagnostics

        f = self.f
        gp, gs, gm, gr = f["particles"], f["series"], f["monitor"], f["restart"]
        n_new = int(np.asarray(snaps["t"]).shape[0])
        for k in gp:
            if k in ("T", "id"):
                continue
            ds = gp[k]
            ds.resize(ds.shape[0] + n_new, axis=0)
            ds[-n_new:] = np.asarray(snaps[k])
        T_new = np.asarray(snaps["t"], np.float64) / self.scene.time_scale
        sp, hh, _, _ = diagnostics.spread_and_height(
            np.asarray(snaps["x"]),
            np.asarray(snaps["y"]),
            d0=self.scene.d0,
            dx=self.scene.dx,
            h=self.cfg.h,
        )
        for ds, v in ((gp["T"], T_new), (gs["T"], T_new), (gs["spread"], sp), (gs["height"], hh)):
            ds.resize(ds.shape[0] + n_new, axis=0)
            ds[-n_new:] = v
        for name in mons._fields:
            v = np.asarray(getattr(mons, name))
            if name not in gm:
                gm.create_dataset(name, data=v, maxshape=(None,))
            else:
                ds = gm[name]
                ds.resize(ds.shape[0] + n_new, axis=0)
                ds[-n_new:] = v
        for group, tree in (("state", st), ("monitor", mon)):
            items = (
                {fl.name: getattr(tree, fl.name) for fl in dataclasses.fields(tree)}
                if group == "state"
                else tree._asdict()
            )
            g = gr.require_group(group)
            for k, v in items.items():
                v = np.asarray(v)
                if k in g:
                    del g[k]
                g.create_dataset(k, data=v)
        if capacity is not None:
            gr.attrs["list_max_occupancy"] = int(capacity["max_occupancy"])
            cell = capacity.get("cell_list_capacity")
            gr.attrs["list_cell_capacity"] = -1 if cell is None else int(cell)
            gr.attrs["list_extra"] = int(capacity.get("extra", 0))
        gr.attrs["saves_done"] = int(done)
        gr.attrs["t"] = float(np.asarray(st.t))
        gr.attrs["step"] = int(np.asarray(st.step))
        f.flush()
        # ParaView can open the run in progress too: the description of the saves so far
        from .paraview import write_xdmf

        write_xdmf(self.path, h5file=f)
        f.flush()

    def close(self) -> None:
        self.f.close()


def read_restart(path) -> dict:
    """The restart record of a run file in progress (see `ProgressFile`): options, state arrays,
    monitor arrays, saves done, and the saved particle rows so far."""
    import h5py

    from . import runfile

    with h5py.File(os.fspath(path), "r") as f:
        if f.attrs.get("status", "") != "running" or "restart" not in f:
            raise ValueError(f"{path}: not an interrupted run (nothing to resume)")
        gr = f["restart"]
        if "saves_done" not in gr.attrs:
            raise ValueError(f"{path}: no finished chunk to resume from")
        text = f.attrs["config_toml"]
        text = text.decode() if isinstance(text, bytes) else str(text)
        done = int(gr.attrs["saves_done"])
        return {
            "options": runfile.options_from(*runfile.stored_configuration(text, str(path))),
            "state": {k: gr["state"][k][()] for k in gr["state"]},
            "monitor": {k: gr["monitor"][k][()] for k in gr["monitor"]},
            "saves_done": done,
            "dt": float(f.attrs["dt"]),
            "steps_per_save": int(f.attrs["steps_per_save"]),
            "particles": {
                k: f["particles"][k][: done + 1] for k in f["particles"] if k not in ("T", "id")
            },
            "t": f["particles"]["T"][: done + 1],
            "monitor_rows": {k: f["monitor"][k][:done] for k in f["monitor"]},
            # absent in files written before session 10: the list is then sized from the state
            "list_capacity": (
                {
                    "max_occupancy": int(gr.attrs["list_max_occupancy"]),
                    "cell_list_capacity": (
                        None
                        if int(gr.attrs["list_cell_capacity"]) < 0
                        else int(gr.attrs["list_cell_capacity"])
                    ),
                    "extra": int(gr.attrs.get("list_extra", 0)),
                }
                if "list_max_occupancy" in gr.attrs
                else None
            ),
        }
