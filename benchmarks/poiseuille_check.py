"""Start-up Oldroyd-B Poiseuille flow in the SPH channel against the Waters-King series.

    python benchmarks/poiseuille_check.py 20 "dict()"

(arguments: particles across the gap L/dx, SolverConfig overrides). Prints the centreline velocity
over t <= 10 lambda against the series (physics-spec section 8: E = 0.25, beta = 1/9).
The channel scene (`PeriodicLayer` with its top wall) switches the corrected velocity gradient
on; `"dict(gradient_correction=False)"` runs the plain one. The first line printed says which.
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)
from vesph_jax.analytic import waters_king  # noqa: E402
from vesph_jax.integrator import Simulator  # noqa: E402
from vesph_jax.scenes.layer import PeriodicLayer  # noqa: E402
from vesph_jax.timestep import stable_dt  # noqa: E402

L = 0.01
nres = int(sys.argv[1])
dx = L / nres
E = 0.25
beta = 1 / 9
eta0 = 1.0
rho = 1000.0
lam = E * rho * L * L / eta0
nu = eta0 / rho
F = 1.2
ubar = F * L * L / (12 * nu)
lay = PeriodicLayer(dx=dx, width=L / 2, depth=L, c=1.0, eta=eta0, top_wall=True, g=0.0)
cfg, st = lay.build(jnp.float64, **eval(sys.argv[2]))
prm = lay.params(jnp.float64, lam=lam, beta=beta, gx=F, gy=0.0)
dt, act, lim = stable_dt(
    h=cfg.h, rho0=rho, c=1.0, eta0=eta0, beta=beta, lam=lam, g=0.0, v_bound=0.1
)
nsave = 20
tend = 10 * lam
nsp = int(np.ceil(tend / nsave / dt))
dt = tend / nsave / nsp
print(
    "N",
    cfg.n_fluid,
    "dt",
    dt,
    act,
    "steps",
    nsp * nsave,
    "gradient_correction",
    cfg.gradient_correction,
)
sim = Simulator(cfg, st.n)
res = sim.simulate(st, prm, dt=dt, steps_per_save=nsp, n_saves=nsave, v_bound=0.1)


def wk(y, t):
    return waters_king(y, t, F=F, L=L, nu0=nu, lam=lam, beta=beta)


f = res.fields
for k in range(0, nsave + 1, 2):
    y = f["y"][k]
    u = f["vx"][k]
    c = np.abs(y - L / 2) < 0.6 * dx
    print(
        f"t/lam={res.t[k] / lam:5.2f} u_c/ubar={u[c].mean() / ubar:.4f} series={wk(L / 2, res.t[k]) / ubar:.4f}"
    )
