"""Geometry of the decomposition (private helper of decompose.py).

``prepare``: validate and clean the input (merge coincident vertices, drop
degenerate faces, dual edges, connected pieces, outward normals).
``patches``: a geodesic Voronoi partition of the faces into ~1500 patches,
the unit every later step works on (NumPy over 1500 nodes, not 30k faces).
``medial_radius``: local thickness by shrinking balls (a cheap stand-in for
the shape diameter function), then ``dilate`` and ``smooth`` over patches.
``patch_graph``: patch adjacency with boundary length and concavity.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from ...errors import InputError
from ...options import DecomposeOptions
from ...types import Mesh


class Geo:
    """Cleaned face data shared by the steps (valid faces only).

    faces    : (k, 3) int64 faces over merged vertices
    keep     : (k,) int64 index of each valid face in the input mesh
    centroid : (k, 3), normal : (k, 3) unit, area : (k,)
    fa, fb   : (e,) dual edges (face pairs sharing a mesh edge)
    elen     : (e,) length of the shared edge
    piece    : (k,) connected piece of each face
    """


def prepare(mesh: Mesh) -> Geo:
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise InputError(mesh.source, "mesh arrays have the wrong shape")
    if len(f) == 0:
        raise InputError(mesh.source, "mesh has no faces")
    if not np.isfinite(v).all():
        raise InputError(mesh.source, "mesh has non-finite vertex coordinates")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(mesh.source, "face indices out of range")
    lo, hi = v.min(axis=0), v.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    if not diag > 0:
        raise InputError(mesh.source, "mesh has zero extent")
    # merge coincident vertices (seams of OBJ/glTF files split them)
    # (one int64 key per position: np.unique over rows is 5x slower)
    q = np.round((v - lo) / (diag * 1e-9)).astype(np.int64)
    key = q[:, 0] * np.int64(0x9E3779B1) ^ q[:, 1] * np.int64(0x85EBCA77) ^ q[:, 2]
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    inv = inv.ravel()
    vm = v[first]
    fm = inv[f]
    tri = vm[fm]
    cr = _cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dbl = np.linalg.norm(cr, axis=1)
    ok = (
        (fm[:, 0] != fm[:, 1])
        & (fm[:, 1] != fm[:, 2])
        & (fm[:, 0] != fm[:, 2])
        & (dbl > (diag * 1e-9) ** 2)
    )
    if not ok.any():
        raise InputError(mesh.source, "every face is degenerate (zero area)")
    g = Geo()
    g.diag = diag
    g.keep = np.flatnonzero(ok)
    g.faces = fm[ok]
    g.vertices = vm
    g.area = dbl[ok] / 2
    g.normal = cr[ok] / dbl[ok, None]
    g.centroid = tri[ok].mean(axis=1)
    g.total_area = float(g.area.sum())
    _dual(g)
    return g


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross is 3x slower here)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _orient(g: Geo) -> None:
    """Make the winding consistent within each piece (files mixing clockwise
    and counter-clockwise faces): flip the normal of every face whose path
    from its piece's root in a BFS tree crosses an odd number of disagreeing
    edges. The parity is summed by pointer doubling, not a Python loop."""
    from scipy.sparse.csgraph import breadth_first_order

    k = len(g.faces)
    _, roots = np.unique(g.piece, return_index=True)
    # one virtual node (index k) joined to a root face of every piece
    ra = np.r_[g.fa, np.full(len(roots), k)]
    rb = np.r_[g.fb, roots]
    G = coo_matrix((np.ones(len(ra)), (ra, rb)), shape=(k + 1, k + 1)).tocsr()
    _, pred = breadth_first_order(G, k, directed=False, return_predecessors=True)
    pred = pred[:k]
    pred[pred < 0] = k
    # disagreement of each face with its BFS parent
    key = np.minimum(g.fa, g.fb) * (k + 1) + np.maximum(g.fa, g.fb)
    order = np.argsort(key)
    q = np.minimum(np.arange(k), pred) * (k + 1) + np.maximum(np.arange(k), pred)
    pos = np.clip(np.searchsorted(key[order], q), 0, max(len(key) - 1, 0))
    par = np.zeros(k + 1, bool)
    if len(key):
        hit = key[order][pos] == q
        par[:k] = hit & ~g.agree[order][pos]
    anc = np.r_[pred, k]
    while (anc[:k] != k).any():
        par = par ^ np.where(anc == k, False, par[anc])
        anc = anc[anc]
    g.normal[par[:k]] *= -1


def _dual(g: Geo) -> None:
    """Dual edges between faces sharing a mesh edge, and connected pieces."""
    faces = g.faces
    k = len(faces)
    nv = len(g.vertices)
    u, w = faces.ravel(), faces[:, [1, 2, 0]].ravel()  # edge 3f+i: corner i to i+1
    e = np.stack([np.minimum(u, w), np.maximum(u, w)], axis=1)
    key = e[:, 0] * nv + e[:, 1]
    order = np.argsort(key)
    ks = key[order]
    same = ks[1:] == ks[:-1]
    fid = order // 3
    fa, fb = fid[:-1][same], fid[1:][same]
    h1, h2 = order[:-1][same], order[1:][same]
    ev = e[h1]
    sel = fa != fb
    g.fa, g.fb = fa[sel], fb[sel]
    ev = ev[sel]
    # two faces agree on their winding when they run their shared edge in
    # opposite directions
    fwd = u < w
    g.agree = fwd[h1[sel]] != fwd[h2[sel]]
    g.elen = np.linalg.norm(g.vertices[ev[:, 0]] - g.vertices[ev[:, 1]], axis=1)
    g.ev = ev
    adj = coo_matrix((np.ones(len(g.fa)), (g.fa, g.fb)), shape=(k, k))
    g.n_pieces, g.piece = connected_components(adj, directed=False)
    if not g.agree.all():
        _orient(g)
    # orient each closed piece outward (signed volume); flips normals only
    # (from the normals, which _orient may have flipped: cross(v1, v2) . v0
    # equals twice the area times n . v0)
    vol6 = 2 * g.area * np.einsum("ij,ij->i", g.normal, g.vertices[faces[:, 0]])
    pv = np.bincount(g.piece, weights=vol6, minlength=g.n_pieces)
    flip = pv[g.piece] < 0
    g.normal[flip] *= -1


# ----------------------------------------------------------------------------
# local thickness: shrinking-ball medial radius (Ma, Bae, Choi 2012)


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
    p = g.centroid[query]
    n = g.normal[query]
    tree = cKDTree(p)
    kk = min(6, len(query))
    r = np.full(len(query), rmax)
    active = np.arange(len(query))
    cmin = np.cos(min_angle)
    near2 = (2.0 * np.sqrt(g.total_area / len(query))) ** 2  # two sample spacings
    for _ in range(iters):
        if active.size == 0:
            break
        pa, na, ra = p[active], n[active], r[active]
        c = pa - na * ra[:, None]
        d, j = tree.query(c, k=kk)
        d = d.reshape(len(active), kk)
        j = j.reshape(len(active), kk)
        q = p[j]  # (a, k, 3)
        u = (pa - c) / np.maximum(ra, 1e-300)[:, None]
        w = (q - c[:, None]) / np.maximum(d, 1e-300)[..., None]
        sep = np.einsum("ij,ikj->ik", u, w)  # cos of the separation angle
        near = np.einsum("ikj,ikj->ik", q - pa[:, None], q - pa[:, None]) < near2
        ok = (j != active[:, None]) & ~((sep > cmin) & near) & (d < ra[:, None] * (1 - 1e-4))
        has = ok.any(axis=1)
        first = np.argmax(ok, axis=1)
        qq = q[np.arange(len(active)), first]
        diff = pa - qq
        den = 2 * np.einsum("ij,ij->i", diff, na)
        rn = np.einsum("ij,ij->i", diff, diff) / np.maximum(den, 1e-300)
        rn = np.where(den > 1e-300, rn, ra)
        shrink = has & (rn < ra)
        r[active[shrink]] = rn[shrink]
        active = active[shrink]
    return r


def dilate(pg: dict, x: np.ndarray, steps: int) -> np.ndarray:
    """Max of ``x`` (p,) over each patch and its neighbours, ``steps`` times.

    The medial radius drops to zero at convex edges (a ball tangent near the
    edge of a box hits the adjacent face), where the shape diameter does not;
    a max filter removes those rims before they split flat faces."""
    for _ in range(steps):
        y = x.copy()
        np.maximum.at(y, pg["ea"], x[pg["eb"]])
        np.maximum.at(y, pg["eb"], x[pg["ea"]])
        x = y
    return x


def smooth(pg: dict, x: np.ndarray, steps: int) -> np.ndarray:
    """Average ``x`` (p,) over each patch and its neighbours, ``steps`` times."""
    n = len(x)
    w = pg["L"]
    A = coo_matrix(
        (np.r_[w, w], (np.r_[pg["ea"], pg["eb"]], np.r_[pg["eb"], pg["ea"]])), shape=(n, n)
    ).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    for _ in range(steps):
        x = (x * deg + A @ x) / np.maximum(2 * deg, 1e-300)
    return x


# ----------------------------------------------------------------------------
# patches: a geodesic Voronoi partition of the faces into small regions


def concavity(na, nb, ca, cb, convex_weight: float = 0.0) -> np.ndarray:
    """Bend (1 - cos of the normals ``na``, ``nb``) between elements with
    centroids ``ca``, ``cb``; where they meet convexly, ``convex_weight`` x it."""
    bend = 1 - np.einsum("ij,ij->i", na, nb).clip(-1, 1)
    side = np.einsum("ij,ij->i", cb - ca, na - nb)
    return np.where(side > 0, bend, convex_weight * bend)


def face_concavity(g: Geo) -> np.ndarray:
    """(e,) concave bend across each dual edge, 0 where the edge is convex
    (the test of ``patch_graph``, per face)."""
    return concavity(g.normal[g.fa], g.normal[g.fb], g.centroid[g.fa], g.centroid[g.fb])


def patches(g: Geo, n_patches: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,) patch of each face and (p,) seed face of each patch."""
    k = len(g.faces)
    if k <= n_patches:
        return np.arange(k), np.arange(k)
    # one seed per occupied voxel, voxel size chosen for ~n_patches seeds
    s = np.sqrt(g.total_area / n_patches)
    vox = np.floor((g.centroid - g.centroid.min(axis=0)) / s).astype(np.int64)
    vk = (vox[:, 0] * (vox[:, 1].max() + 1) + vox[:, 1]) * (vox[:, 2].max() + 1) + vox[:, 2]
    _, seeds = np.unique(vk, return_index=True)
    have = np.zeros(g.n_pieces, bool)
    have[g.piece[seeds]] = True
    if not have.all():
        _, firsts = np.unique(g.piece, return_index=True)
        seeds = np.concatenate([seeds, firsts[~have]])
    seeds = np.unique(seeds)
    w = np.linalg.norm(g.centroid[g.fa] - g.centroid[g.fb], axis=1) + 1e-12 * g.diag
    graph = coo_matrix((w, (g.fa, g.fb)), shape=(k, k)).tocsr()
    _, _, src = dijkstra(
        graph, directed=False, indices=seeds, min_only=True, return_predecessors=True
    )
    lut = np.full(k, -1, np.int64)
    lut[seeds] = np.arange(len(seeds))
    patch = lut[np.maximum(src, 0)]
    patch[src < 0] = 0
    return patch, seeds


def split_creases(
    g: Geo, patch: np.ndarray, seeds: np.ndarray, tau: float, min_frac: float, bend: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Split patches that straddle a concave crease: the faces of a patch
    fall into the pieces left when its dual edges bending more than ``tau``
    (1 - cos, concave) are cut; every piece of at least ``min_frac`` x the
    mean patch area becomes a patch (seed: its face nearest its centroid),
    smaller pieces stay with the patch's largest piece."""
    k = len(g.faces)
    kc = face_concavity(g)
    same = patch[g.fa] == patch[g.fb]
    keep = same & (kc <= tau)
    if keep.sum() == same.sum():
        return patch, seeds
    adj = coo_matrix((np.ones(keep.sum()), (g.fa[keep], g.fb[keep])), shape=(k, k))
    nc, comp = connected_components(adj, directed=False)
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
    out = new[comp]
    # seed of each new patch: its face nearest the piece's centroid
    cen = (
        np.stack(
            [np.bincount(comp, weights=g.area * g.centroid[:, i], minlength=nc) for i in range(3)],
            1,
        )
        / np.maximum(carea, 1e-300)[:, None]
    )
    f = np.flatnonzero(np.isin(comp, extra))
    d = np.linalg.norm(g.centroid[f] - cen[comp[f]], axis=1)
    o = np.lexsort((d, comp[f]))
    fs = f[o]
    firstf = np.r_[True, comp[fs][1:] != comp[fs][:-1]]
    pick = fs[firstf]  # one face per extra piece, in increasing comp order
    new_seeds = np.empty(npch + extra.size, np.int64)
    new_seeds[:npch] = seeds
    new_seeds[new[comp[pick]]] = pick
    # a patch whose seed fell into a split-off piece keeps it (seeds only
    # place the thickness probes)
    return out, new_seeds


def patch_graph(g: Geo, patch: np.ndarray, seeds: np.ndarray, o: DecomposeOptions):
    """Patch-level data: area, normal, centroid, thickness, and the adjacency
    with shared boundary length and concavity."""
    npch = int(patch.max()) + 1
    area = np.bincount(patch, weights=g.area, minlength=npch)
    an = np.stack(
        [np.bincount(patch, weights=g.area * g.normal[:, i], minlength=npch) for i in range(3)], 1
    )
    cen = (
        np.stack(
            [
                np.bincount(patch, weights=g.area * g.centroid[:, i], minlength=npch)
                for i in range(3)
            ],
            1,
        )
        / np.maximum(area, 1e-300)[:, None]
    )
    nrm = an / np.maximum(np.linalg.norm(an, axis=1), 1e-300)[:, None]
    pa, pb = patch[g.fa], patch[g.fb]
    cross = pa != pb
    a = np.minimum(pa[cross], pb[cross])
    b = np.maximum(pa[cross], pb[cross])
    key = a * npch + b
    uk, inv = np.unique(key, return_inverse=True)
    L = np.bincount(inv, weights=g.elen[cross])
    ea, eb = uk // npch, uk % npch
    kappa = concavity(nrm[ea], nrm[eb], cen[ea], cen[eb], o.convex_weight)
    return dict(area=area, nrm=nrm, cen=cen, ea=ea, eb=eb, L=L, kappa=kappa)


# ----------------------------------------------------------------------------
# refinement of long faces (low-poly models)


def longest_edge(g: Geo) -> np.ndarray:
    """(k,) length of each valid face's longest edge."""
    f, v = g.faces, g.vertices
    return np.linalg.norm(v[f] - v[f[:, [1, 2, 0]]], axis=2).max(axis=1)


def refine(
    vertices: np.ndarray, faces: np.ndarray, h: float, max_faces: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Split every edge longer than ``h`` at its midpoint, round after round,
    until none is longer or the next round would pass ``max_faces``.

    vertices (n, 3) float64, faces (m, 3) int64 -> (vertices (n', 3),
    faces (m', 3), parent (m',) index into ``faces`` of each new face), or
    None when no edge is longer than ``h``. Conforming (red-green): a split
    edge gets one midpoint shared by both its faces, and a face with 1, 2 or
    3 split edges becomes 2, 3 or 4 faces of the same winding, so the dual
    graph stays connected exactly where the input's is.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    parent = np.arange(len(f))
    done_any = False
    while True:
        nv = len(v)
        a, b = f, f[:, [1, 2, 0]]  # edge i runs corner i -> i + 1
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        mark = np.linalg.norm(v[a] - v[b], axis=2) > h
        cnt = mark.sum(axis=1)
        if not cnt.any() or len(f) + int(cnt.sum()) > max_faces:
            break
        uk, inv = np.unique((lo * nv + hi)[mark], return_inverse=True)
        v = np.vstack([v, (v[uk // nv] + v[uk % nv]) / 2])
        mid = np.full(f.shape, -1, np.int64)
        mid[mark] = nv + inv.ravel()
        # rotate each face so its pattern is canonical: one split edge is
        # edge 0, two are edges 0 and 1 (edge 2 whole)
        r = np.where(cnt == 2, (np.argmin(mark, axis=1) + 1) % 3, np.argmax(mark, axis=1))
        r = np.where(cnt == 3, 0, r)
        idx = (r[:, None] + np.arange(3)) % 3
        fv = np.take_along_axis(f, idx, 1)
        fm = np.take_along_axis(mid, idx, 1)
        v0, v1, v2 = fv[:, 0], fv[:, 1], fv[:, 2]
        m0, m1, m2 = fm[:, 0], fm[:, 1], fm[:, 2]
        out, par = [f[cnt == 0]], [parent[cnt == 0]]
        for c, tris in (
            (1, [(v0, m0, v2), (m0, v1, v2)]),
            (2, [(m0, v1, m1), (v0, m0, m1), (v0, m1, v2)]),
            (3, [(v0, m0, m2), (m0, v1, m1), (m2, m1, v2), (m0, m1, m2)]),
        ):
            s = cnt == c
            if s.any():
                for t in tris:
                    out.append(np.stack([x[s] for x in t], axis=1))
                    par.append(parent[s])
        f = np.vstack(out)
        parent = np.concatenate(par)
        done_any = True
    return (v, f, parent) if done_any else None


def span_vote(g: Geo, sub: Geo, parent: np.ndarray, lab: np.ndarray, n: int) -> np.ndarray:
    """(k,) label of each face of ``g`` from the labels ``lab`` (r,) of its
    sub-faces in the refined ``sub`` (``parent`` (r,) maps them to ``g``):
    the label whose sub-faces span the longest stretch of the face along its
    longest edge (ties: the larger area).

    Not by area nor by count: a sliver from a foot up to the hip (the
    retriangulated side of a cylinder union) has most of its area, and of
    its sub-faces, at its wide end, in the body, but lies along the leg; by
    area the body took it and drew a flap down to the foot."""
    f, v = g.faces, g.vertices
    e = v[f[:, [1, 2, 0]]] - v[f]  # (k, 3, 3) edge vectors
    length = np.linalg.norm(e, axis=2)
    u = e[np.arange(len(f)), np.argmax(length, axis=1)]
    u /= np.maximum(np.linalg.norm(u, axis=1), 1e-300)[:, None]
    t = np.einsum("rcj,rj->rc", sub.vertices[sub.faces] - v[f[parent, 0]][:, None], u[parent])
    key = parent * n + lab
    hi = np.full(len(f) * n, -np.inf)
    lo = np.full(len(f) * n, np.inf)
    np.maximum.at(hi, key, t.max(axis=1))
    np.minimum.at(lo, key, t.min(axis=1))
    span = np.where(np.isfinite(hi), hi - lo, -1.0)
    area = np.bincount(key, weights=sub.area, minlength=len(f) * n)
    score = span + 1e-6 * area / np.maximum(area.max(), 1e-300) * np.maximum(length.max(), 1e-300)
    return score.reshape(len(f), n).argmax(axis=1)
