"""Unit quaternions (x, y, z, w) and rotation matrices.

Public: ``quaternion(m)`` of one rotation matrix (Shepperd's method: from the
largest of the trace and the diagonal, so no division by a small number), and
``rotation_matrix(q)`` of quaternions (..., 4). The descriptor's part frames
(``codec``) and the renderer's instance transforms (EXT_mesh_gpu_instancing
ROTATION) use them.
"""

from __future__ import annotations

import numpy as np


def quaternion(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of the rotation matrix ``m`` (Shepperd's method)."""
    tr = np.trace(m)
    i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2], tr]))
    if i == 3:
        w = np.sqrt(1 + tr) / 2
        q = [(m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w),
             (m[1, 0] - m[0, 1]) / (4 * w), w]  # fmt: skip
    else:
        j, k = (i + 1) % 3, (i + 2) % 3
        v = np.sqrt(max(1 + m[i, i] - m[j, j] - m[k, k], 1e-300)) / 2
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / (4 * v)]
        q[i], q[j], q[k] = v, (m[j, i] + m[i, j]) / (4 * v), (m[k, i] + m[i, k]) / (4 * v)
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrices (..., 3, 3) of the unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)  # fmt: skip


def quantized(q: np.ndarray, qmax: int) -> np.ndarray:
    """(n, 4) integers (over ``qmax``: normalized int8 or int16) for the unit
    quaternions ``q`` (n, 4): per quaternion, of the 16 roundings (each
    component down or up), the one whose ``rotation_matrix`` as decoded, not
    normalized (three.js composes instance matrices so), is nearest the true
    rotation. Plain rounding leaves int8 quaternions up to 1% off unit
    length: a 2% scale and a shear in such a viewer."""
    q = np.asarray(q, np.float64)
    ups = (np.arange(16)[:, None] >> np.arange(4)) & 1  # (16, 4)
    cand = np.clip(np.floor(q * qmax)[:, None, :] + ups, -qmax, qmax)  # (n, 16, 4)
    err = ((rotation_matrix(cand / qmax) - rotation_matrix(q)[:, None]) ** 2).sum(axis=(2, 3))
    return cand[np.arange(len(q)), err.argmin(axis=1)]
