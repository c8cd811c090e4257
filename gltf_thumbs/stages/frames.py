"""Part frames for describe: principal axes and the faces' tube axis.

Public: ``pca_frame(points)`` (the samples' principal axes, sign-fixed,
right-handed) and ``tube_frame(points, center, triangles, areas)`` (the axis
the faces' normals are square to, a candidate slicing axis of
``describe.best_axis``). Measurements: docs/decisions/describe.md.
"""

from __future__ import annotations

import numpy as np


def pca_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal axes of ``points`` (s, 3): (rotation (3, 3) columns = axes, centre (3,))."""
    center = points.mean(axis=0)
    d = points - center
    values, vectors = np.linalg.eigh(d.T @ d / max(len(d), 1))
    axes = vectors[:, np.argsort(values)[::-1]]
    for i in range(2):
        a = axes[:, i]
        skew = np.mean((d @ a) ** 3)
        scale = np.mean(np.abs(d @ a)) ** 3 + 1e-300
        if abs(skew) > 1e-6 * scale:
            sign = np.sign(skew)
        else:
            sign = np.sign(a[np.argmax(np.abs(a))])
        axes[:, i] = a * sign
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    return axes, center


def tube_frame(points, center, triangles, areas) -> np.ndarray | None:
    """The frame of a tube's axis: the direction the faces' normals are most
    nearly square to (the least eigenvector of their area-weighted
    covariance: a cylinder's axis, and a surface of revolution's where its
    sides slope less than 35 degrees off the axis), then the principal axes
    of the cross-section. (3, 3) columns, right-handed; None without faces."""
    nrm = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.linalg.norm(nrm, axis=1)
    ok = length > 0
    if ok.sum() < 3:
        return None
    nrm, w = nrm[ok] / length[ok, None], areas[ok]
    axis = np.linalg.eigh((nrm * w[:, None]).T @ nrm)[1][:, 0]
    axis = axis * np.sign(axis[np.argmax(np.abs(axis))])
    d = points - center
    d = d - np.outer(d @ axis, axis)
    b = np.linalg.eigh(d.T @ d)[1][:, 2]
    b = b - (b @ axis) * axis
    b = b / max(np.linalg.norm(b), 1e-300)
    b = b * np.sign(b[np.argmax(np.abs(b))])
    return np.stack([axis, b, np.cross(axis, b)], 1)
