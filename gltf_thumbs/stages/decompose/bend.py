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
    todo = []
    for r in range(n_reg):
        idx = np.flatnonzero(reg == r)
        if not (
            r == body
            or idx.size < 2 * o.bend_min_bins
            or area[idx].sum() < 2 * o.min_part_area * total_area
        ):
            todo.append((r, idx))
    for (_, idx), d in zip(todo, _skeleton_distances(pg, reg, w, todo)):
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


def _skeleton_distances(pg: PatchGraph, reg, w, todo: list) -> list:
    """For each (r, idx) of ``todo``, the (len(idx),) geodesic distance over
    region r's patches idx: from its attachment ring when it touches one
    other region, else from one end (double sweep: from its first patch,
    then from the farthest); None when the region is disconnected.

    The regions' graphs are disjoint, so all of them are searched at once
    (two multi-source searches over their union, not two per region): the
    same distances, which do not depend on the order of the search."""
    if not todo:
        return []
    ea, eb = pg.ea, pg.eb
    ra, rb = reg[ea], reg[eb]
    n_reg = int(reg.max()) + 1
    want = np.zeros(n_reg, bool)
    want[[r for r, _ in todo]] = True
    inside = (ra == rb) & want[ra]
    G = _sym_csr(ea[inside], eb[inside], w[inside], len(reg))
    # the regions each region touches, and its patches on those borders
    x = ra != rb
    own = np.concatenate((ra[x], rb[x]))
    other = np.concatenate((rb[x], ra[x]))
    rim = np.concatenate((ea[x], eb[x]))
    pairs = np.unique(own * n_reg + other)
    limb = np.bincount(pairs // n_reg, minlength=n_reg) == 1
    starts = [idx[:1] for r, idx in todo if not limb[r]]
    src = np.concatenate([rim[limb[own] & want[own]]] + starts)
    d0 = dijkstra(G, indices=src, min_only=True)
    far = []
    for r, idx in todo:
        if not limb[r]:
            di = d0[idx]
            di[~np.isfinite(di)] = -1
            far.append(idx[int(np.argmax(di))])
    d1 = dijkstra(G, indices=far, min_only=True) if far else d0
    out = []
    for r, idx in todo:
        d = (d0 if limb[r] else d1)[idx]
        out.append(d if np.isfinite(d).all() else None)
    return out


def _sym_csr(i: np.ndarray, j: np.ndarray, w: np.ndarray, n: int) -> csr_matrix:
    """The (n, n) graph of the edges i - j (weights w) in both directions,
    for a directed search: the same distances as an undirected one, without
    the conversions (a quarter of this pass's time on 361)."""
    r, c, d = np.concatenate((i, j)), np.concatenate((j, i)), np.concatenate((w, w))
    o = np.argsort(r, kind="stable")
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(r, minlength=n), out=ptr[1:])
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
