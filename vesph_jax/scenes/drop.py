"""The drop-impact scene (physics-spec §6): a 2D planar Oldroyd-B drop falling onto a no-slip wall.

The paper's model: a cylinder (2D planar drop), no surface tension, no air. Results are not
directly comparable with experiments on real (axisymmetric) drops.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from ..config import SolverConfig

if TYPE_CHECKING:  # jax-free import: parameters and state import jax (lazily below)
    from ..parameters import FluidParams
    from ..state import ParticleState


@dataclasses.dataclass(frozen=True)
class DropImpact:
    """Scene parameters (SI units). Every field is overridable (CLI `--set KEY=VALUE`).

    Attributes:
        re, wi, beta: Reynolds, Weissenberg numbers and viscosity ratio (spec §1).
        dx: particle spacing [m].
        d0: drop diameter [m]. rho0: density [kg/m³]. v0: initial speed towards the wall [m/s]
            (the velocity scale V of Re, Wi and T). g: gravity [m/s²]. c: sound speed [m/s].
        height: height of the drop centre above the wall surface, in d₀ [choice: 2].
        wall_half_width: the wall spans |x| ≤ wall_half_width · d₀ [choice: 3].
        wall_layers: layers of wall particles (3 fills the support 2h = 3Δx).
        top: top of the neighbour box above the wall, in d₀.
        shift_a: shifting coefficient A (paper: 5).
    """

    re: float = 5.0
    wi: float = 1.0
    beta: float = 0.1
    dx: float = 4e-4
    d0: float = 0.02
    rho0: float = 1000.0
    v0: float = 1.0
    g: float = 9.81
    c: float = 12.5
    height: float = 2.0
    wall_half_width: float = 3.0
    wall_layers: int = 3
    top: float = 3.5
    shift_a: float = 5.0

    # derived --------------------------------------------------------------------------------
    @property
    def impact_speed(self) -> float:
        """Free-fall speed at first contact, √(V² + 2 g (height − ½) d₀) [m/s]."""
        fall = (self.height - 0.5) * self.d0
        return math.sqrt(self.v0**2 + 2.0 * self.g * fall)

    @property
    def eta0(self) -> float:
        """Total viscosity η₀ = ρ₀ V d₀ / Re [Pa·s] (spec §1)."""
        return self.rho0 * self.v0 * self.d0 / self.re

    @property
    def lam(self) -> float:
        """Relaxation time λ₁ = Wi d₀ / V [s] (spec §1)."""
        return self.wi * self.d0 / self.v0

    @property
    def time_scale(self) -> float:
        """d₀ / V [s]: T = t V / d₀."""
        return self.d0 / self.v0

    def params(self, dtype=None, *, re=None, wi=None, beta=None) -> FluidParams:
        """Traced `FluidParams` (Re varied through η₀ with ρ₀, V, d₀ fixed)."""
        from ..parameters import from_dimensionless

        return from_dimensionless(
            self.re if re is None else re,
            self.wi if wi is None else wi,
            self.beta if beta is None else beta,
            rho0=self.rho0,
            v_ref=self.v0,
            d0=self.d0,
            c=self.c,
            g=self.g,
            shift_a=self.shift_a,
            dtype=dtype,
        )

    def lattice(self):
        """Fluid and wall particle positions (numpy): fluid on a square lattice clipped to the
        disc, wall 3 layers below y = 0, both on the same lattice (x = (i + ½)Δx)."""
        dx, r = self.dx, 0.5 * self.d0
        yc = self.height * self.d0
        n = int(math.ceil(r / dx)) + 1
        ii = np.arange(-n, n)
        gx, gy = np.meshgrid((ii + 0.5) * dx, (ii + 0.5) * dx, indexing="xy")
        inside = gx**2 + gy**2 < r * r
        fx, fy = gx[inside], gy[inside] + yc
        nw = int(round(self.wall_half_width * self.d0 / dx))
        wxi = (np.arange(-nw, nw) + 0.5) * dx
        wy = -(np.arange(self.wall_layers) + 0.5) * dx
        wxg, wyg = np.meshgrid(wxi, wy, indexing="xy")
        return (fx, fy), (wxg.ravel(), wyg.ravel())

    def box(self):
        """(origin, size) of the neighbour box: margins of 4Δx around wall and drop."""
        m = 4.0 * self.dx
        x0 = -self.wall_half_width * self.d0 - m
        y0 = -self.wall_layers * self.dx - m
        x1 = self.wall_half_width * self.d0 + m
        y1 = max(self.top, self.height + 1.0) * self.d0
        return (x0, y0), (x1 - x0, y1 - y0)

    def build(self, dtype, **cfg_options) -> tuple[SolverConfig, ParticleState]:
        """Static configuration and initial state (uniform velocity −V, ρ = ρ₀, τ = 0).

        With `mirror_x=True` among the solver options the state holds the particles with x > 0
        only (the lattice has none on x = 0), and their mirror images stand for the others
        (`SolverConfig.mirror_x`).
        """
        from ..state import make_state

        (fx, fy), (wx, wy) = self.lattice()
        if cfg_options.get("mirror_x", False):
            fx, fy = fx[fx > 0], fy[fx > 0]
            wx, wy = wx[wx > 0], wy[wx > 0]
        origin, size = self.box()
        cfg = SolverConfig(
            dx=self.dx,
            n_fluid=int(fx.size),
            n_wall=int(wx.size),
            box=(float(size[0]), float(size[1])),
            origin=(float(origin[0]), float(origin[1])),
            periodic_x=False,
            free_surface=True,
            **cfg_options,
        )
        x = np.concatenate([fx, wx])
        y = np.concatenate([fy, wy])
        nf = fx.size
        vy = np.concatenate([np.full(nf, -self.v0), np.zeros(wx.size)])
        rho = np.full(x.size, self.rho0)
        st = make_state(x, y, np.zeros_like(x), vy, rho, dtype=dtype)
        return cfg, st

    def validate(self) -> None:
        """Reject bad input with a message naming the parameter and the valid range."""
        checks = [
            ("re", self.re, lambda v: v > 0, "Re must be > 0"),
            ("wi", self.wi, lambda v: v >= 0, "Wi must be >= 0"),
            ("beta", self.beta, lambda v: 0 <= v <= 1, "beta must lie in [0, 1]"),
            (
                "dx",
                self.dx,
                lambda v: 0 < v < self.d0 / 5,
                f"dx must lie in (0, d0/5 = {self.d0 / 5:g}) m",
            ),
            ("d0", self.d0, lambda v: v > 0, "d0 must be > 0"),
            ("rho0", self.rho0, lambda v: v > 0, "rho0 must be > 0"),
            ("v0", self.v0, lambda v: v >= 0, "v0 must be >= 0"),
            ("g", self.g, lambda v: v >= 0, "g must be >= 0"),
            ("c", self.c, lambda v: v > 0, "c must be > 0"),
            (
                "height",
                self.height,
                lambda v: v > 0.5,
                "height must be > 0.5 (d0 units: the drop above the wall)",
            ),
            (
                "wall_half_width",
                self.wall_half_width,
                lambda v: v > 0.5,
                "wall_half_width must be > 0.5 (d0 units)",
            ),
            (
                "wall_layers",
                self.wall_layers,
                lambda v: v >= 3,
                "wall_layers must be >= 3 (the support 2h = 3 dx)",
            ),
            (
                "top",
                self.top,
                lambda v: v > self.height + 0.5,
                "top must exceed height + 0.5 (d0 units)",
            ),
            ("shift_a", self.shift_a, lambda v: v >= 0, "shift_a must be >= 0"),
        ]
        for name, val, ok, msg in checks:
            if not math.isfinite(float(val)):
                raise ValueError(f"{name} must be finite, got {val!r}")
            if not ok(val):
                raise ValueError(f"{msg}, got {name} = {val!r}")


def lattice_neighbours(x, y, dx: float, y_centre: float = 0.0):
    """Which particles of a lattice-clipped drop (`DropImpact.lattice`, x = (i + ½)Δx) have all
    4 axis neighbours and all 8 neighbours on the lattice: boolean masks (has4, has8).

    The free-surface test of spec §4 on a lattice disc: particles lacking one of the 4 must be
    flagged, those with all 8 must not; the staircase corners (4 but not 8) may go either way.
    """
    ii = np.round(np.asarray(x) / dx - 0.5).astype(int)
    jj = np.round((np.asarray(y) - y_centre) / dx - 0.5).astype(int)
    present = set(zip(ii.tolist(), jj.tolist(), strict=True))
    four = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    eight = four + [(1, 1), (1, -1), (-1, 1), (-1, -1)]

    def has(offs):
        return np.array(
            [all((i + a, j + b) in present for a, b in offs) for i, j in zip(ii, jj, strict=True)]
        )

    return has(four), has(eight)
