"""Refinement of low-poly models: long edges split before the patches.

A face with an edge longer than a patch spacing joins patches across a
junction (a face spanning a whole leg). ``refine`` splits every edge longer
than ``h`` at its midpoint, round after round, red-green so the mesh stays
conforming; after the decomposition of the refined mesh, ``span_vote`` gives
each input face the part whose sub-faces span most of its length. See
docs/decisions/decompose.md.
"""

from __future__ import annotations

import numpy as np

from .prepare import Geo, row_sq


def longest_edge(g: Geo) -> np.ndarray:
    """(k,) length of each valid face's longest edge."""
    v, f = g.vertices, g.faces
    v0, v1, v2 = (np.take(v, f[:, i], axis=0) for i in range(3))  # (5x faster than v[f[:, i]])
    # squared lengths summed as np.linalg.norm does, one root per face
    return np.sqrt(np.maximum(np.maximum(row_sq(v0 - v1), row_sq(v1 - v2)), row_sq(v2 - v0)))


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
