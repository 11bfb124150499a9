"""Start-up planar Poiseuille flow in the periodic SPH channel: convergence against the series.

    python benchmarks/channel_convergence.py [--res 10,20,40,80] [--newtonian-res 10,20,40]
        [--gradient-correction true|false] [--viscous-eta2 0]
        [--out benchmarks/results/channel_convergence]

Cases (L = 10 mm, ρ = 1000 kg/m³, η₀ = 1 Pa·s, F = 1.2 m/s², c = 1 m/s, float64, each to
t = 10 λ₁ of its own λ₁ (the Newtonian case to 10 λ₁ of the first case, ν t/L² = 2.5: steady),
a save every 0.1 λ₁ of the first case):

* `oldroyd_b_E0.25`: E = η₀λ₁/(ρL²) = 0.25, β = 1/9 (physics-spec §8; Waters & King 1970);
* `oldroyd_b_E0.5_beta0.1`: E = 0.5, β = 0.1 (strongly elastic, the edge of issue 3's range);
* `oldroyd_b_E1_beta0.05`: E = 1, β = 0.05 (more elastic; it clusters at the walls after
  ≈ 6.5 λ₁, a tensile instability: τ_xx ≫ p at c = 1 m/s);
* `oldroyd_b_E1_beta0.05_pb10`: the same with a background pressure of 10 Pa
  (`SolverConfig.background_pressure`), which keeps σ_xx compressive;
* `newtonian`: λ₁ = 0, β = 1 (Morris et al. 1997, eq. 22).

For every case and L/Δx: the centreline error max_t |u_c − u_series(y_c, t)| / ū∞ (the two
particle rows next to y = L/2, each against the series at its own y), the profile error
max_t max_i |u_i − u_series(y_i, t)| / ū∞, the error history, and the observed order
p = log2(e(L/Δx) / e(2 L/Δx)), and the closest fluid–fluid pair over the run (the solver's
monitor): a run whose pairs come closer than 0.5 Δx is marked `clustered` (a particle
instability, not an accuracy result). A run that ends with a detected failure
(`SimulationError`) is recorded as `failed` with its cause, step and time, and the later runs
and cases go on; the observed order is taken over the runs that finished (a failed run kept in
the file is not retried: remove it from the JSON to run it again). Runs already in PREFIX.json with the same case, L/Δx
and options are kept (`--cases` picks cases). Writes PREFIX.json and PREFIX.png.

`--gradient-correction` sets `SolverConfig.gradient_correction` (the velocity gradient k B of
Bonet & Lok 1999 in the constitutive law; default: the channel scene's own, `PeriodicLayer`,
which switches it on). Without it the lattice moment of the kernel gradient (1.0067 at
h = 1.5 Δx, physics-spec §2) stiffens the polymer and the Oldroyd-B error stops falling at
2–4 % (`results/README.md`, sessions 5, 9 and 11).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

from vesph_jax.analytic import newtonian_poiseuille, waters_king  # noqa: E402
from vesph_jax.config import SolverConfig  # noqa: E402
from vesph_jax.integrator import SimulationError, Simulator  # noqa: E402
from vesph_jax.scenes.layer import PeriodicLayer  # noqa: E402
from vesph_jax.timestep import stable_dt, steps_per_interval  # noqa: E402

L, RHO, ETA0, F, C = 0.01, 1000.0, 1.0, 1.2, 1.0
NU = ETA0 / RHO
UBAR = F * L * L / (12 * NU)
LAM_REF = 0.25 * RHO * L * L / ETA0  # λ₁ of E = 0.25: the time unit of every case
CASES = {
    "oldroyd_b_E0.25": dict(E=0.25, beta=1 / 9),
    "oldroyd_b_E0.5_beta0.1": dict(E=0.5, beta=0.1),
    "oldroyd_b_E1_beta0.05": dict(E=1.0, beta=0.05),
    "oldroyd_b_E1_beta0.05_pb10": dict(E=1.0, beta=0.05),
    "newtonian": dict(E=0.0, beta=1.0),
}
#: solver options of a case (beyond the channel scene's defaults)
CASE_SOLVER = {"oldroyd_b_E1_beta0.05_pb10": {"background_pressure": 10.0}}
CLUSTER = 0.5  # min fluid-fluid pair distance / Δx below which a run counts as clustered
SAVE_EVERY = 0.1 * LAM_REF  # [s]


def t_end_of(E):
    """10 λ₁ of the case (10 λ₁ of the E = 0.25 case for the Newtonian limit) [s]."""
    return 10 * (E if E > 0 else 0.25) * RHO * L * L / ETA0


def series(y, t, E, beta):
    if E == 0:
        return newtonian_poiseuille(y, t, F=F, L=L, nu=NU)
    return waters_king(y, t, F=F, L=L, nu0=NU, lam=E * RHO * L * L / ETA0, beta=beta)


def run(nres, E, beta, c=C, **cfg_options):
    dx = L / nres
    lam = E * RHO * L * L / ETA0
    lay = PeriodicLayer(dx=dx, width=L / 2, depth=L, c=c, eta=ETA0, top_wall=True, g=0.0)
    cfg, st = lay.build(jnp.float64, **cfg_options)
    prm = lay.params(jnp.float64, lam=lam, beta=beta, gx=F, gy=0.0)
    dt_max, active, _ = stable_dt(
        h=cfg.h, rho0=RHO, c=c, eta0=ETA0, beta=beta, lam=lam, g=0.0, v_bound=3 * UBAR
    )
    t_end = t_end_of(E)
    n_saves = int(round(t_end / SAVE_EVERY))
    nsp, dt = steps_per_interval(t_end / n_saves, dt_max)
    sim = Simulator(cfg, st.n)
    t0 = time.perf_counter()
    res = sim.simulate(st, prm, dt=dt, steps_per_save=nsp, n_saves=n_saves, v_bound=3 * UBAR)
    wall = time.perf_counter() - t0
    f = res.fields
    mp = np.asarray(res.monitor["min_pair"]) / dx
    min_pair = float(mp.min())
    ec, ep = [], []
    for k in range(len(res.t)):
        y, u = f["y"][k], f["vx"][k]
        ref = np.asarray(series(y, res.t[k], E, beta))
        c = np.abs(y - L / 2) < 0.6 * dx
        ec.append(float(np.abs(u[c].mean() - ref[c].mean()) / UBAR))
        ep.append(float(np.max(np.abs(u - ref)) / UBAR))
    return {
        "L_over_dx": nres,
        "n_fluid": cfg.n_fluid,
        "gradient_correction": cfg.gradient_correction,
        "dt": dt,
        "active_limit": active,
        "steps": nsp * n_saves,
        "wall_s": wall,
        "compile_s": res.timing["compile"],
        "t_over_lam_ref": (res.t / LAM_REF).tolist(),
        "centre_err": ec,
        "profile_err": ep,
        "centre_err_max": max(ec),
        "profile_err_max": max(ep),
        "min_pair_over_dx": min_pair,
        "min_pair_over_dx_per_save": mp.tolist(),
        "clustered": bool(min_pair < CLUSTER),
        "centre_u_over_ubar": [
            float(f["vx"][k][np.abs(f["y"][k] - L / 2) < 0.6 * dx].mean() / UBAR)
            for k in range(len(res.t))
        ],
    }


def run_or_failure(nres, E, beta, **kw):
    """`run`, or for a run that ends with a detected failure a record of it (cause, step, time:
    issue 3 asks that every failure be reported), so the later cases still run."""
    try:
        return run(nres, E, beta, **kw)
    except SimulationError as e:
        return {
            "L_over_dx": nres,
            "gradient_correction": kw.get("gradient_correction", True),
            "failed": True,
            "error": str(e),
            "cause": e.cause,
            "step": e.step,
            "t_over_lam_ref": e.time / LAM_REF,  # as the finished runs' times
            "wall_s": math.nan,
        }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--res", default="10,20,40,80")
    ap.add_argument("--newtonian-res", default="10,20,40")
    ap.add_argument("--c", type=float, default=C, help="sound speed [m/s] (default: 1)")
    ap.add_argument(
        "--viscous-eta2",
        type=float,
        default=None,
        help="η²/h² of the Morris viscous term (SolverConfig.viscous_eta2; default: the solver's)",
    )
    ap.add_argument(
        "--gradient-correction",
        choices=("true", "false"),
        default=None,
        help="corrected velocity gradient k B (SolverConfig.gradient_correction; default: the "
        "channel scene's, true)",
    )
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--out", default="benchmarks/results/channel_convergence")
    a = ap.parse_args()
    old = {}
    if os.path.exists(a.out + ".json"):
        with open(a.out + ".json") as fh:
            old = json.load(fh)
    res_ob = [int(v) for v in a.res.split(",")]
    res_n = [int(v) for v in a.newtonian_res.split(",")]
    command = "python " + " ".join(sys.argv)
    doc = {
        "command": command,
        # every invocation that added runs to this file, oldest first
        "commands": old.get("commands", [old["command"]] if old else []) + [command],
        "machine": platform.processor() or platform.machine(),
        "setup": dict(L=L, rho=RHO, eta0=ETA0, F=F, c=a.c, ubar=UBAR, save_every=SAVE_EVERY),
        "viscous_eta2": a.viscous_eta2 if a.viscous_eta2 is not None else SolverConfig.viscous_eta2,
        "cases": dict(old.get("cases", {})),
    }
    if old and (old["setup"] != doc["setup"] or old["viscous_eta2"] != doc["viscous_eta2"]):
        raise SystemExit(f"{a.out}.json was made with another set-up; choose another --out")
    names = a.cases.split(",")
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise SystemExit(f"unknown --cases {unknown}; valid: {', '.join(CASES)}")
    for name in names:
        case = CASES[name]
        ress = res_n if name == "newtonian" else res_ob
        opts = {} if a.viscous_eta2 is None else {"viscous_eta2": a.viscous_eta2}
        if a.gradient_correction is not None:
            opts["gradient_correction"] = a.gradient_correction == "true"
        gc = opts.get("gradient_correction", True)  # the channel scene's default
        saved = doc["cases"].get(name, {})
        same_solver = saved.get("solver", {}) == CASE_SOLVER.get(name, {})
        kept = {
            r["L_over_dx"]: r
            for r in saved.get("runs", [])
            if same_solver and r["gradient_correction"] == gc
        }
        opts.update(CASE_SOLVER.get(name, {}))
        rows = [kept[n] if n in kept else run_or_failure(n, **case, c=a.c, **opts) for n in ress]
        others = [r for n, r in sorted(kept.items()) if n not in ress]
        for r in rows:
            if r.get("failed"):
                print(name, r["L_over_dx"], "FAILED:", r["error"], flush=True)
                continue
            print(name, r["L_over_dx"], f"centre {r['centre_err_max']:.4f}",
                  f"profile {r['profile_err_max']:.4f}", f"min pair {r.get('min_pair_over_dx', math.nan):.3f} dx",
                  "CLUSTERED" if r.get("clustered") else "", f"{r['wall_s']:.1f} s", flush=True)  # fmt: skip
        # the observed order over the consecutive resolutions that finished
        done = [(n, r) for n, r in zip(ress, rows, strict=True) if not r.get("failed")]
        order = {}
        for key in ("centre_err_max", "profile_err_max"):
            order[key] = [
                math.log(r0[key] / r1[key]) / math.log(n1 / n0)
                for (n0, r0), (n1, r1) in zip(done, done[1:], strict=False)
            ]
        doc["cases"][name] = {
            "params": case,
            "solver": CASE_SOLVER.get(name, {}),
            "runs": sorted(rows + others, key=lambda r: r["L_over_dx"]),
            "observed_order_over": [n for n, _ in done],
            "observed_order": order,
        }
        print(name, "order", order, flush=True)
        with open(a.out + ".json", "w") as fh:
            json.dump(doc, fh, indent=1)

    doc["cases"] = {k: doc["cases"][k] for k in CASES if k in doc["cases"]}
    with open(a.out + ".json", "w") as fh:
        json.dump(doc, fh, indent=1)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(
        2, len(doc["cases"]), figsize=(4.7 * len(doc["cases"]), 7), squeeze=False
    )
    for j, (name, c) in enumerate(doc["cases"].items()):
        for r in c["runs"]:
            if r.get("failed"):
                continue
            t = np.array(r["t_over_lam_ref"])
            lab = f"L/dx = {r['L_over_dx']}" + (" (clustered)" if r.get("clustered") else "")
            ax[0, j].plot(t, r["centre_u_over_ubar"], label=lab)
            ax[1, j].semilogy(t[1:], np.maximum(r["centre_err"][1:], 1e-6), label=lab)
        tt = np.linspace(0, t_end_of(c["params"]["E"]), 400)
        ax[0, j].plot(
            tt / LAM_REF,
            [series(L / 2, s, **c["params"]) / UBAR for s in tt],
            "k--",
            label="series",
        )
        ax[0, j].set_title(name)
        ax[0, j].set_ylabel("u_c / u_bar")
        ax[0, j].set_xlabel("t / lambda (E = 0.25)")
        ax[1, j].axhline(0.02, color="0.5", ls=":", label="2 %")
        ax[1, j].set_ylabel("|u_c - series| / u_bar")
        ax[1, j].set_xlabel("t / lambda (E = 0.25)")
        ax[0, j].legend(fontsize=8)
        ax[1, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out + ".png", dpi=100)
    print("wrote", a.out + ".json")


if __name__ == "__main__":
    main()
