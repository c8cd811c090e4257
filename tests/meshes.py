"""Generated test shapes: signed distance functions, meshed by naive surface nets.

``surface_nets`` makes one closed triangle mesh of a union of SDFs (one vertex
per grid cell crossing the surface, one quad per grid edge crossing it), so a
shape's parts are joined the way a modeller's would be, and tells which SDF
each face belongs to: the known part of the face.
"""

from __future__ import annotations

import numpy as np


def sd_sphere(p, c, r):
    return np.linalg.norm(p - np.asarray(c, float), axis=-1) - r


def sd_capsule(p, a, b, r):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1) - r


def sd_torus_xz(p, c, big, small):
    """Torus in the x-z plane (a vertical ring seen from the front)."""
    q = p - np.asarray(c, float)
    ring = np.sqrt(q[..., 0] ** 2 + q[..., 2] ** 2) - big
    return np.sqrt(ring**2 + q[..., 1] ** 2) - small


def surface_nets(sdf_list, lo, hi, step):
    """Closed triangle mesh of the union of the given SDFs (list of callables).

    Returns (vertices, faces, owner) where owner (m,) is the index of the SDF
    nearest to each face's centroid: the known part of the face.
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    n = np.ceil((hi - lo) / step).astype(int) + 1
    axes = [lo[i] + step * np.arange(n[i]) for i in range(3)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1)

    def field(x):
        return np.min([f(x) for f in sdf_list], axis=0)

    F = field(P)
    inside = F < 0
    # cells with mixed corners get a vertex: mean of the edge crossings
    cshape = tuple(n - 1)
    acc = np.zeros(cshape + (3,))
    cnt = np.zeros(cshape)
    corners = [(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
             if sum(x != y for x, y in zip(corners[a], corners[b])) == 1]  # fmt: skip
    sl = lambda c: (slice(c[0], c[0] + n[0] - 1), slice(c[1], c[1] + n[1] - 1),  # noqa: E731
                    slice(c[2], c[2] + n[2] - 1))  # fmt: skip
    for a, b in edges:  # only where the edge crosses (the same sums, in the same order)
        x = inside[sl(corners[a])] != inside[sl(corners[b])]
        fa, fb = F[sl(corners[a])][x], F[sl(corners[b])][x]
        pa, pb = P[sl(corners[a])][x], P[sl(corners[b])][x]
        acc[x] += pa + (fa / (fa - fb))[:, None] * (pb - pa)
        cnt += x
    has = cnt > 0
    vid = -np.ones(cshape, int)
    vid[has] = np.arange(has.sum())
    verts = acc[has] / cnt[has][:, None]
    quads = []
    for ax in range(3):
        o1, o2 = [d for d in range(3) if d != ax]
        s0 = [slice(0, n[d]) for d in range(3)]
        s0[ax] = slice(0, n[ax] - 1)
        s1 = list(s0)
        s1[ax] = slice(1, n[ax])
        x = inside[tuple(s0)] != inside[tuple(s1)]
        idx = np.argwhere(x)
        keep = (
            (idx[:, o1] > 0)
            & (idx[:, o1] < n[o1] - 1)
            & (idx[:, o2] > 0)
            & (idx[:, o2] < n[o2] - 1)
        )
        idx = idx[keep]
        flip = inside[tuple(idx.T)]
        cells = []
        for d1, d2 in ((0, 0), (1, 0), (1, 1), (0, 1)):
            c = idx.copy()
            c[:, o1] -= 1 - d1
            c[:, o2] -= 1 - d2
            cells.append(vid[tuple(c.T)])
        q = np.stack(cells, 1)
        q[flip] = q[flip][:, ::-1]
        quads.append(q if ax != 1 else q[:, ::-1])
    q = np.vstack(quads)
    faces = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    cen = verts[faces].mean(axis=1)
    owner = np.argmin([f(cen) for f in sdf_list], axis=0)
    return verts, faces.astype(np.int64), owner
