"""Local thickness of each patch, and filters over the patch graph.

``medial_radius``: shrinking-ball medial radius (Ma, Bae, Choi 2012), a cheap
stand-in for the shape diameter function without ray casting: a ball tangent
to a face on its inner side shrinks until no other sample lies inside it.
``dilate`` (neighbour maxima: the radius drops to 0 at convex edges, where
the shape diameter does not) and ``smooth`` (neighbour averages) then act
over the patch graph. See docs/decisions/decompose.md.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

from .patches import PatchGraph
from .prepare import Geo


def medial_radius(
    g: Geo, query: np.ndarray, rmax: float, iters: int, min_angle: float = 0.4
) -> np.ndarray:
    """(len(query),) radius of the largest inner ball touching each query face.

    A cheap stand-in for the shape diameter function (SDF ~ 2 x radius):
    start from a ball of radius ``rmax`` tangent to the face on its inner
    side and shrink it until no other query centroid lies inside it. A point
    seen from the ball centre at less than ``min_angle`` (radians) from the
    tangent point is noise of the surface, not the other side, and is
    skipped (the denoising rule of Ma et al.).
    """
    # the tree holds the query faces only: far queries into a dense tree are
    # slow (45 ms vs 5 ms for 1500 queries on 27k faces), and patch-scale
    # thickness is all the segmentation needs
    # (rows gathered by np.take: 5x faster than p[j] for (n, 3) arrays)
    p = np.take(g.centroid, query, axis=0)
    n = np.take(g.normal, query, axis=0)
    tree = cKDTree(p)
    kk, k2 = min(6, len(query)), min(2, len(query))
    r = np.full(len(query), rmax)
    active = np.arange(len(query))
    cmin = np.cos(min_angle)
    near2 = (2.0 * np.sqrt(g.total_area / len(query))) ** 2  # two sample spacings
    for _ in range(iters):
        if active.size == 0:
            break
        pa, na, ra = np.take(p, active, axis=0), np.take(n, active, axis=0), r[active]
        c = pa - na * ra[:, None]
        # the 2 nearest first (a quarter cheaper than the 6 nearest): a
        # nearest point closer than the second settles the ball when it
        # counts, or when it lies outside the ball (then every point does);
        # the 6 nearest where it is noise or ties (the 6's order decides)
        d, j = tree.query(c, k=k2)
        d, j = d.reshape(-1, k2), j.reshape(-1, k2)
        ok, inside = _counts(p, pa, c, ra, d[:, :1], j[:, :1], active, cmin, near2)
        has, pick = ok[:, 0], j[:, 0]
        more = inside[:, 0] & ~ok[:, 0]
        if k2 > 1:
            more |= d[:, 0] == d[:, 1]
        more = np.flatnonzero(more)
        if more.size:
            d, j = tree.query(c[more], k=kk)
            d, j = d.reshape(-1, kk), j.reshape(-1, kk)
            ok, _ = _counts(p, pa[more], c[more], ra[more], d, j, active[more], cmin, near2)
            has[more] = ok.any(axis=1)
            pick[more] = j[np.arange(more.size), np.argmax(ok, axis=1)]
        diff = pa - np.take(p, pick, axis=0)
        den = 2 * np.einsum("ij,ij->i", diff, na)
        rn = np.einsum("ij,ij->i", diff, diff) / np.maximum(den, 1e-300)
        rn = np.where(den > 1e-300, rn, ra)
        shrink = has & (rn < ra)
        r[active[shrink]] = rn[shrink]
        active = active[shrink]
    return r


def _counts(p, pa, c, ra, d, j, active, cmin, near2):
    """(ok (a, k), inside (a, k)): which of the nearest points ``j`` (a, k)
    of the ball centres ``c`` (at distances ``d``) lie inside their ball,
    and which of those count: not the face itself, not surface noise (near
    the tangent point and seen at less than min_angle from it)."""
    q = np.take(p, j, axis=0)  # (a, k, 3)
    u = (pa - c) / np.maximum(ra, 1e-300)[:, None]
    w = (q - c[:, None]) / np.maximum(d, 1e-300)[..., None]
    sep = np.einsum("ij,ikj->ik", u, w)  # cos of the separation angle
    near = np.einsum("ikj,ikj->ik", q - pa[:, None], q - pa[:, None]) < near2
    inside = d < ra[:, None] * (1 - 1e-4)
    return (j != active[:, None]) & ~((sep > cmin) & near) & inside, inside


def dilate(pg: PatchGraph, x: np.ndarray, steps: int) -> np.ndarray:
    """Max of ``x`` (p,) over each patch and its neighbours, ``steps`` times.

    The medial radius drops to zero at convex edges (a ball tangent near the
    edge of a box hits the adjacent face), where the shape diameter does not;
    a max filter removes those rims before they split flat faces."""
    for _ in range(steps):
        y = x.copy()
        np.maximum.at(y, pg.ea, x[pg.eb])
        np.maximum.at(y, pg.eb, x[pg.ea])
        x = y
    return x


def smooth(pg: PatchGraph, x: np.ndarray, steps: int) -> np.ndarray:
    """Average ``x`` (p,) over each patch and its neighbours, ``steps`` times."""
    n = len(x)
    w = pg.length
    A = coo_matrix((np.r_[w, w], (np.r_[pg.ea, pg.eb], np.r_[pg.eb, pg.ea])), shape=(n, n)).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    for _ in range(steps):
        x = (x * deg + A @ x) / np.maximum(2 * deg, 1e-300)
    return x
