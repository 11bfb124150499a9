"""Inverse fitting of Wi: observation files, the smooth diagnostics, gradients of the fit loss
(forward = reverse = central differences, float64) and an identical-twin fit."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from vesph_jax.drop_run import RunOptions
from vesph_jax.fit import (
    FitProblem,
    Observation,
    fit,
    read_observation,
    smooth_spread_height,
    write_observation_csv,
)

# a small drop that starts just above the wall: impact at T ≈ 0.06, Re = 0.2 so the polymer
# stress acts from the first steps; dx = d0/20 keeps a run at ~1 s
SCENE = dict(wall_half_width=1.2, height=0.56, top=2.0)


def _opts(**kw):
    base = dict(re=0.2, wi=1.0, beta=0.1, dx=1e-3, t_end=0.4, save_every=0.05, precision="float64")
    base.update(kw)
    return RunOptions(scene=dict(SCENE), **base)


def test_csv_round_trip_and_blanks(tmp_path):
    obs = Observation([0.0, 0.5, 1.0], [1.0, np.nan, 1.25], [0.1, 0.2, np.nan], "x")
    p = str(tmp_path / "obs.csv")
    write_observation_csv(p, obs)
    back = read_observation(p)
    np.testing.assert_array_equal(back.T, obs.T)
    np.testing.assert_array_equal(np.isnan(back.spread), np.isnan(obs.spread))
    np.testing.assert_allclose(back.spread[[0, 2]], [1.0, 1.25])
    np.testing.assert_allclose(back.height[:2], [0.1, 0.2])


@pytest.mark.parametrize(
    "text, match",
    [
        ("t,spread,height\n0,1,0\n", "header"),
        ("T,spread,height\n0,abc,0\n", "line 2: spread 'abc'"),
        ("T,spread,height\n0,1,0\n0,1,0\n", "strictly increasing"),
        ("T,spread,height\n0,,\n1,,\n", "no observed"),
        ("T,spread,height\n,1,0\n", "T must be given"),
    ],
)
def test_csv_errors_name_the_problem(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_observation(str(p))


def test_smooth_diagnostics_bound_the_exact_ones():
    """|smooth − exact| ≤ τ ln n for the logsumexp max/min (n particles), the clip kept."""
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.01, 0.01, (3, 50))
    y = rng.uniform(0.0005, 0.01, (3, 50))
    d0, dx, tau = 0.02, 1e-3, 2e-5
    d, h = smooth_spread_height(jnp.asarray(x), jnp.asarray(y), d0=d0, dx=dx, tau=tau)
    d_exact = (x.max(1) - x.min(1)) / d0
    h_exact = np.maximum(y.min(1) - 0.5 * dx, 0) / d0
    bound = tau * math.log(50) / d0
    assert np.all(np.abs(np.asarray(d) - d_exact) <= 2 * bound + 1e-15)
    assert np.all(np.abs(np.asarray(h) - h_exact) <= bound + 1e-15)


@pytest.fixture(scope="module")
def twin():
    """The fit problem and an observation made by its own model at Wi* = 1."""
    prob = FitProblem(_opts(), Observation([0.4], [1.0], [0.0]))  # placeholder for sizing
    ev = prob.evaluate({"wi": 1.0}, with_grad=False)
    obs = Observation(prob.T_model, ev.spread, ev.height, "twin, Wi* = 1")
    prob.obs = obs
    prob._fns = {}
    return prob, obs


def test_forward_reverse_and_central_difference_agree():
    """dL/d ln Wi of the fit loss: jvp = grad (1e-8) and = float64 central differences (1e-4)
    with shifting off (no surface flag can flip between the perturbed runs)."""
    obs = Observation([0.1, 0.2, 0.3], [1.2, 1.35, 1.4], [0.0, 0.0, 0.0])
    g, probs = {}, {}
    for mode in ("forward", "reverse", "reverse-nested"):
        probs[mode] = FitProblem(_opts(shifting=False, t_end=0.3), obs, gradient=mode)
        g[mode] = float(probs[mode].evaluate({"wi": 0.7}).grad[0])
    np.testing.assert_allclose(g["reverse"], g["forward"], rtol=1e-8)
    np.testing.assert_allclose(g["reverse-nested"], g["forward"], rtol=1e-8)
    # the central difference of the loss values (the primal outputs of the forward-mode
    # program, already compiled; a forward-only program would give them to round-off)
    t0 = math.log(0.7)
    eps = 1e-4
    loss = [probs["forward"].evaluate({"wi": math.exp(t0 + s * eps)}).loss for s in (1, -1)]
    fd = (loss[0] - loss[1]) / (2 * eps)
    assert abs(fd - g["forward"]) <= 1e-4 * abs(fd), (fd, g)
    assert abs(fd) > 0


def test_identical_twin_fit_recovers_wi(twin):
    """From Wi = 0.5 the L-BFGS fit of the model's own Wi* = 1 curve recovers Wi* (1 %)."""
    prob, _ = twin
    res = fit(prob, {"wi": 0.5}, max_iter=15)
    assert res.converged, res.message
    assert abs(res.params["wi"] - 1.0) < 0.01, res.history
    losses = [r["loss"] for r in res.history]
    assert losses[-1] < 1e-3 * losses[0]


def test_fit_rejects_bad_input(twin):
    prob, obs = twin
    with pytest.raises(ValueError, match="params must be"):
        FitProblem(_opts(), obs, params=("re",))
    with pytest.raises(ValueError, match="outside the fit bounds"):
        prob.theta({"wi": 1e4})
    with pytest.raises(ValueError, match="optimizer"):
        fit(prob, {"wi": 0.5}, optimizer="newton")
    with pytest.raises(ValueError, match="start value"):
        fit(prob, {})


def test_non_convergence_is_reported(twin):
    prob, _ = twin
    res = fit(prob, {"wi": 0.3}, optimizer="adam", learning_rate=0.01, max_iter=2)
    assert not res.converged
    assert "not converged after max_iter = 2" in res.message


_CLI = [
    "--dx", "1e-3", "--t-end", "0.3", "--re", "0.2", "--precision", "float64", "--quiet",
    "--set", "height=0.56", "--set", "wall_half_width=1.2", "--set", "top=2.0",
    "--set", "save_every=0.05",
]  # fmt: skip


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--param", "re"], "--param must name"),
        (["--init", "0.3,0.2"], "--init gives 2 value(s) for 1"),
        (["--init", "-1"], "wi must be > 0"),
        (["--max-iter", "0"], "--max-iter must be >= 1"),
    ],
)
def test_cli_fit_bad_input(tmp_path, capsys, extra, needle):
    from vesph_jax.cli import main

    obs = tmp_path / "obs.csv"
    obs.write_text("T,spread,height\n0.1,1.1,0\n")
    code = main(["fit", "--observed", str(obs), *_CLI, *extra])
    err = capsys.readouterr().err
    assert code == 2 and needle in err, err


def test_cli_fit_csv_end_to_end(tmp_path, capsys):
    """`vesph fit` on a CSV (blank height cells): history JSON + PNG written, the last stdout line
    is `wi = VALUE` and equals the JSON's; two iterations are not enough → non-convergence is
    reported (exit 1, message on stderr)."""
    import json

    from vesph_jax.cli import main

    obs = tmp_path / "obs.csv"
    obs.write_text("T,spread,height\n0.1,1.05,\n0.2,1.1,\n0.3,1.12,0.0\n")
    out = tmp_path / "f.json"
    code = main(["fit", "--observed", str(obs), *_CLI, "--max-iter", "1", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 1, cap.err
    assert "did not converge" in cap.err
    last = cap.out.strip().splitlines()[-1]
    assert last.startswith("wi = ")
    doc = json.loads(out.read_text())
    assert float(last.split("=")[1]) == pytest.approx(doc["fitted"]["wi"], rel=1e-5)
    assert len(doc["history"]) == 2 and doc["observation"]["height"][:2] == [None, None]
    assert (tmp_path / "f.png").stat().st_size > 0


def test_wrong_gradient_stops_the_fit_with_the_reason(twin, monkeypatch):
    """A gradient that points uphill (as past the chaotic horizon) makes the line search fail;
    the fit must stop, not converged, and say so, instead of creeping along."""
    prob, _ = twin
    real = prob.evaluate

    def uphill(values, with_grad=True):
        ev = real(values, with_grad=with_grad)
        ev.grad = -ev.grad
        return ev

    monkeypatch.setattr(prob, "evaluate", uphill)
    res = fit(prob, {"wi": 0.5}, max_iter=5)
    assert not res.converged
    assert "line search failed at iteration 0" in res.message
