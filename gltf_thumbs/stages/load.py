"""Stage 1, load: any format trimesh reads, as one triangle mesh.

Public entry point: ``load_mesh(path, options) -> Mesh``.

The mesh stays in the source's own frame and units; scenes (glTF, 3MF,
multi-object OBJ) are flattened with their node transforms. Faces keep their
order and count (``process=False``), so a per-face label file (the Princeton
``.seg`` format) lines up; coincident vertices are merged by exact position
only, which joins STL triangle soups without moving or dropping a face. Two
exceptions, each recorded in ``Mesh.notes``: a flat model becomes a slab (its
faces first, then the added ones) and one above ``simplify_above`` faces is
simplified by QEM (``solid.py``). Everything wrong with the input is an
``InputError`` with a one-line reason: cheap, precise checks run before
trimesh (existence, size, extension, magic bytes, glTF structure and resource
URIs: one that is absolute, has a scheme or leaves the file's folder is
refused before anything is read, so a hostile asset cannot read
``/etc/passwd`` or reach the network; ``data:`` URIs are fine), the rest after
it (no faces, non-finite values, indices out of range, no surface, too many
pieces). Decisions and numbers: docs/decisions/load.md.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..errors import InputError
from ..gltf.container import read_gltf, unpack_glb
from ..options import LoadOptions
from ..types import Mesh
from .colors import face_colors
from .gltf_check import check_gltf_structure
from .readers import read_fast
from .solid import simplify, thicken_flat, transfer_colors

# extension -> trimesh file_type; the formats this tool accepts
FORMATS = {
    ".obj": "obj",
    ".off": "off",
    ".ply": "ply",
    ".stl": "stl",
    ".glb": "glb",
    ".gltf": "gltf",
    ".3mf": "3mf",
    ".dae": "dae",
}
_TEXT_FORMATS = {".obj", ".off", ".gltf", ".dae"}


def load_mesh(path: str | os.PathLike, options: LoadOptions = LoadOptions()) -> Mesh:
    """Read ``path`` as one triangle mesh in the source frame.

    Raises InputError for anything that is not a usable 3D model.
    """
    path = Path(path)
    ext = _check_file(path, options)
    if ext in (".gltf", ".glb"):
        check_gltf_resources(path)
        doc, blob = read_gltf(path)
        check_gltf_structure(path, doc, None if blob is None else len(blob))
    vertices, faces, colors = _read(path, ext)
    return validate_mesh(Mesh(vertices, faces, str(path), face_colors=colors), options)


def validate_mesh(mesh: Mesh, options: LoadOptions = LoadOptions()) -> Mesh:
    """Check a mesh read or built elsewhere; returns it with merged vertices,
    thickened where flat and simplified where huge (``Mesh.notes`` says so)."""
    src = mesh.source or "<mesh>"
    v = np.asarray(mesh.vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(mesh.faces).reshape(-1, 3) if np.size(mesh.faces) else np.zeros((0, 3), int)
    if len(f) == 0:
        raise InputError(src, "has no faces (a point cloud or an empty model)")
    if not np.issubdtype(f.dtype, np.integer):
        raise InputError(src, "has non-integer face indices")
    f = f.astype(np.int64, copy=False)
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(
            src, f"has face indices out of range (0..{len(v) - 1}, found {f.min()}..{f.max()})"
        )
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    if not np.isfinite(v[used]).all():
        raise InputError(src, "has NaN or infinite vertex coordinates")
    v, f = _merge_vertices(v, f)
    sv = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
    if sv[0] <= 0:
        raise InputError(src, "is degenerate: all vertices are in one point")
    if sv[1] <= 1e-9 * sv[0]:
        raise InputError(src, "has no surface: all its points lie on one line")
    notes, colors = list(mesh.notes), mesh.face_colors
    if options.simplify_above and len(f) > options.simplify_above:
        v2, f2, note = simplify(v, f, options.simplify_to)
        v2, f2 = _merge_vertices(v2, f2)
        if colors is not None:
            colors = transfer_colors(v, f, colors, v2, f2)
        v, f = v2, f2
        notes.append(note)
    tri = v[f]
    if not np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).any():
        raise InputError(src, "has no surface: every face has zero area")
    v, f, note, origin = thicken_flat(v, f, options.flat_thickness)
    notes += [note] if note else []
    if colors is not None and origin is not None:
        colors = colors[origin]
    n_pieces, sizes = _pieces(f, len(v))
    if n_pieces > options.max_pieces and sizes.max() < 0.5 * len(f):
        raise InputError(
            src,
            f"is {n_pieces} disconnected pieces with none dominant (limit {options.max_pieces}); "
            "not a model that parts can describe",
        )
    return Mesh(v, f, mesh.source, tuple(notes), colors)


def _check_file(path: Path, options: LoadOptions) -> str:
    if not path.exists():
        raise InputError(path, "no such file")
    if not path.is_file():
        raise InputError(path, "is not a file")
    size = path.stat().st_size
    if size == 0:
        raise InputError(path, "is empty")
    if size > options.max_file_bytes:
        raise InputError(path, f"is {size} bytes, more than the limit of {options.max_file_bytes}")
    ext = path.suffix.lower()
    if ext not in FORMATS:
        known = ", ".join(sorted(FORMATS))
        raise InputError(path, f"unknown format '{ext or '(none)'}'; known: {known}")
    with open(path, "rb") as fh:
        head = fh.read(4096)
    problem = _sniff(ext, head, size)
    if problem:
        raise InputError(path, f"is not a {ext[1:].upper()} file: {problem}")
    return ext


def _sniff(ext: str, head: bytes, size: int) -> str | None:
    """Why the first bytes do not fit the extension, or None."""
    if ext in _TEXT_FORMATS and b"\x00" in head:
        return "it holds binary data"
    if ext == ".glb" and head[:4] != b"glTF":
        return "it does not start with the glTF magic bytes"
    if ext == ".ply" and not head.startswith(b"ply"):
        return "it does not start with 'ply'"
    if ext == ".off" and not head.lstrip()[:4].upper().lstrip(b"NC").startswith(b"OFF"):
        return "it does not start with 'OFF'"
    if ext == ".gltf" and not head.lstrip().startswith(b"{"):
        return "it is not JSON"
    if ext == ".3mf" and not head.startswith(b"PK"):
        return "it is not a zip archive"
    if ext == ".stl" and not head.lstrip().lower().startswith(b"solid"):
        if size < 84:
            return "too short for a binary STL"
        (count,) = struct.unpack("<I", head[80:84])
        if 84 + 50 * count != size:
            return f"binary STL header says {count} triangles, which does not match its size"
    return None


def check_gltf_resources(path: Path) -> None:
    """Refuse a glTF whose buffers or images point outside its folder or to a URL."""
    header = _gltf_json(path)
    folder = path.resolve().parent
    for kind in ("buffers", "images"):
        for i, item in enumerate(header.get(kind) or []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if uri is None or uri.startswith("data:"):
                continue
            bad = ""
            if "://" in uri or uri.split("/")[0].endswith(":") or ":" in uri.split("/")[0]:
                bad = "is a URL"
            elif uri.startswith(("/", "\\")):
                bad = "is an absolute path"
            else:
                from urllib.parse import unquote

                target = (folder / unquote(uri)).resolve()
                if folder not in target.parents:
                    bad = "points outside the file's folder"
            if bad:
                raise InputError(
                    path, f"{kind}[{i}] uri '{uri[:80]}' {bad}; refused, nothing was read"
                )


def _gltf_json(path: Path) -> dict:
    data = path.read_bytes()
    try:
        if data[:4] == b"glTF":
            return unpack_glb(data)[0]
        return json.loads(data)
    except (ValueError, struct.error, UnicodeDecodeError) as exc:
        raise InputError(path, f"is not valid glTF: {exc}") from None


def _read(path: Path, ext: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices, faces, per-face linear colours or None) of the file."""
    fast = read_fast(path, ext)
    if fast is not None:
        return (*fast, None)
    import trimesh

    try:
        loaded = trimesh.load(str(path), file_type=FORMATS[ext], process=False, force=None)
    except Exception as exc:  # trimesh raises many types for malformed files
        raise InputError(path, f"could not be read as {ext[1:].upper()}: {_reason(exc)}") from None
    if isinstance(loaded, trimesh.Trimesh):
        meshes = [loaded]
    elif isinstance(loaded, trimesh.Scene):
        meshes = []
        for name in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[name]
            geom = loaded.geometry[geom_name]
            if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
                m = geom.copy()
                m.apply_transform(transform)
                meshes.append(m)
        if not meshes:
            raise InputError(path, "has no faces (a point cloud, lines or an empty scene)")
    else:
        raise InputError(path, f"has no faces (trimesh read it as {type(loaded).__name__})")
    v_list, f_list, offset = [], [], 0
    for m in meshes:
        v_list.append(np.asarray(m.vertices))
        f_list.append(np.asarray(m.faces) + offset)
        offset += len(m.vertices)
    return np.concatenate(v_list), np.concatenate(f_list), _colors(meshes, ext)


def _colors(meshes: list, ext: str) -> np.ndarray | None:
    """Per-face linear colours of the meshes in order; a mesh without its own
    is white (a viewer's default material); None when none has any."""
    per_mesh = []
    for m in meshes:
        try:
            per_mesh.append(face_colors(m, gltf=ext in (".gltf", ".glb")))
        except Exception:  # a broken material or image costs its colour, not the model
            per_mesh.append(None)
    if all(c is None for c in per_mesh):
        return None
    white = [np.ones((len(m.faces), 3), np.float32) for m in meshes]
    return np.concatenate([c if c is not None else w for c, w in zip(per_mesh, white)])


def _reason(exc: Exception) -> str:
    """A reader's exception in the user's terms, never its bare text."""
    if isinstance(exc, ImportError):
        return f"reading it needs the Python package '{exc.name}' (make setup installs it)"
    if isinstance(exc, FileNotFoundError) and exc.filename:
        return f"a file it refers to is missing: '{Path(exc.filename).name}'"
    if isinstance(exc, UnicodeDecodeError):
        return "it is not text in any encoding the reader knows"
    if isinstance(exc, MemoryError):
        return "it needs more memory than this machine has"
    return "its data is malformed (the reader could not parse it)"


def _merge_vertices(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices at exactly the same position; faces keep order and count.

    Unused vertices are dropped; the kept ones stay in first-use order.
    Rows are grouped by a 64-bit hash of their bytes, sorted once (5x faster
    than ``np.unique`` over the raw rows), and the groups are checked to hold
    equal rows; a hash collision falls back to the exact byte comparison.
    """
    vc = np.ascontiguousarray(v + 0.0)  # + 0.0 turns -0.0 into 0.0
    bits = vc.view(np.uint64).reshape(-1, 3)
    mix = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], np.uint64)
    key = (bits[:, 0] * mix[0]) ^ (bits[:, 1] * mix[1]) ^ (bits[:, 2] * mix[2])
    order = np.argsort(key, kind="stable")  # equal keys: the lowest index first
    sorted_key = key[order]
    new = np.ones(len(key), bool)
    new[1:] = sorted_key[1:] != sorted_key[:-1]
    first = np.empty(len(key), np.int64)
    first[order] = order[new][np.cumsum(new) - 1]  # each row -> its group's first row
    if not (bits[first] == bits).all():
        first = _first_equal_row(vc)
    faces = first[f]
    used = np.zeros(len(vc), bool)
    used[faces.ravel()] = True
    keep = np.flatnonzero(used)  # representatives, in index (= first-use) order
    rank = np.empty(len(vc), np.int64)
    rank[keep] = np.arange(len(keep))
    return vc[keep], rank[faces]


def _first_equal_row(vc: np.ndarray) -> np.ndarray:
    """(n,) int64: the lowest index of a row with the same bytes as each row."""
    key = vc.view(np.dtype((np.void, vc.dtype.itemsize * 3))).ravel()
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return first[inverse.reshape(-1)]


def _pieces(f: np.ndarray, n_vertices: int) -> tuple[int, np.ndarray]:
    """Connected pieces (by shared vertices) and faces per piece."""
    rows = np.repeat(np.arange(len(f)), 3)
    graph = sp.coo_matrix((np.ones(rows.size), (rows, f.ravel())), shape=(len(f), n_vertices))
    adj = sp.bmat([[None, graph], [graph.T, None]]).tocsr()
    n, labels = connected_components(adj, directed=False)
    face_labels = labels[: len(f)]
    sizes = np.bincount(face_labels)
    sizes = sizes[sizes > 0]
    return len(sizes), sizes
