"""The decomposition's view of a mesh: validated, cleaned face data (``Geo``).

``prepare`` checks the arrays (shape, finiteness, index range, extent), merges
coincident vertices (one int64 key per quantised position), drops degenerate
faces, finds the dual edges (face pairs sharing a mesh edge) and the connected
pieces, makes the winding consistent within each piece (BFS parity, summed by
pointer doubling) and turns every closed piece's normals outward (signed
volume). A face repeated on the same vertices is kept once. Vertices and
faces come out in an order of their positions, not of the file, so the
decomposition does not depend on the order a model's faces are stored in. See docs/decisions/decompose.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ...errors import InputError
from ...types import Mesh


@dataclass(frozen=True)
class Geo:
    """Cleaned face data shared by the steps (valid faces only; k faces,
    e dual edges, n merged vertices).

    vertices   : (n, 3) float64 merged vertex positions
    faces      : (k, 3) int64 faces over ``vertices``
    keep       : (k,) int64 index of each valid face in the input mesh
    area       : (k,) float64 face areas
    normal     : (k, 3) float64 unit normals, outward per closed piece
    centroid   : (k, 3) float64 face centroids
    fa, fb     : (e,) int64 dual edges (faces sharing a mesh edge)
    elen       : (e,) float64 length of the shared mesh edge
    csr_order  : (e,) int64 the dual edges by fa, then fb (the order of
                 their CSR matrix, ``dual_graph``), or None when two faces
                 share more than one edge
    piece      : (k,) int32 connected piece of each face
    n_pieces   : number of pieces
    diag       : bounding-box diagonal of the input vertices
    total_area : sum of ``area``
    """

    vertices: np.ndarray
    faces: np.ndarray
    keep: np.ndarray
    area: np.ndarray
    normal: np.ndarray
    centroid: np.ndarray
    fa: np.ndarray
    fb: np.ndarray
    elen: np.ndarray
    piece: np.ndarray
    n_pieces: int
    diag: float
    total_area: float
    csr_order: np.ndarray | None = None


def _check(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64, faces (m, 3) int64), or InputError."""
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
    return v, f


def prepare(mesh: Mesh) -> Geo:
    """Validate and clean ``mesh`` (raises InputError with a one-line reason)."""
    v, f = _check(mesh)
    # per column (a reduction over axis 0 of (n, 3) is 10x slower)
    lo, hi = (np.array([op(v[:, i]) for i in range(3)]) for op in (np.min, np.max))
    diag = float(np.linalg.norm(hi - lo))
    if not diag > 0:
        raise InputError(mesh.source, "mesh has zero extent")
    vm, inv = _merge_vertices(v, lo, diag)
    fm = inv[f]
    tri = np.take(vm, fm, axis=0)  # (rows gathered by np.take: 5x faster than vm[fm])
    cr = _cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dbl = row_norm(cr)
    ok = (
        (fm[:, 0] != fm[:, 1])
        & (fm[:, 1] != fm[:, 2])
        & (fm[:, 0] != fm[:, 2])
        & (dbl > (diag * 1e-9) ** 2)
    )
    if not ok.any():
        raise InputError(mesh.source, "every face is degenerate (zero area)")
    # the valid faces in a canonical order (by their sorted merged vertex
    # indices, which follow the positions): every later sum runs in the same
    # order whatever the order of the file, so its rounding does too
    keep = _canonical_order(fm, np.flatnonzero(ok), len(vm))
    faces, area = np.take(fm, keep, axis=0), dbl[keep] / 2
    normal = np.take(cr, keep, axis=0) / dbl[keep, None]
    tk = np.take(tri, keep, axis=0)  # (the centroid: the sum mean(axis=1) makes, / 3)
    fa, fb, agree, elen = _dual(faces, vm)
    k = len(faces)
    # the dual graph's CSR once, its data the dual edge numbers (+1): their
    # order in it, for ``dual_graph``
    adj = coo_matrix((np.arange(1.0, len(fa) + 1), (fa, fb)), shape=(k, k)).tocsr()
    n_pieces, piece = connected_components(adj, directed=False)
    csr_order = adj.data.astype(np.int64) - 1 if adj.nnz == len(fa) else None
    if not agree.all():
        normal[_odd_winding(k, fa, fb, agree, piece)] *= -1
    # orient each closed piece outward (signed volume); flips normals only
    # (from the normals, which may have been flipped: cross(v1, v2) . v0
    # equals twice the area times n . v0)
    vol6 = 2 * area * np.einsum("ij,ij->i", normal, np.take(vm, faces[:, 0], axis=0))
    pv = np.bincount(piece, weights=vol6, minlength=n_pieces)
    normal[pv[piece] < 0] *= -1
    return Geo(
        vertices=vm,
        faces=faces,
        keep=keep,
        area=area,
        normal=normal,
        centroid=(tk[:, 0] + tk[:, 1] + tk[:, 2]) / 3,
        fa=fa,
        fb=fb,
        elen=elen,
        piece=piece,
        n_pieces=int(n_pieces),
        diag=diag,
        total_area=float(area.sum()),
        csr_order=csr_order,
    )


def dual_graph(g: Geo, data: np.ndarray, mask: np.ndarray | None = None) -> csr_matrix:
    """(k, k) CSR matrix of the dual edges fa -> fb (``mask``: only those)
    with ``data`` (e,): ``coo_matrix((data, (fa, fb))).tocsr()``, the same
    arrays, from ``g.csr_order`` without the conversion."""
    k = len(g.faces)
    if g.csr_order is None:
        m = slice(None) if mask is None else mask
        return coo_matrix((data[m], (g.fa[m], g.fb[m])), shape=(k, k)).tocsr()
    o = g.csr_order if mask is None else g.csr_order[mask[g.csr_order]]
    ptr = np.zeros(k + 1, np.int32)
    np.cumsum(np.bincount(g.fa[o], minlength=k), out=ptr[1:])
    return csr_matrix((data[o], g.fb[o].astype(np.int32), ptr), shape=(k, k))


def _merge_vertices(v: np.ndarray, lo: np.ndarray, diag: float):
    """Coincident vertices merged (seams of OBJ/glTF files split them):
    (merged (n', 3), (n,) merged index of each vertex). One int64 key per
    position (np.unique over rows is 5x slower); merged vertices in key
    order, each at its group's first position by coordinates, not by file
    order: a shuffled file gives the same numbers."""
    q = np.round((v - lo) / (diag * 1e-9)).astype(np.int64)
    key = q[:, 0] * np.int64(0x9E3779B1) ^ q[:, 1] * np.int64(0x85EBCA77) ^ q[:, 2]
    uk, inv = np.unique(key, return_inverse=True)
    inv = inv.ravel()
    if len(uk) == len(v):  # no coincident vertices (the lexsort: 8 ms on 15k)
        vm = np.empty_like(v)
        vm[inv] = v
        return vm, inv
    o = np.lexsort((v[:, 2], v[:, 1], v[:, 0], inv))
    return v[o[np.r_[True, inv[o][1:] != inv[o][:-1]]]], inv


def _canonical_order(fm: np.ndarray, keep: np.ndarray, nv: int) -> np.ndarray:
    """``keep`` (indices of valid faces of ``fm``) sorted by each face's
    sorted vertex numbers, then by its vertices as stored, and a face
    repeated on the same three vertices (a double-sided sheet drawn twice,
    back to back) kept once, the first in that order: its twin would make
    every edge of the sheet one of four faces, the winding inconsistent and
    the sheet all creases (real/chair_model.obj came out as 46 chips). The
    dropped twin takes the label of the kept one (core._finish). One int64
    key when it fits (a 6-key lexsort costs 20 ms on 30k faces), the lexsort
    where the key ties or overflows."""
    f = np.take(fm, keep, axis=0)
    lo, hi = np.minimum(f[:, 0], f[:, 1]), np.maximum(f[:, 0], f[:, 1])
    t = np.maximum(lo, f[:, 2])  # the row sorted (np.sort(axis=1) is 4x slower)
    s0, s1, s2 = np.minimum(lo, f[:, 2]), np.minimum(hi, t), np.maximum(hi, t)
    if nv < 2_000_000:
        key = (s0 * nv + s1) * nv + s2
        bits = max(len(f) - 1, 1).bit_length()
        if len(f) and int(key.max()).bit_length() + bits <= 62:
            # key and position in one int64: a plain sort, 3x faster than
            # the stable argsort, and the same order
            o = np.sort(key << bits | np.arange(len(f))) & ((1 << bits) - 1)
        else:
            o = np.argsort(key, kind="stable")
        ks = key[o]
        if not (ks[1:] == ks[:-1]).any():
            return keep[o]
    o = np.lexsort((f[:, 2], f[:, 1], f[:, 0], s2, s1, s0))
    so = np.stack([s0, s1, s2], axis=1)[o]
    repeat = np.r_[False, (so[1:] == so[:-1]).all(axis=1)]
    return keep[o[~repeat]]


def group_sums(group: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) sums of the rows of ``values`` (k, 3) by ``group`` (k,), per column."""
    return np.stack([np.bincount(group, weights=values[:, i], minlength=n) for i in range(3)], 1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross is 3x slower here)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def row_sq(x: np.ndarray) -> np.ndarray:
    """(n,) squared length of each row of ``x`` (n, 3): the same sums as
    ``np.linalg.norm(x, axis=1)`` makes (x0^2 + x1^2, then + x2^2)."""
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    return x0 * x0 + x1 * x1 + x2 * x2


def row_norm(x: np.ndarray) -> np.ndarray:
    """(n,) Euclidean length of each row of ``x`` (n, 3), equal to
    ``np.linalg.norm(x, axis=1)`` and 4x faster."""
    return np.sqrt(row_sq(x))


def _dual(faces: np.ndarray, vertices: np.ndarray):
    """Dual edges between faces sharing a mesh edge: (fa (e,), fb (e,),
    agree (e,) bool: the two faces wind the same way, elen (e,))."""
    nv = len(vertices)
    u, w = faces.ravel(), np.take(faces, [1, 2, 0], axis=1).ravel()  # edge 3f+i: i to i+1
    key = np.minimum(u, w) * nv + np.maximum(u, w)
    order = np.argsort(key)
    ks = key[order]
    same = ks[1:] == ks[:-1]
    h1, h2 = order[:-1][same], order[1:][same]
    fa, fb = h1 // 3, h2 // 3
    sel = fa != fb
    if not sel.all():
        h1, h2, fa, fb = h1[sel], h2[sel], fa[sel], fb[sel]
    # two faces agree on their winding when they run their shared edge in
    # opposite directions
    fwd = u < w
    agree = fwd[h1] != fwd[h2]
    # (u - w or w - u: the same squares)
    elen = row_norm(np.take(vertices, u[h1], axis=0) - np.take(vertices, w[h1], axis=0))
    return fa, fb, agree, elen


def _odd_winding(k, fa, fb, agree, piece) -> np.ndarray:
    """(k,) bool: faces to flip so the winding is consistent within each
    piece (files mixing clockwise and counter-clockwise faces): those whose
    path from their piece's root in a BFS tree crosses an odd number of
    disagreeing edges. The parity is summed by pointer doubling."""
    _, roots = np.unique(piece, return_index=True)
    # one virtual node (index k) joined to a root face of every piece
    ra = np.r_[fa, np.full(len(roots), k)]
    rb = np.r_[fb, roots]
    G = coo_matrix((np.ones(len(ra)), (ra, rb)), shape=(k + 1, k + 1)).tocsr()
    _, pred = breadth_first_order(G, k, directed=False, return_predecessors=True)
    pred = pred[:k]
    pred[pred < 0] = k
    # disagreement of each face with its BFS parent
    key = np.minimum(fa, fb) * (k + 1) + np.maximum(fa, fb)
    order = np.argsort(key)
    q = np.minimum(np.arange(k), pred) * (k + 1) + np.maximum(np.arange(k), pred)
    pos = np.clip(np.searchsorted(key[order], q), 0, max(len(key) - 1, 0))
    par = np.zeros(k + 1, bool)
    if len(key):
        hit = key[order][pos] == q
        par[:k] = hit & ~agree[order][pos]
    anc = np.r_[pred, k]
    while (anc[:k] != k).any():
        par = par ^ np.where(anc == k, False, par[anc])
        anc = anc[anc]
    return par[:k]
