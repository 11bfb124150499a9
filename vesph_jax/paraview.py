"""ParaView: an XDMF (Xdmf2) description of a run's HDF5 file.

`write_xdmf("run.h5")` writes `run.xdmf` next to it. ParaView (File → Open → run.xdmf, "Xdmf
Reader") then shows the fluid particles as points at every save time, with the time values T (in
units of d₀/V) and every particle field of `/particles` (x, y, vx, vy, rho, p, txx, txy, tyy,
surface, id) as point data, plus the velocity as a vector. The XDMF file holds no data: each time
step selects row k of the `/particles/<field>` datasets of the HDF5 file (a hyperslab), so the two
files must stay side by side (the HDF5 file is named relative to the XDMF file).

Positions are in metres with z = 0 (the 2D plane); `/paraview/zero` holds the z column.
"""

from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr

#: Point fields written as scalars (when present in /particles).
SCALARS = ("vx", "vy", "rho", "p", "txx", "txy", "tyy", "surface")

_NUMBER = {
    "f": ("Float", None),
    "i": ("Int", None),
    "u": ("UInt", None),
}


def _number_type(dtype) -> tuple[str, int]:
    kind = dtype.kind
    if kind not in _NUMBER:
        raise TypeError(f"dtype {dtype} cannot be described in XDMF")
    return _NUMBER[kind][0], dtype.itemsize


def _hdf_item(h5name: str, path: str, shape, dtype) -> str:
    ntype, prec = _number_type(dtype)
    dims = " ".join(str(s) for s in shape)
    return (
        f'<DataItem Dimensions="{dims}" NumberType="{ntype}" Precision="{prec}" Format="HDF">'
        f"{h5name}:{path}</DataItem>"
    )


def _row(h5name: str, path: str, k: int, shape, dtype) -> str:
    """Row k of a [n_save, n] dataset as a hyperslab DataItem of n values."""
    n_save, n = shape
    ntype, prec = _number_type(dtype)
    return (
        f'<DataItem ItemType="HyperSlab" Dimensions="{n}" NumberType="{ntype}" '
        f'Precision="{prec}" Type="HyperSlab">'
        f'<DataItem Dimensions="3 2" Format="XML">{k} 0 1 1 1 {n}</DataItem>'
        f"{_hdf_item(h5name, path, shape, dtype)}</DataItem>"
    )


def xdmf_path_of(h5_path: str) -> str:
    """The XDMF file written next to a run file: `run.h5` → `run.xdmf`."""
    return os.path.splitext(os.fspath(h5_path))[0] + ".xdmf"


def write_xdmf(h5_path: str, xdmf_path: str | None = None, *, h5file=None) -> str:
    """Write the XDMF description of the run file `h5_path`; returns the XDMF path.

    Adds `/paraview/zero` (the z coordinate, zeros of shape [n_fluid]) to the HDF5 file if absent.
    `h5file`: the file already open for writing (a run in progress, `io.ProgressFile`, which
    rewrites the description after every chunk); otherwise `h5_path` is opened here.
    """
    import contextlib

    import h5py

    h5_path = os.fspath(h5_path)
    if xdmf_path is None:
        xdmf_path = xdmf_path_of(h5_path)
    if h5file is None:
        with h5py.File(h5_path, "r") as f:
            has_zero = "paraview" in f and "zero" in f["paraview"]
        opened = h5py.File(h5_path, "r" if has_zero else "a")
    else:
        opened = contextlib.nullcontext(h5file)
    with opened as f:
        info = _describe(f)
    return _write(h5_path, xdmf_path, *info)


def _describe(f):
    """(T, n_save, n, fields, id_info, zinfo) of an open run file; adds /paraview/zero."""
    import h5py
    import numpy as np

    gp = f["particles"]
    T = np.asarray(gp["T"][()], dtype=np.float64)
    n_save, n = gp["x"].shape
    if "paraview" not in f:
        g = f.create_group("paraview")
        g.attrs["description"] = "helpers of the XDMF description (see vesph_jax.paraview)"
    g = f["paraview"]
    if "zero" not in g:
        g.create_dataset("zero", data=np.zeros(n, dtype=gp["x"].dtype))
    zero = g["zero"]
    fields = {
        name: (gp[name].shape, gp[name].dtype)
        for name in gp
        if isinstance(gp[name], h5py.Dataset) and gp[name].shape == (n_save, n)
    }
    id_info = (gp["id"].shape, gp["id"].dtype) if "id" in gp else None
    zinfo = (zero.shape, zero.dtype)
    return T, n_save, n, fields, id_info, zinfo


def _write(h5_path, xdmf_path, T, n_save, n, fields, id_info, zinfo) -> str:
    rel = os.path.relpath(os.path.abspath(h5_path), os.path.dirname(os.path.abspath(xdmf_path)))
    h5name = rel.replace(os.sep, "/")
    out = [
        '<?xml version="1.0" ?>',
        '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>',
        '<Xdmf Version="2.0">',
        " <Domain>",
        '  <Grid Name="particles" GridType="Collection" CollectionType="Temporal">',
    ]
    for k in range(n_save):
        out.append(f'   <Grid Name={quoteattr(f"T={T[k]:.6g}")} GridType="Uniform">')
        out.append(f'    <Time Value="{float(T[k])!r}"/>')
        out.append(f'    <Topology TopologyType="Polyvertex" NumberOfElements="{n}"/>')
        out.append('    <Geometry GeometryType="X_Y_Z">')
        out.append("     " + _row(h5name, "/particles/x", k, *fields["x"]))
        out.append("     " + _row(h5name, "/particles/y", k, *fields["y"]))
        out.append("     " + _hdf_item(h5name, "/paraview/zero", *zinfo))
        out.append("    </Geometry>")
        if "vx" in fields and "vy" in fields:
            out.append('    <Attribute Name="velocity" AttributeType="Vector" Center="Node">')
            out.append(
                f'     <DataItem ItemType="Function" Function="JOIN($0, $1, $2)" '
                f'Dimensions="{n} 3">'
            )
            out.append("      " + _row(h5name, "/particles/vx", k, *fields["vx"]))
            out.append("      " + _row(h5name, "/particles/vy", k, *fields["vy"]))
            out.append("      " + _hdf_item(h5name, "/paraview/zero", *zinfo))
            out.append("     </DataItem>")
            out.append("    </Attribute>")
        for name in SCALARS:
            if name in fields:
                out.append(f'    <Attribute Name="{name}" AttributeType="Scalar" Center="Node">')
                out.append("     " + _row(h5name, f"/particles/{name}", k, *fields[name]))
                out.append("    </Attribute>")
        if id_info is not None:
            out.append('    <Attribute Name="id" AttributeType="Scalar" Center="Node">')
            out.append("     " + _hdf_item(h5name, "/particles/id", *id_info))
            out.append("    </Attribute>")
        out.append("   </Grid>")
    out += ["  </Grid>", " </Domain>", "</Xdmf>", ""]
    tmp = xdmf_path + ".tmp"
    with open(tmp, "w", encoding="ascii") as fh:
        fh.write("\n".join(out))
    os.replace(tmp, xdmf_path)
    return xdmf_path


__all__ = ["write_xdmf", "xdmf_path_of"]
