"""Part boundaries moved from patch borders onto the surface's creases.

Public: ``refine_boundaries(g, patch, pg, reg, rings, min_area, eta) -> (k,) face labels``.

Every step before this one works on patches, so a part's boundary runs
along patch borders, up to a patch away from the crease the humans cut at.
Per pair of adjacent parts A, B (Katz & Tal 2003, "fuzzy" boundaries by a
minimum cut): the band is the patches of either part within ``rings``
patch steps of their boundary; its faces are relabelled by the minimum cut
of the dual graph between A's faces outside the band (source) and B's
(sink), an edge costing its length / (1 + concavity / the band's mean
concavity): cheap along a concave crease, dear across a smooth or convex
surface. A cut that would empty a part is not taken; a part the cuts leave
under ``min_area`` joins the neighbour it shares the longest boundary with.
Bands that neither overlap nor touch are cut in one graph (PyMaxflow).
"""

from __future__ import annotations

import maxflow
import numpy as np
from scipy.sparse import csr_matrix

from .patches import PatchGraph, concavity
from .prepare import Geo


def refine_boundaries(
    g: Geo,
    patch: np.ndarray,
    pg: PatchGraph,
    reg: np.ndarray,
    rings: int,
    min_area: float = 0.0,
    eta: float = 1.0,
) -> np.ndarray:
    """(k,) part of each face of ``g`` from the parts ``reg`` (p,) of its
    patches ``patch`` (k,), the boundaries moved within ``rings`` patches;
    a part left under ``min_area`` (share of the area) joins a neighbour."""
    lab = reg[patch].astype(np.int64)
    if rings <= 0 or int(reg.max()) == 0:
        return lab
    fa, fb = g.fa, g.fb
    P = len(pg.area)
    ra, rb = reg[pg.ea], reg[pg.eb]
    x = np.flatnonzero(ra != rb)
    R = int(reg.max()) + 1
    key = np.minimum(ra[x], rb[x]) * R + np.maximum(ra[x], rb[x])
    bands = []
    for pair in np.unique(key):
        a, b = divmod(int(pair), R)
        # the band: patches of a or b within `rings` patch steps of their boundary
        cross = x[key == pair]
        band = np.zeros(P, bool)
        band[pg.ea[cross]] = band[pg.eb[cross]] = True
        if rings > 1:
            mine = (reg == a) | (reg == b)
            for _ in range(rings - 1):
                grow = band.copy()
                grow[pg.ea[band[pg.eb]]] = True
                grow[pg.eb[band[pg.ea]]] = True
                band = grow & mine
        bands.append((a, b, band))
    if not bands:  # separate pieces: no boundary to move
        return lab
    # the dual edges that touch a band, and their concavity
    union = np.logical_or.reduce([band for _, _, band in bands])[patch]
    near = np.flatnonzero(union[fa] | union[fb])
    na, nb = fa[near], fb[near]
    conc = concavity(g.normal[na], g.normal[nb], g.centroid[na], g.centroid[nb])
    elen = g.elen[near]
    parea = np.bincount(lab, weights=g.area, minlength=R)  # kept up to date by _cut
    # the cuts work on the faces of those edges alone (renumbered 0..u-1)
    touched = np.zeros(len(lab), bool)
    touched[na] = touched[nb] = True
    u = np.flatnonzero(touched)
    loc = np.cumsum(touched) - 1
    sub, ua, ub, sub_patch, sub_area = lab[u], loc[na], loc[nb], patch[u], g.area[u]
    for group in _rounds(pg, [band for _, _, band in bands]):
        sub = _cut(
            sub, [bands[i] for i in group], sub_patch, ua, ub, elen, conc, eta, sub_area, parea
        )
    lab[u] = sub
    return _absorb(lab, parea, min_area * g.total_area, fa, fb, g.elen)


def _absorb(lab, parea, min_area, fa, fb, elen):
    """``lab`` with every part the cuts left under ``min_area`` (the body
    never) given to the neighbour it shares the longest boundary with,
    smallest first; labels stay 0..R-1 (an emptied label keeps its number)."""
    while True:
        small = np.flatnonzero((parea > 0) & (parea < min_area))
        small = small[small != int(np.argmax(parea))]
        if small.size == 0:
            return lab
        p = int(small[np.argmin(parea[small])])
        la, lb = lab[fa], lab[fb]
        x = (la != lb) & ((la == p) | (lb == p))
        if not x.any():
            return lab
        other = np.where(la[x] == p, lb[x], la[x])
        q = int(np.argmax(np.bincount(other, weights=elen[x], minlength=len(parea))))
        lab = np.where(lab == p, q, lab)
        parea[q] += parea[p]
        parea[p] = 0.0


def _rounds(pg: PatchGraph, bands: list) -> list[list[int]]:
    """The bands in groups (greedy, in order) of bands that neither overlap
    nor touch, so that the cuts of a group are independent: one graph."""
    n = len(pg.area)
    adj = csr_matrix((np.ones(2 * len(pg.ea)), (np.r_[pg.ea, pg.eb], np.r_[pg.eb, pg.ea])), (n, n))
    B = np.array(bands, dtype=float)  # (pairs, patches)
    near = (B + (adj @ B.T).T) > 0
    clash = (near.astype(float) @ B.T) > 0
    groups: list[list[int]] = []
    for i in range(len(bands)):
        for grp in groups:
            if not clash[i, grp].any():
                grp.append(i)
                break
        else:
            groups.append([i])
    return groups


def _cut(lab, group, patch, na, nb, elen, conc, eta, area, parea):
    """``lab`` with the band faces of each pair (a, b, band) of ``group``
    relabelled (in place) by the minimum cut between a's faces outside the
    band and b's, over the dual edges (na, nb) of lengths ``elen`` and
    concavities ``conc``; a cut that would empty a part is not taken."""
    k = len(lab)
    pair = np.full(k, -1, np.int64)  # the pair whose band holds each face
    pa = np.array([a for a, _, _ in group])
    pb = np.array([b for _, b, _ in group])
    for j, (a, b, band) in enumerate(group):
        pair[band[patch] & ((lab == a) | (lab == b))] = j
    faces = np.flatnonzero(pair >= 0)
    if faces.size == 0:
        return lab
    n = faces.size
    pos = np.full(k, -1, np.int64)
    pos[faces] = np.arange(n)
    # the edges of a band: both ends in it, or one end in it and the other
    # outside it, in part a (to the source) or part b (to the sink)
    ja, jb = pair[na], pair[nb]
    j = np.maximum(ja, jb)
    e = np.flatnonzero(j >= 0)
    j, ua, ub = j[e], na[e], nb[e]
    la, lb = lab[ua], lab[ub]
    ok = ((la == pa[j]) | (la == pb[j])) & ((lb == pa[j]) | (lb == pb[j]))
    e, j, ua, ub, la, lb = e[ok], j[ok], ua[ok], ub[ok], la[ok], lb[ok]
    m = len(group)
    side_a = _min_cut(n, pos[ua], pos[ub], la, lb, j, pa, _capacities(elen[e], conc[e], j, m, eta))
    jf = pair[faces]
    new = np.where(side_a, pa[jf], pb[jf])
    old = lab[faces]
    moved = area[faces] * (old != new)
    to_b = np.bincount(jf, weights=moved * (old == pa[jf]), minlength=m)  # from a to b
    to_a = np.bincount(jf, weights=moved * (old == pb[jf]), minlength=m)
    take = (to_b - to_a < parea[pa]) & (to_a - to_b < parea[pb])  # no part is emptied
    np.add.at(parea, pa[take], (to_a - to_b)[take])
    np.add.at(parea, pb[take], (to_b - to_a)[take])
    keep = take[jf]
    lab[faces[keep]] = new[keep]
    return lab


def _capacities(elen, c, j, m, eta):
    """Each edge's capacity, its length / (1 + concavity / (eta x the mean
    concavity of its pair ``j``'s band)), over its band's mean."""

    def mean(x):
        return np.bincount(j, weights=x, minlength=m) / np.maximum(np.bincount(j, minlength=m), 1)

    w = elen / (1.0 + c / np.maximum(eta * mean(c)[j], 1e-12))
    return w / np.maximum(mean(w), 1e-300)[j]


def _min_cut(n, node_u, node_v, lu, lv, j, pa, cap) -> np.ndarray:
    """(n,) True for the band faces on the source side of the minimum cut
    over the edges (u, v): between two band faces (node numbers ``node_u``,
    ``node_v`` >= 0), or from a band face to a face outside it (node -1) of
    part ``pa[j]`` of the edge's pair ``j`` (to the source) or of its other
    part (to the sink); ``lu``, ``lv`` are the ends' parts."""
    inside_u, inside_v = node_u >= 0, node_v >= 0
    both = inside_u & inside_v
    graph = maxflow.Graph[float](n, int(both.sum()))
    graph.add_nodes(n)
    graph.add_edges(node_u[both], node_v[both], cap[both], cap[both])
    one = inside_u ^ inside_v
    node = np.where(inside_u, node_u, node_v)[one]
    to_src = np.where(inside_u, lv, lu)[one] == pa[j[one]]
    graph.add_grid_tedges(
        np.arange(n),
        np.bincount(node[to_src], weights=cap[one][to_src], minlength=n),
        np.bincount(node[~to_src], weights=cap[one][~to_src], minlength=n),
    )
    graph.maxflow()
    return ~graph.get_grid_segments(np.arange(n))
