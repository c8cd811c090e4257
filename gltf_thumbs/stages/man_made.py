"""Man-made parts for describe: face-aligned frames and superellipse cross-sections.

Public: ``flat_frame(normals, areas, vertices, options)`` and
``fit_exponents(points, lo, hi, centers, radii)``, called by describe.py.

A part made mostly of flat faces square to each other (a box, a bracket, a
machined block) gets the axes of its minimum-volume oriented box (trimesh
``oriented_bounds``) instead of principal axes, which spin freely when they
tie (a cube's three do). Its slices keep their box radii, and each slice the
exponent n of the superellipse ``|y/a|^n + |z/b|^n = 1`` that fits the
slice's outline best (2 = an ellipse; 40 all but a rectangle), from the
farthest point of each of 8 directions per quadrant. Curved parts fail the
first, cheap test (no tenth of the area shares a face direction) and stay
ellipse stacks, byte for byte as before.

Measurements: docs/decisions/describe.md ("Man-made parts").
"""

from __future__ import annotations

import numpy as np

from ..options import DescribeOptions


def flat_frame(
    normals: np.ndarray, areas: np.ndarray, vertices: np.ndarray, options: DescribeOptions
) -> np.ndarray | None:
    """Face-aligned axes (3, 3), columns, of a man-made part; None for any other part.
    ``normals`` (k, 3): its faces' unit normals, ``areas`` (k,) theirs (``frames.unit_normals``).

    A part qualifies when at least ``options.flat_share`` of its area lies on
    faces within ``options.flat_deg`` of the three axes of its minimum-volume
    oriented box (trimesh ``oriented_bounds``), or, where the box fails that
    (a fin or a chamfer tilts it: its least volume need not lie along the
    faces), of the frame of its faces: the mean normal of the largest group
    of faces sharing a direction, then of the largest group square to it.
    Its axes are then that frame's, by decreasing extent, each axis' largest
    component positive, right-handed. A cheap test first: unless a tenth of
    the area shares one face direction the part is curved and no frame is
    computed.
    """
    if options.flat_share > 1 or len(vertices) < 4:
        return None
    nrm, w = normals, areas
    if not len(w) or w.sum() <= 0:
        return None
    canon = nrm * np.sign(nrm[np.arange(len(nrm)), np.abs(nrm).argmax(axis=1)])[:, None]
    q = np.round(canon * 50).astype(np.int64) + 50  # 0..100 per component
    group = np.unique((q[:, 0] * 101 + q[:, 1]) * 101 + q[:, 2], return_inverse=True)[1].ravel()
    gw = np.bincount(group, weights=w)
    if gw.max() < 0.1 * w.sum():
        return None
    cos = np.cos(np.radians(options.flat_deg))
    for frame in (_box_axes, lambda v: _face_axes(v, canon, w, group, gw, cos)):
        found = frame(vertices)
        if found is None:
            continue
        axes, extents = found
        if w[np.abs(nrm @ axes.T).max(axis=1) >= cos].sum() >= options.flat_share * w.sum():
            axes = axes[np.argsort(-np.asarray(extents), kind="stable")]
            for i in range(2):
                axes[i] *= np.sign(axes[i][np.argmax(np.abs(axes[i]))])
            return np.stack([axes[0], axes[1], np.cross(axes[0], axes[1])], 1)
    return None


def _box_axes(vertices: np.ndarray):
    """(axes (3, 3) rows, extents (3,)) of the minimum-volume oriented box, or None."""
    from trimesh.bounds import oriented_bounds

    try:
        to_box, extents = oriented_bounds(vertices)
    except Exception:  # a degenerate hull (flat or collinear points): no box
        return None
    return np.asarray(to_box)[:3, :3], extents


def _face_axes(vertices, canon, w, group, gw, cos):
    """(axes (3, 3) rows, extents (3,)) of the faces' frame: the mean normal of
    the largest face group, the mean normal of the largest group square to it
    (within the angle of ``cos``) made orthogonal, and their cross product;
    None without a square group."""
    mean = np.stack([np.bincount(group, weights=w * canon[:, c]) for c in range(3)], 1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1), 1e-300)[:, None]
    order = np.argsort(-gw, kind="stable")
    a = mean[order[0]]
    square = np.abs(mean[order] @ a) <= np.sqrt(1 - cos * cos)
    if not square.any():
        return None
    b = mean[order[np.argmax(square)]]
    b = b - (b @ a) * a
    b /= np.linalg.norm(b)
    axes = np.stack([a, b, np.cross(a, b)])
    return axes, np.ptp(vertices @ axes.T, axis=0)


# superellipse exponents a slice may take: 2 is the ellipse, 40 all but a rectangle
EXPONENTS = (2.0, 2.5, 3.0, 4.0, 6.0, 8.0, 12.0, 20.0, 40.0)


def fit_exponents(
    points: np.ndarray, lo: float, hi: float, centers: np.ndarray, radii: np.ndarray, bins: int = 8
) -> np.ndarray | None:
    """Per slice the exponent n of EXPONENTS whose superellipse fits the outline best.

    ``points`` (s, 3), PCA frame (samples and vertices). In each of ``bins``
    directions of a quadrant (|y|, |z| about the slice's centre, over its
    radii) the farthest point is the outline; n minimises the mean of
    ``|(|u|^n + |v|^n)^(1/n) - 1|`` over them (ties: the smaller n). Slices
    with outline points in fewer than half the directions stay ellipses.
    Returns (k,) float64, or None when every slice is an ellipse.
    """
    n = len(radii)
    k = np.clip(((points[:, 0] - lo) / max(hi - lo, 1e-300) * n).astype(int), 0, n - 1)
    uv = np.abs(points[:, 1:] - centers[k]) / np.maximum(radii[k], 1e-300)
    rho = np.hypot(uv[:, 0], uv[:, 1])
    b = np.minimum((np.arctan2(uv[:, 1], uv[:, 0]) / (np.pi / 2) * bins).astype(int), bins - 1)
    key = k * bins + b
    top = np.full(n * bins, -np.inf)
    np.maximum.at(top, key, rho)
    on = rho >= top[key]
    ks, u, v = k[on], uv[on, 0], uv[on, 1]
    res = np.stack([np.bincount(ks, np.abs((u**e + v**e) ** (1 / e) - 1), n) for e in EXPONENTS])
    directions = np.bincount(k * bins + b, minlength=n * bins).reshape(n, bins) > 0
    score = (
        res / np.maximum(np.bincount(ks, minlength=n), 1)
        + 1e-3 * np.arange(len(EXPONENTS))[:, None]
    )
    out = np.asarray(EXPONENTS)[np.argmin(score, axis=0)]
    out[directions.sum(axis=1) < bins // 2] = 2.0
    return None if (out == 2.0).all() else out
