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
#: and the state's other per-particle arrays, except the Kahan compensation terms `xc`, `yc`,
#: which are never saved or unfolded).
PARTICLE_FIELDS = frozenset(
    {"x", "y", "vx", "vy", "rho", "txx", "txy", "tyy", "ax", "ay", "drho", "surface"}
)


def unfold(fields: dict, xp=np) -> dict:
    """The whole system from the real half: each per-particle array (`PARTICLE_FIELDS`, the
    particle index on the last axis) gets the images appended (particle k + N is the image of
    k), x-odd fields negated; other entries (times, monitors) pass through. `xp`: the array
    module (`numpy` on the host, `jax.numpy` inside a traced function).
    """
    out = {}
    for k, v in fields.items():
        if k in PARTICLE_FIELDS:
            a = xp.asarray(v)
            out[k] = xp.concatenate([a, -a if k in ODD_FIELDS else a], axis=-1)
        else:
            out[k] = v
    return out


def check_half_state(x, cfg, *, fresh: bool = False, gx=None) -> None:
    """Refuse a state that is not a half system, or a scene that is not symmetric (host side,
    before any compute).

    With `cfg.mirror_x` the state must hold the particles on the side x > 0 only (their images
    stand for the others; `DropImpact.build` with ``mirror_x=True`` builds such a state). A whole
    system would meet its own images and double its density, silently. Wall particles never
    move, so they must all lie at x > 0; so must every fluid particle of a `fresh` state (a
    particle on the plane would sit on its own image). Fluid particles of a running half system
    can drift across the plane by a fraction of Δx (they then meet their own images there),
    never by Δx. `gx`: the x-gravity of the parameters (array or batch), which must be 0.
    """
    if not cfg.mirror_x:
        return
    hint = "build the state with DropImpact.build(..., mirror_x=True)"
    xa = np.asarray(x)
    xf, xw = xa[..., : cfg.n_fluid], xa[..., cfg.n_fluid :]
    if xw.size and not float(np.min(xw)) > 0:
        raise ValueError(
            "mirror_x: the wall particles must all lie at x > 0 (their images stand for the "
            f"others), but one sits at x = {float(np.min(xw)):.4g} m; {hint}"
        )
    lowest = float(np.min(xf)) if xf.size else 1.0
    bound = 0.0 if fresh else -cfg.dx
    if not lowest > bound:
        raise ValueError(
            "mirror_x: the state must hold the particles with x > 0 only (their mirror images "
            f"stand for the others), but a fluid particle sits at x = {lowest:.4g} m "
            f"(must be > {bound:g} m{' at the start' if fresh else ''}); {hint}"
        )
    if gx is not None and np.any(np.asarray(gx) != 0):
        raise ValueError("mirror_x: the scene is not symmetric about x = 0 (gravity g_x != 0)")
