"""Split bent parts into nearly straight ones.

The next stage slices each part along its first principal axis and fits
one ellipse per slice; a part that bends (a tentacle, a tail, a U-shaped
handle) would become a straight cylinder through empty space. So each
elongated part gets a skeleton: the centroids of bins of geodesic distance
from its attachment (or from one end, for a part attached to nothing or to
several parts), and the skeleton polyline is split Douglas-Peucker style
at its farthest point from the chord while that point lies farther than
``bend_tol`` x the chord length. A 90-degree elbow (0.5) or a U (more) is
split; a 60-degree arc (0.13) is not. Only tubes: each bin must be a ring
about as wide as the part is thick, whose normals point every way (a band
across a sheet faces one way: a strip of a draped torso is not cut). See
docs/decisions/decompose.md.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ...options import DecomposeOptions
from .patches import PatchGraph


def _dp_splits(c: np.ndarray, lo: int, hi: int, tol: float, min_bins: int, out: list) -> None:
    """Douglas-Peucker on the polyline c[lo..hi]; appends split bin indices."""
    if hi - lo < 2 * min_bins:
        return
    a, b = c[lo], c[hi]
    chord = b - a
    length = np.linalg.norm(chord)
    pts = c[lo + 1 : hi]
    if length < 1e-12:
        dev = np.linalg.norm(pts - a, axis=1)
        scale = max(float(dev.max()), 1e-12)  # closed loop: split at the far point
        dev = dev / scale + tol
    else:
        u = chord / length
        rel = pts - a
        dev = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1) / length
    ks = np.arange(lo + 1, hi)
    okk = (ks - lo >= min_bins) & (hi - ks >= min_bins)
    if not okk.any():
        return
    dev = np.where(okk, dev, -1)
    k = int(np.argmax(dev))
    if dev[k] <= tol:
        return
    s = int(ks[k])
    out.append(s)
    _dp_splits(c, lo, s, tol, min_bins, out)
    _dp_splits(c, s, hi, tol, min_bins, out)


def split_bent(
    pg: PatchGraph, reg: np.ndarray, thick: np.ndarray, o: DecomposeOptions, total_area: float
):
    """(p,) region per patch with bent elongated regions cut into straight runs.

    reg   : (p,) region of each patch
    thick : (p,) local thickness (medial radius) of each patch
    Returns (new regions, number of cuts made).
    """
    reg = np.unique(reg, return_inverse=True)[1].ravel()
    n_reg = int(reg.max()) + 1
    area = pg.area
    w = np.linalg.norm(pg.centroid[pg.ea] - pg.centroid[pg.eb], axis=1) + 1e-12
    out = reg.copy()
    nxt = n_reg
    cuts = 0
    # the main body is left whole when it has parts: its distance bins from
    # one end are bands across a fat body, not rings (a low-poly quadruped's
    # body came out in strips); a lone region (a snake, a bent pipe) is cut
    vol = np.bincount(reg, weights=area * thick, minlength=n_reg)
    body = int(np.argmax(vol)) if n_reg > 1 else -1
    for r in range(n_reg):
        idx = np.flatnonzero(reg == r)
        if (
            r == body
            or idx.size < 2 * o.bend_min_bins
            or area[idx].sum() < 2 * o.min_part_area * total_area
        ):
            continue
        d = _skeleton_distance(pg, reg, w, r, idx)
        if d is None:
            continue  # disconnected region: leave it to the component split
        cut = _bend_cuts(pg, thick, idx, d, o)
        if cut is None:
            continue
        b, edges = cut
        seg = np.searchsorted(edges, b, side="right")
        for s in range(1, len(edges) + 1):
            out[idx[seg == s]] = nxt
            nxt += 1
        cuts += len(edges)
    return out, cuts


def _skeleton_distance(pg: PatchGraph, reg, w, r: int, idx: np.ndarray):
    """(len(idx),) geodesic distance over region ``r``'s patches ``idx``:
    from its attachment ring when it touches one other region, else from
    one end (double sweep); None when the region is disconnected."""
    ea, eb = pg.ea, pg.eb
    ra, rb = reg[ea], reg[eb]
    loc = np.full(len(reg), -1)
    loc[idx] = np.arange(idx.size)
    inside = (ra == r) & (rb == r)
    G = _sym_csr(loc[ea[inside]], loc[eb[inside]], w[inside], idx.size)
    border = ((ra == r) ^ (rb == r)) & ((ra == r) | (rb == r))
    nb_regs = np.unique(np.where(ra[border] == r, rb[border], ra[border]))
    if nb_regs.size == 1:
        # a protrusion: distances from its attachment ring
        src = np.unique(np.where(ra[border] == r, ea[border], eb[border]))
        d = dijkstra(G, indices=loc[src], min_only=True)
    else:
        # free or in a chain: from one end (double sweep)
        d0 = dijkstra(G, indices=0)
        d0[~np.isfinite(d0)] = -1
        d = dijkstra(G, indices=int(np.argmax(d0)))
    return d if np.isfinite(d).all() else None


def _sym_csr(i: np.ndarray, j: np.ndarray, w: np.ndarray, n: int) -> csr_matrix:
    """The (n, n) graph of the edges i - j (weights w) in both directions,
    for a directed search: the same distances as an undirected one, without
    the conversions (a quarter of this pass's time on 361)."""
    r, c, d = np.r_[i, j], np.r_[j, i], np.r_[w, w]
    o = np.argsort(r, kind="stable")
    ptr = np.r_[0, np.cumsum(np.bincount(r, minlength=n))]
    return csr_matrix((d[o], c[o], ptr), shape=(n, n))


def _bend_cuts(pg: PatchGraph, thick, idx: np.ndarray, d: np.ndarray, o: DecomposeOptions):
    """(bin of each patch (len(idx),), sorted split bins) for an elongated
    tube whose skeleton (the centroids of distance bins) bends more than
    ``bend_tol``; None for a part that is short, not a tube, or straight."""
    cen, area = pg.centroid, pg.area
    length = float(d.max())
    width = 2.0 * float(np.average(thick[idx], weights=area[idx]))
    if length < o.bend_min_elongation * width:
        return None
    nbins = int(np.clip(round(length / max(width, 1e-12)) * 2, 2 * o.bend_min_bins, 32))
    b = np.minimum((d / length * nbins).astype(int), nbins - 1)
    wa = area[idx]
    cnt = np.bincount(b, weights=wa, minlength=nbins)
    if (cnt <= 0).any():
        return None
    c = np.stack([np.bincount(b, weights=wa * cen[idx, i], minlength=nbins) for i in range(3)], 1)
    c /= cnt[:, None]
    # a tube: each bin is a ring around its centroid, as wide as the part
    # is thick. Bands at equal distance on a fat body (a low-poly capsule
    # walked around its side) are not, and are left alone.
    spread2 = np.bincount(b, weights=wa * ((cen[idx] - c[b]) ** 2).sum(1), minlength=nbins)
    tb = np.bincount(b, weights=wa * thick[idx], minlength=nbins) / cnt
    ring = np.median(np.sqrt(spread2 / cnt) / np.maximum(tb, 1e-300))
    if ring > o.bend_max_spread:
        return None
    # ... and closed around it: a ring's normals point every way, so their
    # area-weighted mean is short; a band across a sheet (a strip of a
    # draped torso, half a limb cut along its length) faces one way
    if o.bend_max_facing < 1:
        an = np.stack(
            [np.bincount(b, weights=wa * pg.normal[idx, i], minlength=nbins) for i in range(3)], 1
        )
        if np.median(np.linalg.norm(an, axis=1) / cnt) > o.bend_max_facing:
            return None
    splits: list[int] = []
    _dp_splits(c, 0, nbins - 1, o.bend_tol, o.bend_min_bins, splits)
    if not splits:
        return None
    return b, np.sort(np.array(splits))
