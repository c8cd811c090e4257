"""Read what the renderer draws: every LOD scene of a glb, or a source model.

A glb's JSON and BIN chunks are parsed and its accessors decoded here, not
through trimesh: ``trimesh.load(..., force='scene')`` of a glb places only the
default scene's nodes in its scene graph (its geometry dict holds every mesh,
but without the other scenes' nodes; checked with trimesh 5.2, see
tests/test_render.py), and the converter writes one scene per LOD. Reading the accessors ourselves keeps the
render a test of what is in the file: node transforms (matrix or TRS) are
applied, each triangle primitive (list, strip or fan) becomes one ``RenderPart`` with its
material's ``baseColorFactor`` (textures are ignored: thumbnails have none).

Source models (OBJ, OFF, PLY, STL, ...) are loaded with trimesh as one mesh
(every piece concatenated) and drawn in one neutral clay colour; a closed
mesh wound inward (negative volume) is turned outward first.

Framing bounds come from the glTF root ``extras.gltf_thumbs.bounds`` (the
source model's bounding box) when present, so every LOD and the source get the
same camera; otherwise from the geometry of all scenes together.
"""

from __future__ import annotations

import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

EXTRAS_KEY = "gltf_thumbs"
SOURCE_COLOR = (0.72, 0.70, 0.66, 1.0)  # clay, linear RGBA

_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
              5125: np.uint32, 5126: np.float32}  # fmt: skip
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


@dataclass(frozen=True)
class RenderPart:
    """One drawable triangle set, in the model (source) frame.

    positions : (n, 3) float32
    normals   : (n, 3) float32 unit length (or None: shaded flat per face)
    faces     : (m, 3) uint32
    color     : (4,) float32 linear RGBA
    """

    name: str
    positions: np.ndarray
    normals: np.ndarray | None
    faces: np.ndarray
    color: np.ndarray


@dataclass(frozen=True)
class RenderLod:
    """The parts of one LOD scene (or of a source model, ``name='source'``)."""

    name: str
    budget: int | None
    parts: tuple[RenderPart, ...]

    @property
    def bounds(self) -> np.ndarray:
        pts = np.concatenate([p.positions for p in self.parts])
        return np.stack([pts.min(axis=0), pts.max(axis=0)]).astype(np.float64)


@dataclass(frozen=True)
class RenderModel:
    """Everything one file can show.

    lods    : finest first (largest budget first; file order otherwise)
    default : name of the glTF default scene (the finest LOD for our glbs)
    bounds  : (2, 3) float64 framing box, source frame
    """

    path: str
    lods: tuple[RenderLod, ...]
    default: str
    bounds: np.ndarray

    def lod(self, which: int | str | None = None) -> RenderLod:
        """Select a LOD by budget (7), name ('lod7') or None (the default scene)."""
        if which is None:
            which = self.default
        for lod in self.lods:
            if lod.name == which or (lod.budget is not None and lod.budget == which):
                return lod
        if isinstance(which, str) and which.isdigit():
            return self.lod(int(which))
        have = ", ".join(lod.name for lod in self.lods)
        raise InputError(self.path, f"no LOD {which!r} in this file (it has: {have})")


def load_model(path: str | Path) -> RenderModel:
    """Load a glb/gltf (every scene) or a source mesh (one LOD named 'source')."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file not found")
    if path.suffix.lower() in (".glb", ".gltf"):
        return _load_gltf(path)
    return _load_source(path)


def _load_source(path: Path) -> RenderModel:
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InputError(path, f"cannot read as a mesh: {exc}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(path, "no triangles in this file")
    if mesh.is_watertight and mesh.volume < 0:  # faces wound inward (horse.ply): the
        mesh.invert()  # normals would point inside and the model render dark
    part = RenderPart(
        name="source",
        positions=np.asarray(mesh.vertices, np.float32),
        normals=np.asarray(mesh.vertex_normals, np.float32),
        faces=np.asarray(mesh.faces, np.uint32),
        color=np.asarray(SOURCE_COLOR, np.float32),
    )
    lod = RenderLod("source", None, (part,))
    return RenderModel(str(path), (lod,), "source", lod.bounds)


def _read_gltf_json(path: Path) -> tuple[dict, bytes | None]:
    """The glTF JSON (dict) and the GLB binary chunk (None for .gltf).

    Parsed here rather than with pygltflib: its dataclass decoding took 0.36 s
    for a 3-LOD glb, more than the 12 frames of a turntable take to draw.
    """
    data = path.read_bytes()
    if data[:4] != b"glTF":
        if path.suffix.lower() == ".glb":
            raise InputError(path, "not a GLB file (no 'glTF' magic)")
        return json.loads(data.decode("utf-8")), None
    if len(data) < 20:
        raise InputError(path, "truncated GLB header")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise InputError(path, f"GLB version {version}, only 2 is supported")
    pos, doc, blob = 12, None, None
    while pos + 8 <= min(length, len(data)):
        size, kind = struct.unpack_from("<II", data, pos)
        chunk = data[pos + 8 : pos + 8 + size]
        if len(chunk) < size:
            raise InputError(path, "truncated GLB chunk")
        if kind == 0x4E4F534A:  # JSON
            doc = json.loads(chunk.decode("utf-8"))
        elif kind == 0x004E4942 and blob is None:  # BIN
            blob = bytes(chunk)
        pos += 8 + size + (-size % 4)
    if doc is None:
        raise InputError(path, "GLB without a JSON chunk")
    return doc, blob


def _load_gltf(path: Path) -> RenderModel:
    try:
        gltf, blob = _read_gltf_json(path)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"cannot read as glTF: {exc}") from None
    scenes = gltf.get("scenes") or []
    if not scenes:
        raise InputError(path, "the file holds no scene")
    reader = _Accessors(gltf, blob, path)
    lods = []
    for i, scene in enumerate(scenes):
        extras = scene.get("extras") if isinstance(scene.get("extras"), dict) else {}
        desc = extras.get(EXTRAS_KEY) if isinstance(extras.get(EXTRAS_KEY), dict) else {}
        name = scene.get("name") or f"scene{i}"
        budget = desc.get("budget")
        if budget is None and (m := re.fullmatch(r"lod(\d+)", name)):
            budget = int(m.group(1))
        parts: list[RenderPart] = []
        for node_index in scene.get("nodes") or []:
            _collect(gltf, reader, node_index, np.eye(4), parts)
        if parts:
            lods.append(RenderLod(name, None if budget is None else int(budget), tuple(parts)))
    if not lods:
        raise InputError(path, "no triangle primitives in any scene")
    default_i = gltf.get("scene", 0)
    default = lods[0].name
    if isinstance(default_i, int) and 0 <= default_i < len(scenes):
        default = scenes[default_i].get("name") or f"scene{default_i}"
    if default not in [lod.name for lod in lods]:
        default = lods[0].name
    if all(lod.budget is not None for lod in lods):
        lods.sort(key=lambda lod: -lod.budget)
    return RenderModel(str(path), tuple(lods), default, _bounds(gltf, lods, path))


def _bounds(gltf: dict, lods: list[RenderLod], path: Path) -> np.ndarray:
    extras = gltf.get("extras") if isinstance(gltf.get("extras"), dict) else {}
    desc = extras.get(EXTRAS_KEY)
    if isinstance(desc, dict) and "bounds" in desc:
        try:
            b = np.asarray(desc["bounds"], np.float64)
        except (TypeError, ValueError):
            b = np.zeros(0)
        if b.shape == (2, 3) and np.all(np.isfinite(b)) and np.all(b[1] >= b[0]):
            return b
        raise InputError(
            path, f"extras.{EXTRAS_KEY}.bounds is not [[minx,miny,minz],[maxx,maxy,maxz]]"
        )
    all_b = np.stack([lod.bounds for lod in lods])
    return np.stack([all_b[:, 0].min(axis=0), all_b[:, 1].max(axis=0)])


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node and len(node["matrix"]) == 16:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    if "scale" in node:
        m = np.diag([*node["scale"], 1.0]) @ m
    if "rotation" in node:
        x, y, z, w = node["rotation"]
        r = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        rm = np.eye(4)
        rm[:3, :3] = r
        m = rm @ m
    if "translation" in node:
        t = np.eye(4)
        t[:3, 3] = node["translation"]
        m = t @ m
    return m


def _collect(gltf: dict, reader: _Accessors, index: int, parent: np.ndarray, out: list, depth=0):
    if depth > 64:
        raise InputError(reader.path, "node hierarchy deeper than 64 (a cycle?)")
    try:
        node = gltf["nodes"][index]
    except (KeyError, IndexError, TypeError):
        raise InputError(reader.path, f"scene refers to a missing node {index}") from None
    world = parent @ _node_matrix(node)
    if node.get("mesh") is not None:
        mesh = gltf["meshes"][node["mesh"]]
        prims = mesh.get("primitives") or []
        for k, prim in enumerate(prims):
            if prim.get("mode", 4) not in (4, 5, 6) or "POSITION" not in prim.get("attributes", {}):
                continue  # lines and points are not drawn
            name = node.get("name") or mesh.get("name") or f"node{index}"
            out.append(_part(gltf, reader, name if len(prims) == 1 else f"{name}#{k}", prim, world))
    for child in node.get("children") or []:
        _collect(gltf, reader, child, world, out, depth + 1)


def _part(gltf: dict, reader: _Accessors, name: str, prim: dict, world: np.ndarray) -> RenderPart:
    attrs = prim["attributes"]
    pos = reader.read(attrs["POSITION"]).astype(np.float64)
    pos = pos @ world[:3, :3].T + world[:3, 3]
    normals = None
    if "NORMAL" in attrs:
        nrm = reader.read(attrs["NORMAL"]).astype(np.float64)
        nrm = nrm @ np.linalg.inv(world[:3, :3])  # inverse transpose, row vectors
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        normals = nrm.astype(np.float32)
    if prim.get("indices") is not None:
        idx = reader.read(prim["indices"]).astype(np.uint32).reshape(-1)
    else:
        idx = np.arange(len(pos), dtype=np.uint32)
    faces = _triangles(idx, prim.get("mode", 4))
    if len(faces) and faces.max() >= len(pos):
        raise InputError(reader.path, f"{name}: index out of range")
    if len(faces) and len(pos) > 2 * len(faces) + 3:
        # the primitive draws a few of many shared vertices (our files: one
        # vertex accessor for every part of every LOD): keep only those
        used, faces = np.unique(faces, return_inverse=True)
        faces = faces.reshape(-1, 3).astype(np.uint32)
        pos = pos[used]
        normals = normals[used] if normals is not None else None
    if np.linalg.det(world[:3, :3]) < 0:
        faces = faces[:, ::-1].copy()
    color = np.ones(4, np.float32)
    if prim.get("material") is not None:
        pbr = gltf["materials"][prim["material"]].get("pbrMetallicRoughness") or {}
        if "baseColorFactor" in pbr:
            color = np.asarray(pbr["baseColorFactor"], np.float32)
    return RenderPart(name, pos.astype(np.float32), normals, faces, color)


def _triangles(idx: np.ndarray, mode: int) -> np.ndarray:
    """(m, 3) uint32 triangles of a TRIANGLES (4), TRIANGLE_STRIP (5) or FAN (6) index list.

    Strips flip the winding of every odd triangle; degenerate triangles (the
    usual way to join strips) are dropped.
    """
    if mode == 4:
        return idx[: len(idx) - len(idx) % 3].reshape(-1, 3)
    if len(idx) < 3:
        return np.zeros((0, 3), np.uint32)
    if mode == 5:
        tri = np.stack([idx[:-2], idx[1:-1], idx[2:]], axis=1)
        odd = np.arange(len(tri)) % 2 == 1
        tri[odd] = tri[odd][:, [1, 0, 2]]
    else:
        tri = np.stack([np.full(len(idx) - 2, idx[0]), idx[1:-1], idx[2:]], axis=1)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return np.ascontiguousarray(tri[keep])


class _Accessors:
    """Decode accessors (dense only) from the glb blob or data-URI/external buffers."""

    def __init__(self, gltf: dict, blob: bytes | None, path: Path):
        self.gltf, self.path = gltf, path
        self._buffers: dict[int, bytes] = {}
        self._blob = blob

    def _buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            uri = self.gltf["buffers"][i].get("uri")
            if uri is None:
                data = self._blob
            elif uri.startswith("data:"):
                import base64

                data = base64.b64decode(uri.split(",", 1)[1])
            else:
                data = (self.path.parent / uri).read_bytes()
            if data is None:
                raise InputError(self.path, f"buffer {i} has no data")
            self._buffers[i] = data
        return self._buffers[i]

    def read(self, index: int) -> np.ndarray:
        try:
            acc = self.gltf["accessors"][index]
            dtype = np.dtype(_COMPONENT[acc["componentType"]])
            width = _WIDTH[acc["type"]]
            count = int(acc["count"])
        except (KeyError, IndexError, TypeError):
            raise InputError(self.path, f"accessor {index} is missing or malformed") from None
        if "sparse" in acc:
            raise InputError(self.path, f"accessor {index}: sparse accessors are not supported")
        if acc.get("bufferView") is None:
            return np.zeros((count, width), dtype).squeeze()
        view = self.gltf["bufferViews"][acc["bufferView"]]
        data = self._buffer(view["buffer"])
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride") or dtype.itemsize * width
        need = start + stride * (count - 1) + dtype.itemsize * width
        if count and need > len(data):
            raise InputError(self.path, f"accessor {index} reads past the end of its buffer")
        arr = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, np.uint8, count=len(data) - start, offset=start),
            shape=(count, width * dtype.itemsize),
            strides=(stride, 1),
        )
        out = np.ascontiguousarray(arr).view(dtype).reshape(count, width)
        if acc.get("normalized") and dtype.kind in "iu":
            out = out.astype(np.float32) / np.iinfo(dtype).max
        return out[:, 0] if width == 1 else out
