"""Patches: the faces grouped into ~700 small regions, and their graph.

``patches`` is a geodesic Voronoi partition: one seed face per occupied
voxel (at least one per piece), one multi-source Dijkstra over the dual
graph. Every later step works on patches, so its cost barely grows with
the face count. ``split_creases`` (opt-in) splits a patch that straddles a
concave crease along it. ``patch_graph`` builds the ``PatchGraph``: area,
normal and centroid per patch, and the adjacency with boundary length and
concavity (the minima rule: concave bends only, convex ones weighted by
``convex_weight``). See docs/decisions/decompose.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from ...options import DecomposeOptions
from .prepare import Geo, dual_graph, group_sums, row_norm
from .smoothed import smoothed_patches


@dataclass(frozen=True)
class PatchGraph:
    """Patch-level data (p patches, q adjacent patch pairs).

    area     : (p,) float64 patch area
    normal   : (p, 3) float64 unit area-weighted mean normal
    centroid : (p, 3) float64 area-weighted centroid
    ea, eb   : (q,) int64 adjacent patch pairs, ea < eb, sorted
    length   : (q,) float64 length of their shared boundary
    kappa    : (q,) float64 concavity across it (``concavity`` of the
               patch normals and centroids)
    kappa2   : (q,) float64 the concavity the second pass uses, or None
               (then ``kappa``): on ``smoothed_patches`` (opt-in)
    """

    area: np.ndarray
    normal: np.ndarray
    centroid: np.ndarray
    ea: np.ndarray
    eb: np.ndarray
    length: np.ndarray
    kappa: np.ndarray
    kappa2: np.ndarray | None = None

    @property
    def second_kappa(self) -> np.ndarray:
        """The concavity the second pass uses: ``kappa2``, or ``kappa``."""
        return self.kappa if self.kappa2 is None else self.kappa2


def concavity(na, nb, ca, cb, convex_weight: float = 0.0) -> np.ndarray:
    """Bend (1 - cos of the normals ``na``, ``nb``) between elements with
    centroids ``ca``, ``cb``; where they meet convexly, ``convex_weight`` x it."""
    bend = 1 - np.einsum("ij,ij->i", na, nb).clip(-1, 1)
    side = np.einsum("ij,ij->i", cb - ca, na - nb)
    return np.where(side > 0, bend, convex_weight * bend)


def patches(g: Geo, n_patches: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,) patch of each face and (p,) seed face of each patch.

    A voxel's seed is its first face in ``g``'s order, which follows the
    positions (``prepare``), not the file: a shuffled mesh gets the same
    patches. (The face nearest the voxel's centre: 0.136 against 0.130 on
    psb-train, docs/decisions/decompose.md.)"""
    k = len(g.faces)
    if k <= n_patches:
        return np.arange(k), np.arange(k)
    # one seed per occupied voxel, voxel size chosen for ~n_patches seeds
    s = np.sqrt(g.total_area / n_patches)
    cmin = np.array([g.centroid[:, i].min() for i in range(3)])  # (10x faster than axis=0)
    vox = np.floor((g.centroid - cmin) / s).astype(np.int64)
    n1, n2 = vox[:, 1].max() + 1, vox[:, 2].max() + 1
    vk = (vox[:, 0] * n1 + vox[:, 1]) * n2 + vox[:, 2]
    seeds = _first_of_each(vk, (vox[:, 0].max() + 1) * n1 * n2)
    have = np.zeros(g.n_pieces, bool)
    have[g.piece[seeds]] = True
    if not have.all():
        _, firsts = np.unique(g.piece, return_index=True)
        seeds = np.unique(np.concatenate([seeds, firsts[~have]]))
    cen = g.centroid  # (rows gathered by np.take: 5x faster than cen[g.fa])
    w = row_norm(np.take(cen, g.fa, axis=0) - np.take(cen, g.fb, axis=0)) + 1e-12 * g.diag
    graph = dual_graph(g, w)
    _, _, src = dijkstra(
        graph, directed=False, indices=seeds, min_only=True, return_predecessors=True
    )
    lut = np.full(k, -1, np.int64)
    lut[seeds] = np.arange(len(seeds))
    patch = lut[np.maximum(src, 0)]
    patch[src < 0] = 0
    return patch, seeds


def _first_of_each(key: np.ndarray, n_keys: int) -> np.ndarray:
    """Sorted indices of the first occurrence of each value of ``key`` (in
    0..n_keys-1): ``np.unique(np.unique(key, return_index=True)[1])``, by
    a table instead of a stable sort when ``n_keys`` is small."""
    if n_keys > 4 * len(key) + 65536:
        return np.unique(np.unique(key, return_index=True)[1])
    first = np.full(n_keys, len(key), np.int64)
    np.minimum.at(first, key, np.arange(len(key)))
    mark = np.zeros(len(key) + 1, bool)
    mark[first] = True
    return np.flatnonzero(mark[:-1])


def split_creases(
    g: Geo, patch: np.ndarray, seeds: np.ndarray, tau: float, min_frac: float, bend: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Split patches that straddle a concave crease: the faces of a patch
    fall into the pieces left when its dual edges bending more than ``tau``
    (1 - cos, concave) are cut; every piece of at least ``min_frac`` x the
    mean patch area becomes a patch (seed: its face nearest its centroid),
    smaller pieces stay with the patch's largest piece."""
    same = patch[g.fa] == patch[g.fb]
    cut = _crease_cuts(g, np.flatnonzero(same), tau)
    if cut.size == 0:
        return patch, seeds
    keep = same.copy()
    keep[cut] = False
    nc, comp = connected_components(dual_graph(g, np.ones(len(keep)), keep), directed=False)
    carea = np.bincount(comp, weights=g.area, minlength=nc)
    cpatch = np.zeros(nc, np.int64)
    cpatch[comp] = patch
    npch = int(patch.max()) + 1
    # the largest piece of each patch keeps the patch's id
    order = np.lexsort((-carea, cpatch))
    first = np.r_[True, cpatch[order][1:] != cpatch[order][:-1]]
    big = carea >= min_frac * g.total_area / npch
    new = np.full(nc, -1, np.int64)
    new[order[first]] = cpatch[order[first]]
    extra = np.flatnonzero(big & (new < 0))
    if bend > 0 and extra.size:
        # a crease of the surface, not of its noise: the piece faces away
        # from the patch's largest piece
        cn = np.stack(
            [np.bincount(comp, weights=g.area * g.normal[:, i], minlength=nc) for i in range(3)], 1
        )
        cn /= np.maximum(np.linalg.norm(cn, axis=1), 1e-300)[:, None]
        main = np.zeros(npch, np.int64)
        main[cpatch[order[first]]] = order[first]
        cosb = np.einsum("ij,ij->i", cn[extra], cn[main[cpatch[extra]]])
        extra = extra[1 - cosb > bend]
    if extra.size == 0:
        return patch, seeds
    new[extra] = npch + np.arange(extra.size)
    rest = new < 0
    new[rest] = cpatch[rest]
    return new[comp], _piece_seeds(g, comp, carea, extra, new, seeds)


def _crease_cuts(g: Geo, e: np.ndarray, tau: float) -> np.ndarray:
    """The dual edges of ``e`` whose concave bend (``concavity``, convex ones
    0) is more than ``tau``: the bend first, the side test only where it is
    large (the same values as ``concavity`` on all of them)."""
    t = np.take  # (rows gathered by np.take: 5x faster than x[e])
    fa, fb = g.fa[e], g.fb[e]
    na, nb = t(g.normal, fa, 0), t(g.normal, fb, 0)
    x = ~(1 - np.einsum("ij,ij->i", na, nb).clip(-1, 1) <= tau)
    side = np.einsum("ij,ij->i", t(g.centroid, fb[x], 0) - t(g.centroid, fa[x], 0), na[x] - nb[x])
    return e[x][side > 0]


def _piece_seeds(g, comp, carea, extra, new, seeds) -> np.ndarray:
    """Seeds after ``split_creases``: the old ones, then for each split-off
    piece ``extra`` (ids into ``comp``'s pieces, patch ``new[piece]``) its
    face nearest the piece's centroid. A patch whose seed fell into a
    split-off piece keeps it (seeds only place the thickness probes)."""
    nc, npch = len(carea), len(seeds)
    cen = (
        np.stack(
            [np.bincount(comp, weights=g.area * g.centroid[:, i], minlength=nc) for i in range(3)],
            1,
        )
        / np.maximum(carea, 1e-300)[:, None]
    )
    isx = np.zeros(nc, bool)
    isx[extra] = True
    f = np.flatnonzero(isx[comp])
    d = np.linalg.norm(g.centroid[f] - cen[comp[f]], axis=1)
    o = np.lexsort((d, comp[f]))
    fs = f[o]
    firstf = np.r_[True, comp[fs][1:] != comp[fs][:-1]]
    pick = fs[firstf]  # one face per extra piece, in increasing comp order
    new_seeds = np.empty(npch + extra.size, np.int64)
    new_seeds[:npch] = seeds
    new_seeds[new[comp[pick]]] = pick
    return new_seeds


def patch_graph(g: Geo, patch: np.ndarray, o: DecomposeOptions) -> PatchGraph:
    """The ``PatchGraph`` of ``patch`` (k,), the patch of each face."""
    npch = int(patch.max()) + 1
    area = np.bincount(patch, weights=g.area, minlength=npch)
    an = group_sums(patch, g.area[:, None] * g.normal, npch)
    cen = group_sums(patch, g.area[:, None] * g.centroid, npch) / np.maximum(area, 1e-300)[:, None]
    nrm = an / np.maximum(np.linalg.norm(an, axis=1), 1e-300)[:, None]
    pa, pb = patch[g.fa], patch[g.fb]
    cross = pa != pb
    a = np.minimum(pa[cross], pb[cross])
    b = np.maximum(pa[cross], pb[cross])
    key = a * npch + b
    uk, inv = np.unique(key, return_inverse=True)
    L = np.bincount(inv, weights=g.elen[cross])
    ea, eb = uk // npch, uk % npch
    t = np.take
    kappa = concavity(t(nrm, ea, 0), t(nrm, eb, 0), t(cen, ea, 0), t(cen, eb, 0), o.convex_weight)
    k2 = None
    if o.conc_scale > 0:
        n2, c2 = smoothed_patches(g, patch, o.conc_scale, o.n_patches)
        k2 = concavity(n2[ea], n2[eb], c2[ea], c2[eb], o.convex_weight)
        if o.conc_scale_first:  # both passes
            kappa, k2 = k2, None
    return PatchGraph(
        area=area, normal=nrm, centroid=cen, ea=ea, eb=eb, length=L, kappa=kappa, kappa2=k2
    )
