"""Mirror symmetry about x = 0 (`SolverConfig.mirror_x`): the parity of each particle field and
the unfolding of a half-system's saved fields into the whole system.

Under the mirror x → −x a scalar (ρ, p, the surface flag) and the diagonal stresses τ_xx, τ_yy
keep their sign; x, v_x and τ_xy change it. In the pair passes the images are gathered with these
parities (`equations._odd`); here the saved snapshots of the real particles are completed by their
images so that diagnostics, files and plots see the whole drop.
"""

from __future__ import annotations

import numpy as np

#: Fields that change sign under x → −x (the others keep it).
ODD_FIELDS = frozenset({"x", "vx", "ax", "txy"})


#: Per-particle fields that `unfold` completes (the saved fields of `integrator.SAVED_FIELDS`
#: and the state's other per-particle arrays).
PARTICLE_FIELDS = frozenset(
    {"x", "y", "vx", "vy", "rho", "txx", "txy", "tyy", "ax", "ay", "surface"}
)


def unfold(fields: dict) -> dict:
    """The whole system from the real half: each per-particle array (`PARTICLE_FIELDS`, the
    particle index on the last axis) gets the images appended (particle k + N is the image of
    k), x-odd fields negated; other entries (times, monitors) pass through.
    """
    out = {}
    for k, v in fields.items():
        if k in PARTICLE_FIELDS:
            a = np.asarray(v)
            out[k] = np.concatenate([a, -a if k in ODD_FIELDS else a], axis=-1)
        else:
            out[k] = v
    return out


def check_half_state(x, cfg) -> None:
    """Refuse a state that is not a half system (host side, before any compute).

    With `cfg.mirror_x` the state must hold the particles on the side x > 0 only (their images
    stand for the others; `DropImpact.build` with ``mirror_x=True`` builds such a state). A whole
    system would meet its own images and double its density, silently. Particles of a half
    system can drift across the plane by a fraction of Δx (they then meet their own images
    there), never by Δx.
    """
    if not cfg.mirror_x:
        return
    xf = np.asarray(x)[..., : cfg.n_fluid]
    lowest = float(np.min(xf)) if xf.size else 0.0
    if not lowest > -cfg.dx:
        raise ValueError(
            "mirror_x: the state must hold the particles with x > 0 only (their mirror images "
            f"stand for the others), but a fluid particle sits at x = {lowest:.4g} m < -dx; "
            "build the state with DropImpact.build(..., mirror_x=True)"
        )
