"""The drop diagnostics (physics-spec §6 conventions) on particle sets whose answers are known by
construction: a rectangular block of lattice particles resting on the wall, the same block lifted
off it, and a stray particle that is not part of the block."""

from __future__ import annotations

import numpy as np

from vesph_jax import diagnostics

D0, DX = 0.02, 1e-3
H = 1.5 * DX


def block(nx: int, ny: int, lift: float = 0.0):
    """nx × ny lattice particles, x centred on 0, the lowest row at ½Δx + lift above y = 0."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = (i.ravel() - (nx - 1) / 2) * DX
    y = (j.ravel() + 0.5) * DX + lift
    return x, y


def test_block_on_the_wall():
    x, y = block(21, 5)
    d, hh, sizes, w = diagnostics.spread_and_height(x[None], y[None], d0=D0, dx=DX, h=H)
    # the lowest row spans 20 Δx, as does the whole block
    np.testing.assert_allclose(w, [20 * DX / D0], rtol=1e-12)
    np.testing.assert_allclose(d, [20 * DX / D0], rtol=1e-12)
    np.testing.assert_allclose(hh, [0.0], atol=1e-15)
    assert sizes[0] == 21 * 5


def test_lifted_block_has_no_contact_width():
    x, y = block(21, 5, lift=2 * DX)
    _, hh, _, w = diagnostics.spread_and_height(x[None], y[None], d0=D0, dx=DX, h=H)
    assert np.isnan(w[0])
    np.testing.assert_allclose(hh, [2 * DX / D0], rtol=1e-12)


def test_a_stray_particle_on_the_wall_does_not_set_the_contact_width():
    # a narrow footprint: a trapezoid whose lowest row is 5 particles wide, widening upwards
    xs, ys = [], []
    for j, nx in enumerate((5, 7, 9, 11)):
        xs.append((np.arange(nx) - (nx - 1) / 2) * DX)
        ys.append(np.full(nx, (j + 0.5) * DX))
    x, y = np.concatenate(xs + [np.array([15 * DX])]), np.concatenate(ys + [np.array([0.5 * DX])])
    d, _, sizes, w = diagnostics.spread_and_height(x[None], y[None], d0=D0, dx=DX, h=H)
    np.testing.assert_allclose(w, [4 * DX / D0], rtol=1e-12)
    np.testing.assert_allclose(d, [10 * DX / D0], rtol=1e-12)
    assert sizes[0] == 5 + 7 + 9 + 11


def test_contact_summary_recession():
    T = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    w = np.array([np.nan, 1.0, 2.0, 1.5, 1.7])
    s = diagnostics.contact_summary(T, w, T_d_min=3.0)
    assert s == {"w_max": 2.0, "T_w_max": 2.0, "w_at_d_min": 1.5, "w_recession": 0.5}
    s = diagnostics.contact_summary(T, np.full(5, np.nan), T_d_min=3.0)
    assert all(np.isnan(v) for v in s.values())


def test_run_file_holds_the_contact_width(tiny_run_file):
    """`vesph run` writes w(T) as `/series/contact_width` (units d₀), one value per save; the tiny
    run ends (T = 0.2) long before the drop, released 1.5 d₀ above the wall, reaches it, so
    every value is NaN, as the convention says."""
    import h5py

    with h5py.File(tiny_run_file) as f:
        ds = f["series/contact_width"]
        assert ds.attrs["units"] == "d0"
        w = ds[()]
        assert w.shape == f["series/T"].shape
        assert np.all(np.isnan(w))
        # no particle within Δx of the wall (y = 0)
        assert np.all(f["particles/y"][()] > float(f.attrs["dx"]))
        assert "contact_width" in f["conventions"].attrs
