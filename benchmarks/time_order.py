"""Temporal order: positions/τ at T_end for Δt = auto/f, against the finest."""
import sys, json
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
from vesph_jax.drop_run import RunOptions, run_drop
dx = float(sys.argv[1]); t_end = float(sys.argv[2]); solver = json.loads(sys.argv[3]); facs = [int(f) for f in sys.argv[4].split(",")]
shifting = solver.pop("shifting", True)
base = None; res = {}
for f in facs:
    kw = dict(dx=dx, precision="float64", t_end=t_end, save_every=t_end, shifting=shifting, solver={"mirror_x": True, **solver})
    if base is not None:
        kw["dt"] = base / f
    r = run_drop(RunOptions(**kw))
    if base is None: base = r.dt
    fl = r.fields
    res[f] = {k: np.asarray(fl[k][-1]) for k in ("x", "y", "vx", "vy", "txx", "rho") if k in fl}
    print(f, r.dt, r.n_steps, {k: v.shape for k, v in res[f].items()}, flush=True)
ref = res[facs[-1]]
prev = None
for f in facs[:-1]:
    e = {k: float(np.sqrt(np.mean((res[f][k] - ref[k]) ** 2))) for k in ref}
    line = {k: f"{v:.3e}" for k, v in e.items()}
    if prev is not None:
        line.update({"order_" + k: round(float(np.log2(prev[k] / e[k])), 2) for k in ("x", "vx", "txx", "rho") if k in e and e[k] > 0})
    print(f, line, flush=True)
    prev = e
