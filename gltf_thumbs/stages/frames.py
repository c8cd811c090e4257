"""Part frames for describe: principal axes and the faces' tube axis.

Public: ``pca_frame(points)`` (the samples' principal axes, sign-fixed,
right-handed), ``tube_frame(points, center, normals, areas)`` (the axis the
faces' normals are square to, a candidate slicing axis of
``describe.best_axis``) and ``unit_normals`` (the faces' unit normals, for it
and ``man_made.flat_frame``). Measurements: docs/decisions/describe.md.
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


def unit_normals(cross: np.ndarray, areas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals (k, 3), areas (k,)) of the faces with an area, from their
    edge cross products ``cross`` (m, 3) and ``areas`` (m,)."""
    length = np.linalg.norm(cross, axis=1)
    ok = length > 0
    return cross[ok] / length[ok, None], areas[ok]


def tube_frame(points, center, normals, areas) -> np.ndarray | None:
    """The frame of a tube's axis: the direction the faces' unit ``normals``
    (k, 3) are most nearly square to (the least eigenvector of their
    covariance weighted by ``areas``: a cylinder's axis, and a surface of
    revolution's where its sides slope less than 35 degrees off the axis),
    then the principal axes of the cross-section. (3, 3) columns,
    right-handed; None for fewer than 3 faces."""
    if len(normals) < 3:
        return None
    axis = np.linalg.eigh((normals * areas[:, None]).T @ normals)[1][:, 0]
    axis = axis * np.sign(axis[np.argmax(np.abs(axis))])
    d = points - center
    d = d - np.outer(d @ axis, axis)
    b = np.linalg.eigh(d.T @ d)[1][:, 2]
    b = b - (b @ axis) * axis
    b = b / max(np.linalg.norm(b), 1e-300)
    b = b * np.sign(b[np.argmax(np.abs(b))])
    return np.stack([axis, b, np.cross(axis, b)], 1)
