"""Fast readers for the big-mesh formats: OFF (ASCII) and binary PLY.

Public: ``read_fast(path, ext) -> (vertices, faces) | None``.

Scans arrive as OFF or binary PLY with millions of triangles, where
trimesh's readers spend seconds in Python (a 3.3 M-face binary PLY: 1.8 s).
These read the common layout straight into NumPy: OFF through one C-level
number parse (``np.fromstring(sep=" ")``) and binary PLY through a
structured dtype over the file's bytes. Anything unusual (comments,
polygons that are not triangles, a face element with extra properties,
ASCII PLY, a header we do not know) returns None, and trimesh reads it.
Measured table: docs/decisions/load.md.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip


def read_fast(path: Path, ext: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (n, 3) float64, faces (m, 3) int64), or None: use trimesh."""
    if ext == ".off":
        return _read_off(path.read_bytes())
    if ext == ".ply":
        return _read_binary_ply(path.read_bytes())
    return None


def _read_off(data: bytes) -> tuple[np.ndarray, np.ndarray] | None:
    """The common OFF file: 'OFF', counts, a vertex a line, triangles a line.

    Works on offsets into ``data`` (a 13 M-face file is 600 MB: no copy of
    the whole, one of each section while it is parsed)."""
    top_bytes = data[:4096]
    k = len(top_bytes) - len(top_bytes.lstrip()) + 3  # just past "OFF"
    if b"#" in top_bytes or top_bytes[k - 3 : k].upper() != b"OFF":
        return None
    if top_bytes[k : k + 1] not in (b" ", b"\t", b"\r", b"\n"):
        return None  # COFF, NOFF, OFF with a digit glued on
    counts = top_bytes[k:].split(None, 3)[:3]
    if len(counts) < 3 or not all(c.isdigit() for c in counts) or b"#" in data:
        return None
    nv, nf = int(counts[0]), int(counts[1])
    lines = np.flatnonzero(np.frombuffer(data, np.uint8, offset=k) == 10) + k
    if nv <= 0 or nf <= 0 or len(lines) < 2:
        return None
    # counts on the first line (after OFF) or the second: vertices start after them
    top = 0 if len(data[k : lines[0]].split()) >= 3 else 1
    if len(lines) < top + nv + nf or len(lines) > top + nv + nf + 3:
        return None  # not one vertex and one face a line: trimesh reads it
    v_start, v_end = lines[top] + 1, lines[top + nv] + 1
    del lines
    with warnings.catch_warnings():  # a bad token ends the parse early: counts then differ
        warnings.simplefilter("ignore")
        vertices = np.fromstring(data[v_start:v_end], dtype=np.float64, sep=" ")
        faces = np.fromstring(data[v_end:], dtype=np.int64, sep=" ")
    if vertices.size != 3 * nv or faces.size != 4 * nf:
        return None
    faces = faces.reshape(nf, 4)
    if not (faces[:, 0] == 3).all():
        return None
    return vertices.reshape(nv, 3), faces[:, 1:].copy()


def _read_binary_ply(data: bytes) -> tuple[np.ndarray, np.ndarray] | None:
    """Binary PLY with x, y, z vertices and a face element of triangles only."""
    end = data.find(b"end_header", 0, 1 << 16)
    if end < 0:
        return None
    start = data.find(b"\n", end) + 1
    lines = data[:end].decode("ascii", "replace").splitlines()
    if len(lines) < 2 or lines[0].strip() != "ply":
        return None
    fmt = lines[1].split()
    if len(fmt) < 2 or fmt[1] not in ("binary_little_endian", "binary_big_endian"):
        return None
    endian = "<" if fmt[1] == "binary_little_endian" else ">"
    elements = _ply_elements(lines[2:])
    if elements is None or [e[0] for e in elements[:2]] != ["vertex", "face"]:
        return None
    (_, nv, vprops), (_, nf, fprops) = elements[:2]
    if any(p[0] == "list" for p in vprops) or len(fprops) != 1 or fprops[0][0] != "list":
        return None
    vdtype = np.dtype([(name, endian + t) for _, name, t in vprops])
    if not {"x", "y", "z"} <= set(vdtype.names) or {"red", "green", "blue"} & set(vdtype.names):
        return None  # no position, or vertex colours: trimesh reads those
    _, count_t, index_t = fprops[0][1:]
    fdtype = np.dtype([("n", endian + count_t), ("i", endian + index_t, (3,))])
    need = start + nv * vdtype.itemsize + nf * fdtype.itemsize
    if nf <= 0 or need > len(data):
        return None
    vert = np.frombuffer(data, vdtype, nv, start)
    face = np.frombuffer(data, fdtype, nf, start + nv * vdtype.itemsize)
    if not (face["n"] == 3).all():
        return None  # polygons, or a list whose length differs per face
    vertices = np.column_stack([vert["x"], vert["y"], vert["z"]]).astype(np.float64)
    return vertices, face["i"].astype(np.int64)


def _ply_elements(lines: list[str]) -> list[tuple[str, int, list[tuple]]] | None:
    """[(name, count, [(kind, name, type) or ("list", name, count_t, index_t)])]."""
    elements: list[tuple[str, int, list[tuple]]] = []
    for line in lines:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements and len(words) == 3:
            if words[1] not in _PLY_TYPES:
                return None
            elements[-1][2].append(("scalar", words[2], _PLY_TYPES[words[1]]))
        elif words[0] == "property" and elements and len(words) == 5 and words[1] == "list":
            if words[2] not in _PLY_TYPES or words[3] not in _PLY_TYPES:
                return None
            elements[-1][2].append(("list", words[4], _PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
        else:
            return None
    return elements
