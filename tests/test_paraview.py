"""The XDMF description of a run file, read back with VTK's own Xdmf reader (the `vtk` wheel from
PyPI, which is what ParaView's "Xdmf Reader" is built on)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

# the vtk wheel is in the `test` extra: a missing reader fails the suite instead of skipping it
import vtkmodules.vtkIOXdmf2 as vtk_xdmf


def test_vtk_reads_every_time_step_and_field(tiny_run_file):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as pipeline

    xdmf = tiny_run_file.with_suffix(".xdmf")
    assert xdmf.exists(), "write_run writes the XDMF file next to the HDF5 file"
    reader = vtk_xdmf.vtkXdmfReader()
    reader.SetFileName(str(xdmf))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(pipeline.TIME_STEPS())
    with h5py.File(tiny_run_file) as f:
        T = f["particles/T"][()]
        data = {
            k: f["particles"][k][()]
            for k in ("x", "y", "vx", "vy", "rho", "p", "txx", "txy", "tyy", "surface")
        }
    assert len(times) == T.size >= 3
    np.testing.assert_allclose(times, T, rtol=1e-12)
    n = data["x"].shape[1]
    moved = 0.0
    for k, t in enumerate(times):
        reader.UpdateTimeStep(t)
        grid = reader.GetOutputDataObject(0)
        assert grid.GetNumberOfPoints() == n
        pts = vtk_to_numpy(grid.GetPoints().GetData())
        np.testing.assert_array_equal(pts[:, 0], data["x"][k])
        np.testing.assert_array_equal(pts[:, 1], data["y"][k])
        np.testing.assert_array_equal(pts[:, 2], 0.0)
        pd = grid.GetPointData()
        for name, arr in data.items():
            if name in ("x", "y"):
                continue
            np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray(name)), arr[k], err_msg=name)
        vel = vtk_to_numpy(pd.GetArray("velocity"))
        np.testing.assert_array_equal(vel[:, 0], data["vx"][k])
        np.testing.assert_array_equal(vel[:, 1], data["vy"][k])
        np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("id")), np.arange(n))
        moved = max(moved, float(np.abs(pts[:, 1] - data["y"][0]).max()))
    assert moved > 0  # the time steps are distinct states, not one row repeated


def test_cli_plot_and_animate(tiny_run_file, tmp_path):
    from PIL import Image

    from vesph_jax.cli import main

    png, gif = tmp_path / "p.png", tmp_path / "a.gif"
    assert main(["plot", str(tiny_run_file), "--out", str(png), "--stress", "p"]) == 0
    assert main(["animate", str(tiny_run_file), "--out", str(gif), "--field", "speed"]) == 0
    with h5py.File(tiny_run_file) as f:
        n_frames = f["particles/T"].shape[0]
    with Image.open(gif) as im:
        assert im.n_frames == n_frames
    with Image.open(png) as im:
        assert im.size[0] > 500
    assert main(["animate", str(tmp_path / "missing.h5")]) == 2


@pytest.mark.parametrize("field", ["surface", "speed", "txy"])
def test_plot_colours_by_any_field(tiny_run_file, tmp_path, field):
    from PIL import Image

    from vesph_jax.plotting import plot_run

    png = tmp_path / f"{field}.png"
    plot_run(tiny_run_file, png, field=field, times=[0.0, 0.2])
    with Image.open(png) as im:
        assert im.size[0] > 500


def test_shapes_panel_rows_and_columns(tiny_run_file, tmp_path):
    """`vesph shapes`: one row per run file, one column per time, and a time outside the run is
    refused (exit 2) instead of silently drawing the last saved state."""
    from PIL import Image

    from vesph_jax.cli import main

    one, two = tmp_path / "one.png", tmp_path / "two.png"
    f = str(tiny_run_file)
    assert main(["shapes", f, "--times", "0,0.2", "--out", str(one), "--field", "p"]) == 0
    assert main(["shapes", f, f, "--times", "0,0.2", "--out", str(two)]) == 0
    with Image.open(one) as a, Image.open(two) as b:
        assert b.size[0] == a.size[0]
        assert b.size[1] > 1.5 * a.size[1]  # the second row
    with h5py.File(tiny_run_file) as h:
        t_end = float(h["particles/T"][-1])
    bad = ["shapes", f, "--times", f"{t_end + 5:g}", "--out", str(tmp_path / "x.png")]
    assert main(bad) == 2
    assert main(["plot", f, "--times", "nan", "--out", str(tmp_path / "y.png")]) == 2


def test_literature_h_max_is_the_spec_table():
    """The paper's h_max values as physics-spec §7 lists them (Xu & Zhou 2024)."""
    from vesph_jax.plotting import literature_h_max

    assert literature_h_max(2.0, 1.0, 0.1) is None  # no bounce
    assert literature_h_max(1.0, 1.0, 0.1) == 0.077
    assert literature_h_max(0.5, 1.0, 0.1) == 0.120
    assert literature_h_max(0.2, 1.0, 0.1) == 0.162
    assert literature_h_max(0.2, 1.0, 0.02) == 0.595
    assert literature_h_max(0.2, 1.0, 0.4) is None
    assert literature_h_max(5.0, 1.0, 0.1) is False  # not a bounce case of the paper
