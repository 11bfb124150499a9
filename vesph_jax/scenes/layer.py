"""A fluid layer periodic in x resting on a no-slip wall (hydrostatic check, physics-spec §8),
and the periodic channel between two walls (start-up Poiseuille flow).

Both are confined in x (periodic) and need no free-surface detection: the layer's top is free but
at rest, so neither detection nor shifting is switched on. The channel uses the corrected
velocity gradient (`SolverConfig.gradient_correction`), see `PeriodicLayer.build`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import SolverConfig
from ..parameters import FluidParams, fluid_params
from ..state import ParticleState, make_state


@dataclasses.dataclass(frozen=True)
class PeriodicLayer:
    """Layer of depth `depth` [m] and period `width` [m] on a wall at y = 0, under gravity g.

    The initial density is hydrostatic, ρ = ρ₀ + ρ₀ g (H − y)/c².
    """

    dx: float = 1e-3
    width: float = 0.02
    depth: float = 0.02
    rho0: float = 1000.0
    c: float = 10.0
    g: float = 9.81
    eta: float = 1.0
    wall_layers: int = 3
    top_wall: bool = False  # a second wall at y = depth (channel)

    def params(self, dtype=None, *, lam=0.0, beta=1.0, gx=0.0, gy=None) -> FluidParams:
        return fluid_params(
            rho0=self.rho0,
            c=self.c,
            eta0=self.eta,
            beta=beta,
            lam=lam,
            gx=gx,
            gy=-self.g if gy is None else gy,
            shift_a=0.0,
            dtype=dtype,
        )

    def build(self, dtype, **cfg_options) -> tuple[SolverConfig, ParticleState]:
        dx = self.dx
        nx = int(round(self.width / dx))
        ny = int(round(self.depth / dx))
        xs = (np.arange(nx) + 0.5) * dx
        ys = (np.arange(ny) + 0.5) * dx
        fx, fy = (a.ravel() for a in np.meshgrid(xs, ys, indexing="xy"))
        wy = -(np.arange(self.wall_layers) + 0.5) * dx
        if self.top_wall:
            wy = np.concatenate([wy, ny * dx + (np.arange(self.wall_layers) + 0.5) * dx])
        wx, wyy = (a.ravel() for a in np.meshgrid(xs, wy, indexing="xy"))
        m = 4 * dx
        y0 = -self.wall_layers * dx - m
        y1 = (
            (ny + (self.wall_layers if self.top_wall else 0)) * dx
            + m
            + (0 if self.top_wall else 0.5 * self.depth)
        )
        opts = dict(free_surface=False, shifting=False)
        if self.top_wall:
            # Confined flow, full kernel support everywhere: the corrected velocity gradient
            # k B (Bonet & Lok 1999) removes the lattice moment of the kernel gradient (1.0067 at
            # h = 1.5Δx, spec §2) that otherwise stiffens the polymer and holds the start-up
            # Oldroyd-B error at 2-4 % of ū∞ under refinement (benchmarks/results/README.md,
            # session 11). The drop keeps the uncorrected k (its default), see SolverConfig.
            opts["gradient_correction"] = True
        opts.update(cfg_options)
        if opts.get("background_pressure", 0.0) > 0 and not self.top_wall:
            raise ValueError(
                "background_pressure > 0 needs the closed channel (top_wall=True): the layer's "
                f"free top would be pushed out; got {opts['background_pressure']} Pa"
            )
        cfg = SolverConfig(
            dx=dx,
            n_fluid=int(fx.size),
            n_wall=int(wx.size),
            box=(nx * dx, y1 - y0),
            origin=(0.0, y0),
            periodic_x=True,
            **opts,
        )
        x = np.concatenate([fx, wx])
        y = np.concatenate([fy, wyy])
        hyd = self.rho0 * self.g * (self.depth - fy) / self.c**2 if not self.top_wall else 0.0 * fy
        rho = np.concatenate([self.rho0 + hyd, np.full(wx.size, self.rho0)])
        z = np.zeros_like(x)
        return cfg, make_state(x, y, z, z, rho, dtype=dtype)
