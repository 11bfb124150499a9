"""Inverse fitting of the Weissenberg number (optionally β) to an observed drop impact.

>>> from vesph_jax.drop_run import RunOptions
>>> from vesph_jax.fit import FitProblem, read_observation, fit
>>> obs = read_observation("observed.csv")          # header T,spread,height (units of spec §6)
>>> prob = FitProblem(RunOptions(re=0.2, beta=0.1, dx=8e-4, precision="float64"), obs)
>>> res = fit(prob, {"wi": 0.3})
>>> res.params["wi"], res.converged

**The loss.** With the model's d(T), h(T) interpolated linearly to the observed times,

    L(θ) = mean_k (d_model(T_k) − d_obs(T_k))²  +  w_h · mean_k (h_model(T_k) − h_obs(T_k))²

over the points that are observed (blank / NaN points are left out of their mean).

**Smooth surrogates.** The diagnostics of spec §6 use max/min over the particles (and a
connected-cluster search on the host). The model side of the loss uses
`smooth_max(x) = τ logsumexp(x/τ)` and `smooth_min(x) = −τ logsumexp(−x/τ)` over all fluid
particles with τ = `tau_factor` · Δx (default 0.02 Δx), so the loss is differentiable
everywhere; its bias against the exact max is at most τ ln k for k particles tied at the
extreme (a few 0.01 Δx), and the cluster search is left out (no fragments break off in the
low-Re bouncing cases this is made for). The height keeps the clip at 0 of spec §6.

**Widths.** The spread of spec §6 is (max x − min x)/d₀ over particle centres, so it depends on
the resolution: a drop at rest measures 1 − O(Δx/d₀). The loss compares edge-to-edge widths
instead: the model's spread + Δx/d₀, and an observation read from a run file (or made by
`Observation.from_run`) gets its own + Δx/d₀; a CSV is taken to hold edge-to-edge widths already
(a measured width). Without this, fitting a coarse model to a finer run's curve is biased by the
constant offset (Δx_model − Δx_obs)/d₀ (measured: +17 % in Wi at 8e-4 against 4e-4).
The height of spec §6 already subtracts Δx/2 and needs no correction.

**Parametrisation.** The optimiser works on θ = ln Wi (and logit β), clipped to the bounds, so
Wi stays positive and β inside (0, 1).

**Gradients.** `gradient="forward"` (default): `jax.jvp` along each fitted parameter (memory
flat in the horizon, cost ~ 3–4 forward runs for one parameter: 3.4 measured in
`benchmarks/gradient_study.py`, session 8); `"reverse"`: `jax.grad` with
the per-step checkpointing of `integrator.rollout` (or `"reverse-nested"`: sub-linear memory).

**Optimiser.** optax L-BFGS with a backtracking (Armijo) line search whose trial points are
forward runs (`optimizer="lbfgs"`, default), or `optax.adam` (`optimizer="adam"`). The optimiser
sees the loss divided by its value at the start point, so L-BFGS's first step (which optax caps
at unit length) is a unit step in ln Wi rather than one of the loss's arbitrary size; where a
step meets negative curvature (Δθ·Δg ≤ 0) the L-BFGS memory is dropped. A trial
point whose run fails (neighbour overflow, non-finite values) has loss +inf, so the line search
never accepts it; a failure at an accepted point reallocates the neighbour list (overflow) or
stops the fit with the reason.

**Time step.** One Δt for the whole fit: the smallest stable step (spec §5) over the bounds of
the fitted parameters and the start point, so no step of the fit changes the program.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from .drop_run import DROP_SOLVER_DEFAULTS, RunOptions, _dtype, choose_dt

FIT_PARAMS = ("wi", "beta")


# --------------------------------------------------------------------------------------------
# observations
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Observation:
    """An observed impact in the dimensionless units of spec §6 (NaN: not observed).

    Attributes:
        T: [n] times, units d₀/V, increasing.
        spread: [n] d(T)/d₀ (NaN where not observed).
        height: [n] h(T)/d₀ (NaN where not observed).
        source: where it came from (path or description).
    """

    T: np.ndarray
    spread: np.ndarray
    height: np.ndarray
    source: str = ""

    def __post_init__(self):
        self.T = np.asarray(self.T, np.float64)
        self.spread = np.asarray(self.spread, np.float64)
        self.height = np.asarray(self.height, np.float64)
        n = self.T.shape
        if self.T.ndim != 1 or self.spread.shape != n or self.height.shape != n:
            raise ValueError(
                "observation: T, spread and height must be 1-D arrays of one length, got "
                f"{self.T.shape}, {self.spread.shape}, {self.height.shape}"
            )
        if self.T.size == 0 or not np.all(np.isfinite(self.T)):
            raise ValueError("observation: T must be non-empty and finite")
        if np.any(np.diff(self.T) <= 0):
            raise ValueError("observation: T must be strictly increasing")
        if self.T[0] < 0:
            raise ValueError(f"observation: T must be >= 0, got {self.T[0]}")
        if not (np.isfinite(self.spread).any() or np.isfinite(self.height).any()):
            raise ValueError("observation: no observed spread or height value")

    @classmethod
    def from_run(cls, res) -> Observation:
        """The observation of a `run_drop` result, its spread turned into the edge-to-edge
        width d + Δx/d₀ (module docstring, "Widths")."""
        sc = res.scene
        return cls(res.T, res.spread + sc.dx / sc.d0, res.height, f"run at dx = {sc.dx:g} m")

    def with_noise(self, rel: float, seed: int = 0) -> Observation:
        """A copy with Gaussian noise of `rel` × each value's magnitude (observed points only)."""
        rng = np.random.default_rng(seed)
        return Observation(
            self.T,
            self.spread * (1 + rel * rng.standard_normal(self.T.size)),
            self.height * (1 + rel * rng.standard_normal(self.T.size)),
            f"{self.source} + {rel:g} relative noise (seed {seed})",
        )

    def window(self, t_min: float = 0.0, t_max: float = math.inf) -> Observation:
        """The observed points with t_min ≤ T ≤ t_max."""
        k = (self.T >= t_min) & (self.T <= t_max)
        return Observation(self.T[k], self.spread[k], self.height[k], self.source)


def _csv_value(text: str, path: str, line: int, name: str) -> float:
    text = text.strip()
    if text == "" or text.lower() == "nan":
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{path}, line {line}: {name} {text!r} is not a number") from None


def read_observation(path: str) -> Observation:
    """An observation from a run's HDF5 file (`/series/T`, `spread`, `height`; the spread turned
    into the edge-to-edge width + Δx/d₀) or a CSV file with the header `T,spread,height` (spread
    taken as an edge-to-edge width; blank cells: not observed)."""
    import os

    if not os.path.exists(path):
        raise FileNotFoundError(f"observation file {path!r} does not exist")
    if path.endswith((".h5", ".hdf5")):
        import h5py

        with h5py.File(path, "r") as f:
            if "series" not in f or not {"T", "spread", "height"} <= set(f["series"]):
                raise ValueError(f"{path}: no /series/T, /series/spread, /series/height")
            s = f["series"]
            T, d, h = s["T"][()], s["spread"][()], s["height"][()]
            dx, d0 = float(f.attrs.get("dx", 0.0)), float(f.attrs.get("d0", 1.0))
        if np.ndim(d) != 1:
            raise ValueError(f"{path}: a sweep file holds several curves; fit one run's file")
        return Observation(T, d + dx / d0, h, f"{path} (spread + dx/d0 = {dx / d0:g})")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty file")
    header = [c.strip() for c in rows[0]]
    if header != ["T", "spread", "height"]:
        raise ValueError(f"{path}: the header must be 'T,spread,height', got {','.join(header)!r}")
    T, d, h = [], [], []
    for k, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 3:
            raise ValueError(f"{path}, line {k}: expected 3 columns, got {len(row)}")
        t = _csv_value(row[0], path, k, "T")
        if not math.isfinite(t):
            raise ValueError(f"{path}, line {k}: T must be given")
        T.append(t)
        d.append(_csv_value(row[1], path, k, "spread"))
        h.append(_csv_value(row[2], path, k, "height"))
    return Observation(np.array(T), np.array(d), np.array(h), path)


def write_observation_csv(path: str, obs: Observation) -> None:
    """Write `obs` as CSV `T,spread,height` (blank where not observed)."""

    def cell(v):
        return "" if not np.isfinite(v) else repr(float(v))

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["T", "spread", "height"])
        for t, d, h in zip(obs.T, obs.spread, obs.height, strict=True):
            w.writerow([repr(float(t)), cell(d), cell(h)])


# --------------------------------------------------------------------------------------------
# differentiable diagnostics
# --------------------------------------------------------------------------------------------


def smooth_spread_height(x, y, *, d0: float, dx: float, tau: float, y_wall: float = 0.0):
    """Differentiable d(T) and h(T) for snapshots x, y [n_save, n_fluid] (jax arrays).

    d = (smooth_max x − smooth_min x)/d₀, h = max(smooth_min y − Δx/2 − y_wall, 0)/d₀, with
    smooth_max(x) = τ logsumexp(x/τ) (module docstring). Returns two arrays [n_save].
    """
    import jax.numpy as jnp
    from jax.scipy.special import logsumexp

    smax = tau * logsumexp(x / tau, axis=-1)
    smin = -tau * logsumexp(-x / tau, axis=-1)
    ymin = -tau * logsumexp(-y / tau, axis=-1)
    return (smax - smin) / d0, jnp.maximum(ymin - 0.5 * dx - y_wall, 0.0) / d0


# --------------------------------------------------------------------------------------------
# the problem
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Evaluation:
    """The loss (and its gradient in θ) at one parameter point, with the model's curves."""

    loss: float
    grad: np.ndarray  # [P] dL/dθ (θ = ln Wi, logit β)
    params: dict
    spread: np.ndarray  # model d at the model's save times
    height: np.ndarray
    wall: float


def _to_theta(name: str, v: float) -> float:
    """The optimiser's coordinate of one parameter: ln Wi, logit β."""
    return math.log(v) if name == "wi" else math.log(v / (1 - v))


def _from_theta(name: str, t, xp):
    """Inverse of `_to_theta` with the array module `xp` (numpy or jax.numpy)."""
    return xp.exp(t) if name == "wi" else 1 / (1 + xp.exp(-t))


class FitProblem:
    """The compiled loss of one observation for one scene (see the module docstring).

    Args:
        opts: the scene and solver (its `wi`/`beta` are only the values of parameters that are
            not fitted); use float64 for fitting.
        obs: the observation.
        params: the fitted parameters, a subset of ("wi", "beta").
        height_weight: w_h of the loss.
        tau_factor: τ/Δx of the smooth max/min.
        bounds: {name: (low, high)}; defaults wi (0.01, 100), beta (0.001, 0.999).
        gradient: "forward", "reverse" or "reverse-nested".
        capacity_margin: neighbour capacity as a multiple of what a forward run at the start
            point needed.
    """

    def __init__(
        self,
        opts: RunOptions,
        obs: Observation,
        params: Sequence[str] = ("wi",),
        *,
        height_weight: float = 1.0,
        tau_factor: float = 0.02,
        bounds: dict | None = None,
        gradient: str = "forward",
        capacity_margin: float = 1.3,
    ):
        params = tuple(params)
        if not params or len(set(params)) != len(params) or not set(params) <= set(FIT_PARAMS):
            raise ValueError(f"params must be distinct names from {FIT_PARAMS}, got {params!r}")
        if gradient not in ("forward", "reverse", "reverse-nested"):
            raise ValueError(
                f"gradient must be 'forward', 'reverse' or 'reverse-nested', got {gradient!r}"
            )
        if not (math.isfinite(height_weight) and height_weight >= 0):
            raise ValueError(f"height_weight must be >= 0, got {height_weight!r}")
        if not (math.isfinite(tau_factor) and tau_factor > 0):
            raise ValueError(f"tau_factor must be > 0, got {tau_factor!r}")
        if not capacity_margin >= 1:
            raise ValueError(f"capacity_margin must be >= 1, got {capacity_margin!r}")
        opts.validate()
        self.bounds = {"wi": (0.01, 100.0), "beta": (0.001, 0.999)}
        for k, v in (bounds or {}).items():
            if k not in FIT_PARAMS:
                raise ValueError(f"bounds: unknown parameter {k!r}; valid: {FIT_PARAMS}")
            lo, hi = float(v[0]), float(v[1])
            if not 0 < lo < hi or (k == "beta" and hi >= 1):
                raise ValueError(f"bounds[{k!r}] must satisfy 0 < low < high (< 1 for beta)")
            self.bounds[k] = (lo, hi)
        self.opts, self.obs, self.params = opts, obs, params
        self.height_weight, self.tau_factor, self.gradient = height_weight, tau_factor, gradient
        self.capacity_margin = capacity_margin
        self.dtype = _dtype(opts.precision)
        self.scene = opts.drop()
        solver = {**DROP_SOLVER_DEFAULTS, **opts.solver}
        self.cfg, self.st = self.scene.build(self.dtype, shifting=opts.shifting, **solver)
        self.n_saves = int(math.ceil(obs.T[-1] / opts.save_every - 1e-9))
        if self.n_saves < 1:
            raise ValueError("observation: the last observed T must be > 0")
        self._set_dt()
        from .integrator import Simulator

        self.sim = Simulator(self.cfg, self.st.n)
        self.capacity = 0
        self._fns: dict = {}
        self.n_simulations = 0

    # ------------------------------------------------------------------------------------
    def _set_dt(self):
        from .timestep import steps_per_interval

        corners = [{}]
        for k in self.params:
            corners = [dict(c, **{k: b}) for c in corners for b in self.bounds[k]]
        corners.append({})
        dts, infos = [], []
        for c in corners:
            o = dataclasses.replace(self.opts, **c)
            dt, info = choose_dt(o, o.drop(), self.cfg.h)
            dts.append(dt)
            infos.append(info)
        self.interval = self.opts.save_every * self.scene.time_scale
        self.steps_per_save, self.dt = steps_per_interval(self.interval, min(dts))
        self.v_bound = max(i["v_bound"] for i in infos)
        self.T_model = np.arange(self.n_saves + 1) * self.opts.save_every

    def theta(self, values: dict):
        """θ (the optimiser's coordinates) of parameter values {name: value}."""
        out = []
        for k in self.params:
            v = float(values[k])
            lo, hi = self.bounds[k]
            if not lo <= v <= hi:
                raise ValueError(f"{k} = {v} lies outside the fit bounds [{lo}, {hi}]")
            out.append(_to_theta(k, v))
        return np.array(out)

    def values(self, theta) -> dict:
        """Parameter values of θ (clipped to the bounds)."""
        out = {}
        for k, t in zip(self.params, np.asarray(theta, np.float64), strict=True):
            lo, hi = self.bounds[k]
            out[k] = min(max(float(_from_theta(k, t, np)), lo), hi)
        return out

    def _theta_bounds(self):
        lo = [_to_theta(k, self.bounds[k][0]) for k in self.params]
        hi = [_to_theta(k, self.bounds[k][1]) for k in self.params]
        return np.array(lo), np.array(hi)

    # ------------------------------------------------------------------------------------
    def size_capacity(self, values: dict) -> int:
        """Run forward once at `values` (host driver, reallocating on overflow) and set the
        traced rollout's neighbour capacity to `capacity_margin` × what it needed."""
        o = dataclasses.replace(self.opts, **values)
        prm = o.drop().params(self.dtype)
        res = self.sim.simulate(
            self.st,
            prm,
            dt=self.dt,
            steps_per_save=self.steps_per_save,
            n_saves=self.n_saves,
            v_bound=self.v_bound,
        )
        self.n_simulations += 1
        self._set_capacity(int(math.ceil(res.capacity * self.capacity_margin)))
        return self.capacity

    def _set_capacity(self, capacity: int):
        self.nbrs, _ = self.sim.allocate_at_least(self.st, capacity)
        self.capacity = int(self.nbrs.max_occupancy)
        self._fns = {}

    def _model(self, theta):
        """Traced: θ → (d [n_save+1], h [n_save+1], err) of a full rollout."""
        import jax.numpy as jnp

        from . import integrator

        values = {}
        lo, hi = self._theta_bounds()
        theta = jnp.clip(theta, jnp.asarray(lo, theta.dtype), jnp.asarray(hi, theta.dtype))
        for k, t in zip(self.params, theta, strict=True):
            values[k] = _from_theta(k, t, jnp)
        prm = self.scene.params(self.dtype, **values)
        st0 = integrator.initialise(self.st, self.nbrs, prm, self.cfg)
        ckpt = {"forward": True, "reverse": True, "reverse-nested": "nested"}[self.gradient]
        _, _, mons, snaps = integrator.rollout(
            st0,
            self.nbrs,
            prm,
            self.cfg,
            jnp.asarray(self.dt, self.dtype),
            steps_per_save=self.steps_per_save,
            n_saves=self.n_saves,
            v_bound=jnp.asarray(self.v_bound, self.dtype),
            checkpoint=ckpt,
        )
        nf = self.cfg.n_fluid
        x = jnp.concatenate([st0.x[None, :nf], snaps["x"]])
        y = jnp.concatenate([st0.y[None, :nf], snaps["y"]])
        if self.cfg.mirror_x:  # the whole drop: the particles and their images (x → −x)
            from .symmetry import unfold

            whole = unfold({"x": x, "y": y}, xp=jnp)
            x, y = whole["x"], whole["y"]
        d, h = smooth_spread_height(
            x, y, d0=self.scene.d0, dx=self.scene.dx, tau=self.tau_factor * self.scene.dx
        )
        return d + self.scene.dx / self.scene.d0, h, jnp.max(mons.err)

    def _loss_from_series(self, d, h):
        import jax.numpy as jnp

        T = jnp.asarray(self.T_model, d.dtype)
        obs = self.obs
        total = jnp.zeros((), d.dtype)
        for series, target, w in ((d, obs.spread, 1.0), (h, obs.height, self.height_weight)):
            ok = np.isfinite(target)
            if w == 0 or not ok.any():
                continue
            model = jnp.interp(jnp.asarray(obs.T[ok], d.dtype), T, series)
            total = total + w * jnp.mean((model - jnp.asarray(target[ok], d.dtype)) ** 2)
        return total

    def _loss_aux(self, theta):
        d, h, err = self._model(theta)
        return self._loss_from_series(d, h), (d, h, err)

    def forward_fn(self) -> Callable:
        """Jitted θ → (loss, (d, h, err)): one forward rollout."""
        if "fwd" not in self._fns:
            import jax

            self._fns["fwd"] = jax.jit(self._loss_aux)
        return self._fns["fwd"]

    def loss_fn(self) -> Callable:
        """θ → loss of `forward_fn` (+inf where the run failed), for the line search."""
        import jax.numpy as jnp

        fwd = self.forward_fn()

        def f(theta):
            loss, (_, _, err) = fwd(theta)
            return jnp.where(err == 0, loss, jnp.inf)

        return f

    def value_and_grad_fn(self) -> Callable:
        """Jitted θ → (loss, dL/dθ, (d, h, err)) with the configured gradient mode."""
        if "vg" not in self._fns:
            import jax
            import jax.numpy as jnp

            P = len(self.params)
            if self.gradient == "forward":

                def vg(theta):
                    def one(v):
                        return jax.jvp(self._loss_aux, (theta,), (v,), has_aux=True)

                    loss, dl, aux = jax.vmap(one, out_axes=(None, 0, None))(
                        jnp.eye(P, dtype=theta.dtype)
                    )
                    return loss, dl, aux
            else:

                def vg(theta):
                    (loss, aux), g = jax.value_and_grad(self._loss_aux, has_aux=True)(theta)
                    return loss, g, aux

            self._fns["vg"] = jax.jit(vg)
        return self._fns["vg"]

    def evaluate(self, values: dict, *, with_grad: bool = True) -> Evaluation:
        """Loss (and gradient) at parameter values; reallocates the list on overflow and raises
        `FitError` on any other failure of the run."""
        import jax
        import jax.numpy as jnp

        from .integrator import ERR_OVERFLOW, SimulationError

        if self.capacity == 0:
            self.size_capacity(values)
        theta = jnp.asarray(self.theta(values), self.dtype)
        for _ in range(4):
            t0 = time.perf_counter()
            if with_grad:
                loss, g, (d, h, err) = jax.block_until_ready(self.value_and_grad_fn()(theta))
            else:
                loss, (d, h, err) = jax.block_until_ready(self.forward_fn()(theta))
                g = jnp.full(len(self.params), jnp.nan)
            self.n_simulations += 1
            err = int(err)
            if err & ERR_OVERFLOW:
                self._set_capacity(int(math.ceil(self.capacity * self.capacity_margin)))
                continue
            if err:
                e = SimulationError(err, -1, float("nan"))
                raise FitError(f"the run at {values} failed: {e}")
            return Evaluation(
                float(loss),
                np.asarray(g, np.float64),
                dict(values),
                np.asarray(d),
                np.asarray(h),
                time.perf_counter() - t0,
            )
        raise FitError(f"neighbour overflow at {values} after 4 reallocations")


class FitError(RuntimeError):
    """The fit cannot go on (a failed run)."""


# --------------------------------------------------------------------------------------------
# the fit
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class FitResult:
    """Outcome of `fit`: fitted values, convergence and its reason, the history, the curves."""

    params: dict  # fitted values
    start: dict
    converged: bool
    message: str
    history: list  # per iteration: iter, params, loss, grad, wall; then the fitted values' run
    n_simulations: int  # rollouts run (a forward-mode value+gradient counts as one)
    wall: float  # seconds, compile included
    model_T: np.ndarray
    model_spread: np.ndarray
    model_height: np.ndarray
    observation: Observation
    settings: dict


def fit(
    problem: FitProblem,
    init: dict,
    *,
    optimizer: str = "lbfgs",
    max_iter: int = 20,
    learning_rate: float = 0.1,
    xtol: float = 2e-3,
    gtol: float = 1e-9,
    progress: Callable[[dict], None] | None = None,
) -> FitResult:
    """Fit `problem.params` from `init` ({name: start value}) with optax.

    Converged when a step changes every fitted ln-value by less than `xtol` (0.2 % of Wi) or the
    gradient norm falls below `gtol`; otherwise `converged` is False with the reason in
    `message` (iterations spent, line search stalled, run failed).
    """
    import jax.numpy as jnp
    import optax

    if optimizer not in ("lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    missing = set(problem.params) - set(init)
    if missing:
        raise ValueError(f"init must give a start value for {sorted(missing)}")
    t_start = time.perf_counter()
    start = {k: float(init[k]) for k in problem.params}
    theta = jnp.asarray(problem.theta(start), problem.dtype)
    lo, hi = (jnp.asarray(b, problem.dtype) for b in problem._theta_bounds())
    if optimizer == "lbfgs":
        opt = optax.lbfgs(
            memory_size=5,
            linesearch=optax.scale_by_backtracking_linesearch(
                max_backtracking_steps=6, decrease_factor=0.5, max_learning_rate=1.0
            ),
        )
    else:
        opt = optax.adam(learning_rate)
    state = opt.init(theta)
    prev = None
    scale = 1.0
    last_step = math.inf
    history: list = []
    converged, message = False, ""
    ev = None
    for it in range(max_iter):
        try:
            ev = problem.evaluate(problem.values(theta))
        except FitError as e:
            message = f"stopped at iteration {it}: {e}"
            break
        row = {
            "iter": it,
            **ev.params,
            "loss": ev.loss,
            "grad": ev.grad.tolist(),
            "wall": time.perf_counter() - t_start,
        }
        history.append(row)
        if progress is not None:
            progress(row)
        g = jnp.asarray(ev.grad, problem.dtype)
        if not np.all(np.isfinite(ev.grad)):
            message = f"non-finite gradient at iteration {it}: {ev.grad}"
            break
        if float(jnp.linalg.norm(g)) < gtol:
            converged, message = True, f"gradient norm below {gtol:g} at iteration {it}"
            break
        if it == 0:
            # the optimiser sees L / L(start): L-BFGS's first step is then a unit step in θ
            # (optax caps it at 1/|g|), not |g| of whatever units the loss has
            scale = 1.0 / ev.loss if ev.loss > 0 and math.isfinite(ev.loss) else 1.0
        gs = g * scale
        if optimizer == "lbfgs":
            if prev is not None and float(jnp.vdot(theta - prev[0], gs - prev[1])) <= 0:
                state = opt.init(theta)  # negative curvature along the step: drop the memory
            prev = (theta, gs)
            upd_fn = _lbfgs_update(problem, opt)
            updates, state = upd_fn(
                gs,
                state,
                theta,
                jnp.asarray(ev.loss * scale, problem.dtype),
                jnp.asarray(scale, problem.dtype),
            )
            n_ls, decrease_error = _linesearch_info(state)
            problem.n_simulations += n_ls
            if decrease_error > 0 and last_step < 10 * xtol:
                converged = True
                message = (
                    f"line search found no further decrease at iteration {it} after a step "
                    f"of {last_step:.2g} < 10 xtol in ln-parameters"
                )
                break
            if decrease_error > 0:
                message = (
                    f"line search failed at iteration {it} (Wi = {ev.params.get('wi')}): no step "
                    "along the gradient lowers the loss, so the gradient is not a descent "
                    "direction here; past some horizon the tangent of the rollout grows "
                    "chaotically (benchmarks/results/README.md). Shorten the observed window "
                    "(--t-end) or use grid_search"
                )
                break
        else:
            updates, state = opt.update(gs, state, theta)
        new = jnp.clip(optax.apply_updates(theta, updates), lo, hi)
        step = float(jnp.max(jnp.abs(new - theta)))
        last_step = step
        theta = new
        if step < xtol:
            converged = True
            message = f"step below xtol = {xtol:g} in ln-parameters at iteration {it}"
            break
    else:
        message = (
            f"not converged after max_iter = {max_iter} iterations (last step changed the "
            "parameters by more than xtol); raise max_iter or start closer"
        )
    final = problem.values(theta)
    try:
        # with the gradient: the program the iterations compiled (a forward-only one would be
        # compiled for this run alone), and the final row says how flat the loss is there
        ev_final = problem.evaluate(final)
        history.append(
            {
                "iter": len(history),
                **final,
                "loss": ev_final.loss,
                "grad": ev_final.grad.tolist(),
                "wall": time.perf_counter() - t_start,
            }
        )
        d, h = ev_final.spread, ev_final.height
    except FitError as e:
        converged, message = False, f"{message}; the final run failed: {e}"
        d = h = np.full(problem.n_saves + 1, np.nan)
    return FitResult(
        params=final,
        start=start,
        converged=converged,
        message=message,
        history=history,
        n_simulations=problem.n_simulations,
        wall=time.perf_counter() - t_start,
        model_T=problem.T_model,
        model_spread=d,
        model_height=h,
        observation=problem.obs,
        settings={
            "params": list(problem.params),
            "optimizer": optimizer,
            "gradient": problem.gradient,
            "max_iter": max_iter,
            "xtol": xtol,
            "height_weight": problem.height_weight,
            "tau_factor": problem.tau_factor,
            "bounds": {k: problem.bounds[k] for k in problem.params},
            "dt": problem.dt,
            "steps_per_save": problem.steps_per_save,
            "n_saves": problem.n_saves,
            "capacity": problem.capacity,
        },
    )


def _lbfgs_update(problem: FitProblem, opt):
    """The jitted optax L-BFGS update, its line search evaluating forward runs."""
    if "lbfgs" not in problem._fns:
        import jax

        loss = problem.loss_fn()

        def upd(g, state, theta, value, scale):
            return opt.update(
                g, state, theta, value=value, grad=g, value_fn=lambda t: loss(t) * scale
            )

        problem._fns["lbfgs"] = jax.jit(upd)
    return problem._fns["lbfgs"]


def _linesearch_info(state) -> tuple[int, float]:
    """(forward runs, Armijo decrease error) of the last backtracking line search; a positive
    error means it found no step with sufficient decrease."""
    import optax

    ls = optax.tree.get(state, "info", None)
    if ls is not None and hasattr(ls, "num_linesearch_steps"):
        return int(ls.num_linesearch_steps), float(ls.decrease_error)
    return 0, 0.0


def grid_search(problem: FitProblem, name: str, values: Sequence[float]) -> list[dict]:
    """Forward loss at each value of one parameter (the other fitted ones at `problem.opts`)."""
    rows = []
    for v in values:
        p = {k: getattr(problem.opts, k) for k in problem.params}
        p[name] = float(v)
        ev = problem.evaluate(p, with_grad=False)
        rows.append({**p, "loss": ev.loss})
    return rows


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------


def write_fit(prefix: str, res: FitResult, command_line: list[str] | None = None) -> list[str]:
    """Write `PREFIX.json` (fitted values, settings, history, model and observed curves) and
    `PREFIX.png` (fit against observation, loss history). Returns the paths."""
    from .io import versions

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v

    obs = res.observation
    doc = {
        "fitted": res.params,
        "start": res.start,
        "converged": res.converged,
        "message": res.message,
        "n_simulations": res.n_simulations,
        "wall_s": res.wall,
        "settings": res.settings,
        "history": res.history,
        "model": {
            "T": res.model_T.tolist(),
            "spread": [clean(float(v)) for v in res.model_spread],
            "height": [clean(float(v)) for v in res.model_height],
        },
        "observation": {
            "source": obs.source,
            "T": obs.T.tolist(),
            "spread": [clean(float(v)) for v in obs.spread],
            "height": [clean(float(v)) for v in obs.height],
        },
        "command_line": command_line or [],
        "versions": versions(),
    }
    paths = [prefix + ".json", prefix + ".png"]
    with open(paths[0], "w") as fh:
        json.dump(doc, fh, indent=1)
    plot_fit(res, paths[1])
    return paths


def plot_fit(res: FitResult, path: str) -> None:
    """Observed and fitted d(T), h(T), and the loss over the iterations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs = res.observation
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    label = ", ".join(f"{k} = {v:.4g}" for k, v in res.params.items())
    for a, model, o, name in (
        (ax[0], res.model_spread, obs.spread, "d(T) / d0"),
        (ax[1], res.model_height, obs.height, "h(T) / d0"),
    ):
        ok = np.isfinite(o)
        a.plot(obs.T[ok], o[ok], "k.", ms=4, label="observed")
        a.plot(res.model_T, model, "C3-", label=f"fit ({label})")
        a.set_xlabel("T = t V / d0")
        a.set_ylabel(name)
        a.legend(fontsize=8)
    it = [r["iter"] for r in res.history]
    ax[2].semilogy(it, [max(r["loss"], 1e-30) for r in res.history], "o-")
    ax[2].set_xlabel("iteration")
    ax[2].set_ylabel("loss")
    ax[2].set_title(("converged" if res.converged else "NOT converged"), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
