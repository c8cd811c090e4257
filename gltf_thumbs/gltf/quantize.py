"""Vertex quantization for KHR_mesh_quantization: the pieces every writer shares.

Public: ``f32``, ``dequantization``, ``quantize``, ``unit_i8``, ``vertex_rows``,
``position_type`` and ``index_type``.

A set of positions is stored as signed integers ``q`` with
``position = translation + scale * q`` (one uniform scale, so normals stay
undistorted under the node transform that dequantizes them): int8 spans the
set's box in 254 steps, int16 in 65534. Normals are int8 normalized. An
interleaved row keeps every attribute offset and the stride a multiple of
4 bytes, as glTF asks of vertex attributes: int8 positions + pad, int8
normal + pad (8 bytes), or int16 positions + 2 pad, int8 normal + pad (12).
See docs/decisions/gltf.md.
"""

from __future__ import annotations

import numpy as np

from .container import BYTE, SHORT, UBYTE, UINT, USHORT

LIMIT = {8: 127, 16: 32767}


def f32(value: float) -> float:
    """Shortest decimal that reads back as the same float32 (accessor min/max, nodes)."""
    return float(str(np.float32(value)))


def dequantization(positions: np.ndarray, bits: int) -> tuple[list[float], float]:
    """(translation (3,), uniform scale) that map ``bits``-bit integers onto ``positions``' box.

    Short decimals for the JSON: the scale rounded up to 3 significant digits,
    the translation to a tenth of it; the range keeps one step of slack for that.
    """
    pos = np.asarray(positions, np.float64)
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    raw = max(float((hi - lo).max()), 1e-30) / (2 * (LIMIT[bits] - 1))
    digits = 2 - int(np.floor(np.log10(raw)))  # 3 significant digits
    scale = float(np.ceil(raw * 10.0**digits) / 10.0**digits)
    scale = float(f"{scale:.3g}")
    center = [float(round(float(v), digits + 1)) for v in (lo + hi) / 2]
    return center, scale


def quantize(positions: np.ndarray, center, scale: float, bits: int) -> np.ndarray:
    """(n, 3) int8 or int16 ``round((positions - center) / scale)``, clipped to the range."""
    pos = np.asarray(positions, np.float64)
    q = np.clip(np.round((pos - np.asarray(center)) / scale), -LIMIT[bits], LIMIT[bits])
    return q.astype(np.int8 if bits == 8 else "<i2")


def unit_i8(normals: np.ndarray) -> np.ndarray:
    """(n, 3) int8 normalized unit vectors (q / 127)."""
    return np.clip(np.round(np.asarray(normals, np.float64) * 127), -127, 127).astype(np.int8)


def vertex_rows(positions_q: np.ndarray, normals_q: np.ndarray) -> tuple[np.ndarray, int, int]:
    """(rows (n, stride) uint8, stride, normal byte offset) of interleaved quantized vertices.

    Position component type: ``BYTE`` for int8 input, ``SHORT`` for int16.
    """
    width = positions_q.dtype.itemsize * 3
    offset = (width + 3) // 4 * 4
    rows = np.zeros((len(positions_q), offset + 4), np.uint8)
    rows[:, :width] = np.ascontiguousarray(positions_q).view(np.uint8).reshape(-1, width)
    rows[:, offset : offset + 3] = normals_q.view(np.uint8)
    return rows, offset + 4, offset


def position_type(positions_q: np.ndarray) -> int:
    return BYTE if positions_q.dtype.itemsize == 1 else SHORT


def index_type(n_vertices: int) -> tuple[int, type]:
    """(componentType, dtype) of indices into ``n_vertices`` vertices: the smallest that fits."""
    if n_vertices < 256:
        return UBYTE, np.uint8
    if n_vertices < 65536:
        return USHORT, np.uint16
    return UINT, np.uint32
