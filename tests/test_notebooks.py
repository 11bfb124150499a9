"""The notebooks in `notebooks/`, executed cell by cell at a coarse resolution (marker `slow`;
`.ci/run` runs it). Cells run in one namespace, in order, as a kernel would run them; a failing
cell fails the test with the cell's number."""

from __future__ import annotations

import json
import os
import pathlib

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
COARSE = {
    "VESPH_NB_DX": "1e-3",
    "VESPH_NB_T_END": "1.6",
    "VESPH_NB_NRES": "40",
    "MPLBACKEND": "Agg",
}
# per notebook: the fit's twin observation needs only the impact and the spreading (T ≤ 0.8
# with the notebook's start 0.1 d₀ above the wall), and its ~12 simulations dominate the suite
PER_NOTEBOOK = {"inverse_fit": {"VESPH_NB_T_END": "0.8"}}


def test_notebooks_exist():
    names = {p.name for p in NOTEBOOKS}
    assert {
        "drop_impact_tour.ipynb",
        "validation.ipynb",
        "sweep.ipynb",
        "inverse_fit.ipynb",
    } <= names


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    env = {**COARSE, **PER_NOTEBOOK.get(path.stem, {}), "VESPH_NB_OUT": str(tmp_path)}
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.chdir(tmp_path)
    nb = json.loads(path.read_text())
    assert nb["nbformat"] == 4
    ns: dict = {"__name__": "__main__"}
    for k, cell in enumerate(nb["cells"]):
        if cell["cell_type"] != "code":
            continue
        src = "".join(cell["source"])
        try:
            exec(compile(src, f"{path.name}[cell {k}]", "exec"), ns)
        except Exception as e:  # pragma: no cover - the failure message is the point
            raise AssertionError(f"{path.name}: cell {k} failed: {e!r}") from e
    plt.close("all")
    if path.stem == "validation":
        # L/dx = 40, the channel's corrected velocity gradient: within 2.5 % of u_bar of the
        # series at the notebook's 20 saves (measured 1.53 %; channel_convergence.py: 1.6 %)
        assert ns["err"] < 0.025
        assert abs(float(ns["txy"][0]) - ns["exact"]) < 1e-6 * abs(ns["exact"])
    if path.stem == "sweep":
        assert os.path.exists(tmp_path / "sweep.h5") and ns["res"].spread.shape[0] == 3
    if path.stem == "inverse_fit":
        print("notebook fit:", ns["res"].params, ns["res"].message)
        assert ns["res"].converged, ns["res"].message
        assert abs(ns["res"].params["wi"] - 1.0) < 0.05  # observation made at Wi* = 1
    if path.stem == "drop_impact_tour":
        from PIL import Image

        assert os.path.exists(tmp_path / "tour_run.xdmf")
        with Image.open(tmp_path / "tour_run.gif") as im:
            assert im.n_frames == ns["res"].T.size  # one frame per save
        for name in ("tour_run.png", "tour_shapes.png"):
            with Image.open(tmp_path / name) as im:
                assert im.size[0] > 500, name
        assert ns["res"].summary["T_contact"] < ns["res"].T[-1]  # the drop reached the wall
