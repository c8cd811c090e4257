"""The depth of a boundary inside the convex hull of the two regions it
separates: an opt-in feature of the second pass (a seventh weight of
``part_logit``, see ``merge.merge_parts``).

Two regions whose union is one convex sheet meet on the union's hull, a limb
meets its body inside it (approximate convexity, Lien & Amato). The hull is
that of the regions' patch centroids, as the 64 half-spaces of its support
along a Fibonacci lattice of directions, so a patch's depth is its least
distance to one of the 64 planes and a region's support is a max over its
patches. Measured (fitted on the pairs the second pass visits, and not taken)
in docs/decisions/decompose.md, "A trajectory-aware fit of the second pass".
"""

from __future__ import annotations

import numpy as np

from .patches import PatchGraph


def _directions(n: int = 64) -> np.ndarray:
    """(n, 3) unit vectors spread over the sphere (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_DIRS = _directions()


def hull_depth(pg: PatchGraph, reg, i, j, L, small_area, cache: dict | None = None) -> np.ndarray:
    """(n,) log(depth + 0.01) of the region pairs (i, j) with boundary
    lengths L and smaller areas ``small_area``: depth = the boundary-length
    weighted distance of the boundary's patch centroids inside the convex
    hull of both regions' patch centroids (the hull as the 64 half-spaces of
    its support along ``_DIRS``), over sqrt(smaller area). A limb meets its
    body inside their union's hull, two halves of one convex sheet on it.
    ``cache``: the depths of the pairs seen before in one merge pass, by
    (first patch, patch count) of both regions (merges only grow regions, so
    that names one set of patches); a pair a merge leaves alone is not
    measured again (the same sums: its boundary edges in the same order)."""
    cache = {} if cache is None else cache
    if "D" not in cache:
        cache["D"] = pg.centroid @ _DIRS.T  # (p, 64) support of each patch
    D, R = cache["D"], int(reg.max()) + 1
    order = np.argsort(reg, kind="stable")
    start = np.searchsorted(reg[order], np.arange(R))
    first, cnt = order[start].tolist(), np.diff(np.append(start, len(reg))).tolist()
    keys = [(first[a], cnt[a], first[b], cnt[b]) for a, b in zip(i.tolist(), j.tolist())]
    out = np.array([cache.get(k, np.nan) for k in keys])
    new = np.isnan(out)
    if not new.any():
        return out
    S = np.maximum.reduceat(D[order], start, axis=0)
    a, b = reg[pg.ea], reg[pg.eb]
    x = np.flatnonzero(a != b)
    lo, hi = np.minimum(a[x], b[x]), np.maximum(a[x], b[x])
    pair = np.searchsorted(i * R + j, lo * R + hi)
    y = new[pair]
    x, lo, hi, pair = x[y], lo[y], hi[y], pair[y]
    U = np.maximum(S[lo], S[hi])
    da = (U - D[pg.ea[x]]).min(axis=1)
    db = (U - D[pg.eb[x]]).min(axis=1)
    w = pg.length[x] * 0.5
    dep = np.bincount(pair, weights=w * (np.maximum(da, 0) + np.maximum(db, 0)), minlength=len(i))
    dep = dep / np.maximum(L, 1e-300) / np.sqrt(np.maximum(small_area, 1e-300))
    out[new] = np.log(dep[new] + 0.01)
    cache.update(zip([k for k, n in zip(keys, new.tolist()) if n], out[new].tolist()))
    return out
