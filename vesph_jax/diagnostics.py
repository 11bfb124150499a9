"""Drop-impact diagnostics with the conventions of physics-spec §6 (host-side, numpy/scipy).

* spreading width d(T) = (max x − min x)/d₀ over the fluid particles of the largest connected
  cluster (pairs closer than 2h are connected); no Δx added;
* d_max = max over T; d_min = min over T in (T(d_max), T_end];
* bounce height h(T) = (min y − Δx/2 − y_wall)/d₀ over the same cluster, clipped at 0;
  first contact: the first save with h < ½Δx/d₀; h_max = max of h after it;
  a bounce is h_max > ½Δx/d₀.
* contact width w(T) = (max x − min x)/d₀ over the particles of the same cluster whose centre
  lies within Δx of the wall surface (the first lattice layer sits at ½Δx): the wetted footprint
  that the contact lines bound; NaN while no particle is that close. Not in the spec: with the
  no-slip wall the recoil minimum d_min is set by how far the contact lines recede
  (benchmarks/contact_line.py).
"""

from __future__ import annotations

import numpy as np

CONVENTIONS = {
    "spread": "d(T) = (max x - min x)/d0 over the largest connected fluid cluster (link 2h); no dx added",
    "height": "h(T) = (min y - dx/2 - y_wall)/d0 over the same cluster, clipped at 0",
    "d_max": "max of d(T) over the saved T",
    "d_min": "min of d(T) for T in (T(d_max), T_end]",
    "contact": "first saved T with h(T) < 0.5 dx/d0",
    "h_max": "max of h(T) after first contact; bounce if h_max > 0.5 dx/d0",
    "cluster": "connected components of fluid pairs closer than 2h",
    "contact_width": "w(T) = (max x - min x)/d0 over the cluster's particles with y - y_wall < dx; "
    "NaN when none",
    "w_max": "max of w(T); w_at_d_min: w at T(d_min); w_recession = w_max - min of w after T(w_max)",
}


def largest_cluster(x: np.ndarray, y: np.ndarray, link: float) -> np.ndarray:
    """Boolean mask of the particles in the largest connected cluster (pairs closer than `link`)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = np.stack([x, y], axis=1)
    pairs = cKDTree(pts).query_pairs(link, output_type="ndarray")
    n = x.size
    if pairs.size == 0:
        mask = np.zeros(n, bool)
        if n:
            mask[0] = True
        return mask
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    counts = np.bincount(labels)
    return labels == np.argmax(counts)


def spread_and_height(
    x: np.ndarray, y: np.ndarray, *, d0: float, dx: float, h: float, y_wall: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """d(T), h(T), cluster sizes and the contact width w(T) for snapshots x, y of shape
    [n_save, n_fluid] (module doc; w is NaN where no particle of the largest cluster lies within
    Δx of the wall surface). One cluster search per snapshot serves all four."""
    ns = x.shape[0]
    d = np.empty(ns)
    hh = np.empty(ns)
    sizes = np.empty(ns, int)
    w = np.full(ns, np.nan)
    for k in range(ns):
        good = np.isfinite(x[k]) & np.isfinite(y[k])
        xs, ys = x[k][good], y[k][good]
        mask = largest_cluster(xs, ys, 2.0 * h)
        sizes[k] = int(mask.sum())
        d[k] = (xs[mask].max() - xs[mask].min()) / d0
        hh[k] = max((ys[mask].min() - 0.5 * dx - y_wall) / d0, 0.0)
        wet = mask & (ys - y_wall < dx)
        if wet.any():
            w[k] = (xs[wet].max() - xs[wet].min()) / d0
    return d, hh, sizes, w


def contact_summary(T: np.ndarray, w: np.ndarray, T_d_min: float) -> dict:
    """w_max, its time, w at T(d_min) and the recession w_max − min(w after T(w_max)) (NaN
    where the drop never touched the wall)."""
    nan = float("nan")
    if not np.isfinite(w).any():
        return dict(w_max=nan, T_w_max=nan, w_at_d_min=nan, w_recession=nan)
    k = int(np.nanargmax(w))
    out = {"w_max": float(w[k]), "T_w_max": float(T[k])}
    out["w_recession"] = float(w[k] - np.nanmin(w[k:]))
    if np.isfinite(T_d_min):
        out["w_at_d_min"] = float(w[int(np.argmin(np.abs(T - T_d_min)))])
    else:
        out["w_at_d_min"] = nan
    return out


def summary(T: np.ndarray, spread: np.ndarray, height: np.ndarray, *, dx: float, d0: float) -> dict:
    """d_max, d_min, h_max, their times, first contact and the bounce flag (see module doc)."""
    k = int(np.argmax(spread))
    out = {"d_max": float(spread[k]), "T_d_max": float(T[k])}
    if k + 1 < len(spread):
        kk = k + 1 + int(np.argmin(spread[k + 1 :]))
        out.update(d_min=float(spread[kk]), T_d_min=float(T[kk]))
    else:
        out.update(d_min=float("nan"), T_d_min=float("nan"))
    thr = 0.5 * dx / d0
    touch = np.nonzero(height < thr)[0]
    if touch.size:
        c = int(touch[0])
        out["T_contact"] = float(T[c])
        after = height[c:]
        j = int(np.argmax(after))
        out["h_max"] = float(after[j])
        out["T_h_max"] = float(T[c + j])
    else:
        out.update(T_contact=float("nan"), h_max=0.0, T_h_max=float("nan"))
    out["bounce"] = bool(out["h_max"] > thr)
    out["bounce_threshold"] = thr
    return out


def energies(fields: dict, *, rho0: float, dx: float, g: float, eta_p: float, lam: float) -> dict:
    """Kinetic, gravitational and elastic energy per unit depth [J/m] at each save (spec §6);
    `dissipated` is E(0) minus their sum (viscous dissipation plus the SPH/shifting error)."""
    m = rho0 * dx * dx
    ke = 0.5 * m * np.sum(fields["vx"] ** 2 + fields["vy"] ** 2, axis=1)
    pe = m * g * np.sum(fields["y"], axis=1)
    if lam > 0 and eta_p > 0:
        c = lam / eta_p
        axx = 1 + c * fields["txx"]
        ayy = 1 + c * fields["tyy"]
        axy = c * fields["txy"]
        det = axx * ayy - axy * axy
        with np.errstate(invalid="ignore", divide="ignore"):
            dens = eta_p / (2 * lam) * (axx + ayy - 2 - np.log(np.where(det > 0, det, np.nan)))
        vol = m / fields["rho"]
        ee = np.nansum(dens * vol, axis=1)
    else:
        ee = np.zeros_like(ke)
    total = ke + pe + ee
    return {"kinetic": ke, "gravitational": pe, "elastic": ee, "dissipated": total[0] - total}
