"""Stage 6, write (and read back) the glb.

Public: ``write_glb(path, descriptor, geometry, source)``, ``glb_bytes(...)``,
``read_glb(path) -> GlbContents``, ``write_atomic(path, data)``.

Every LOD is a scene ``lod<budget>`` (increasing budget, the finest is the
default) whose root node holds one node per part; each part of a LOD is one
triangle-strip primitive with one material per part. One POSITION/NORMAL
accessor pair serves the whole file; a mesh is shared by the LODs that draw
the same triangles. The parts descriptor sits in the root extras, each LOD's
thumbnail descriptor in its scene's extras (``codec``). The JSON is built as
a dict and packed by ``container.pack_glb``, which keeps the bytes under our
control; files are read back through ``container`` as well.
docs/descriptor.md is the contract; docs/decisions/gltf.md has the layout's
measurements.
"""

from __future__ import annotations

import os
import struct
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import InputError
from ..options import DESCRIPTOR_VERSION, EXTRAS_KEY
from ..types import Geometry, PartGeometry, PartsDescriptor, Thumbnail
from .codec import Blob, decode_parts, decode_thumbnail, encode_parts, encode_thumbnail
from .container import (
    ARRAY_BUFFER,
    BYTE,
    COMPONENT_DTYPE,
    ELEMENT_ARRAY_BUFFER,
    FLOAT,
    SHORT,
    TYPE_WIDTH,
    UBYTE,
    UINT,
    USHORT,
    Accessors,
    pack_glb,
    unpack_glb,
)

__all__ = ["COMPONENT_DTYPE", "TYPE_WIDTH", "pack_glb", "glb_bytes", "read_glb", "write_glb"]

# body first, then well separated hues (Tableau-like), readable at 128 px
PALETTE = [
    (0.80, 0.80, 0.78),
    (0.90, 0.38, 0.20),
    (0.20, 0.50, 0.85),
    (0.30, 0.72, 0.35),
    (0.93, 0.75, 0.20),
    (0.62, 0.38, 0.78),
    (0.20, 0.75, 0.78),
    (0.88, 0.45, 0.65),
    (0.55, 0.42, 0.30),
    (0.55, 0.65, 0.25),
]


def part_colour(part: int) -> tuple[float, float, float]:
    """Colour of part ``part``: the body is grey, the others cycle the palette."""
    return PALETTE[0] if part == 0 else PALETTE[1 + (part - 1) % (len(PALETTE) - 1)]


def glb_bytes(
    descriptor: PartsDescriptor | None,
    geometry: Geometry,
    source: dict,
    budgets: list[int] | None = None,
    quantize: bool = False,
    settings: dict | None = None,
) -> bytes:
    """The glb of ``geometry``'s LODs (all, or ``budgets``) and descriptors.

    ``quantize``: KHR_mesh_quantization, int16 positions (the box of every
    shown part in 65534 steps, dequantized by the translation and uniform
    scale of each LOD's root node: once per LOD, not per part node) and
    int8 normalized normals: 12 bytes a vertex instead of 24.

    ``descriptor`` None leaves the parts descriptor out (the ``--split`` files).
    """
    thumbs = [t for t in geometry.thumbnails if budgets is None or t.budget in budgets]
    thumbs.sort(key=lambda t: t.budget)
    blob = Blob()
    gltf: dict = {
        "asset": {"version": "2.0", "generator": f"gltf-thumbs {__version__}"},
        "scenes": [],
        "nodes": [],
        "meshes": [],
        "materials": [],
        "accessors": [],
        "bufferViews": blob.views,
        "buffers": [],
    }
    if descriptor is not None:
        gltf["extras"] = {EXTRAS_KEY: encode_parts(descriptor, blob, source, settings)}

    shown = sorted({p for t in thumbs for p in t.parts_kept})
    gltf["materials"] = [_material(p) for p in shown]
    # a file of some LODs only (--split) keeps only the vertices they use
    by_part = {g.part: g for g in geometry.parts}
    by_part = {p: _used_only(by_part[p], [t.budget for t in thumbs]) for p in shown}
    base, dequant = _vertex_accessors(gltf, blob, [by_part[p] for p in shown], quantize)
    _lod_scenes(gltf, blob, thumbs, by_part, base, dequant)
    gltf["scene"] = len(gltf["scenes"]) - 1  # the finest LOD
    data = blob.padded()
    gltf["buffers"].append({"byteLength": len(data)})
    return pack_glb(gltf, data)


def _vertex_accessors(gltf: dict, blob: Blob, parts: list[PartGeometry], quantize: bool):
    """Append the file's one POSITION (0) and NORMAL (1) accessor of ``parts``' vertices.

    One interleaved vertex bufferView for the whole file: every part of every
    LOD indexes into it (a part's strip indices are offset by where its
    vertices start; per-part accessors cost ~190 bytes of JSON each). Returns
    (part -> first vertex, the LOD root nodes' dequantization translation and
    scale, empty without ``quantize``).
    """
    base: dict[int, int] = {}
    n_vertices = 0
    for g in parts:
        base[g.part] = n_vertices
        n_vertices += len(g.positions)
    if not parts:
        return base, {}
    dequant: dict = {}
    positions = np.concatenate([g.positions for g in parts]).astype(np.float64)
    normals = np.concatenate([g.normals for g in parts])
    if quantize:
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        center = np.array([_f32(v) for v in (lo + hi) / 2])
        scale = _f32(max(float((hi - lo).max()), 1e-30) / 65534)
        dequant = {"translation": [float(v) for v in center], "scale": [scale] * 3}
        rows, pos_min, pos_max = _quantized(positions, normals, center, scale)
        pos_type, nrm_type, nrm_norm = SHORT, BYTE, {"normalized": True}
        gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["KHR_mesh_quantization"]
    else:
        rows = np.concatenate([positions, normals], axis=1).astype(np.float32).view(np.uint8)
        pos_min = [_f32(v) for v in positions.min(axis=0)]
        pos_max = [_f32(v) for v in positions.max(axis=0)]
        pos_type, nrm_type, nrm_norm = FLOAT, FLOAT, {}
    vertex_view = blob.add(np.ascontiguousarray(rows), ARRAY_BUFFER)
    blob.views[vertex_view]["byteStride"] = 12 if quantize else 24
    gltf["accessors"].append({"bufferView": vertex_view, "componentType": pos_type,
                              "count": n_vertices, "type": "VEC3", "min": pos_min, "max": pos_max})  # fmt: skip
    gltf["accessors"].append({"bufferView": vertex_view, "byteOffset": 8 if quantize else 12,
                              "componentType": nrm_type, **nrm_norm, "count": n_vertices, "type": "VEC3"})  # fmt: skip
    return base, dequant


def _lod_scenes(gltf, blob: Blob, thumbs, by_part, base: dict, dequant: dict) -> None:
    """Append one scene per LOD: root node, one node per part, its strip mesh.

    All index data goes in one bufferView; identical LOD meshes are shared.
    """
    n_vertices = gltf["accessors"][0]["count"] if gltf["accessors"] else 0
    accessors = gltf["accessors"]
    material_of = {p: i for i, p in enumerate(sorted(by_part))}
    attributes = {"POSITION": 0, "NORMAL": 1}
    ctype, dtype = _index_type(n_vertices)
    itemsize = np.dtype(dtype).itemsize
    index_chunks: list[bytes] = []
    index_size = 0
    pending: list[dict] = []
    mesh_of: dict[tuple[int, bytes], int] = {}
    for t in thumbs:
        root = len(gltf["nodes"])
        gltf["nodes"].append({"name": t.name, "children": [], **dequant})
        for p in t.parts_kept:
            raw = (by_part[p].indices[t.budget].astype(np.int64) + base[p]).astype(dtype).tobytes()
            key = (p, raw)
            if key not in mesh_of:
                acc = {"bufferView": -1, "byteOffset": index_size, "componentType": ctype,
                       "count": len(raw) // itemsize, "type": "SCALAR"}  # fmt: skip
                accessors.append(acc)
                pending.append(acc)
                pad = -len(raw) % itemsize  # accessor offsets: multiples of the size
                index_chunks += [raw, b"\x00" * pad]
                index_size += len(raw) + pad
                prim = {"attributes": attributes, "indices": len(accessors) - 1,
                        "material": material_of[p], "mode": 5}  # fmt: skip
                gltf["meshes"].append({"primitives": [prim]})
                mesh_of[key] = len(gltf["meshes"]) - 1
            gltf["nodes"][root]["children"].append(len(gltf["nodes"]))
            gltf["nodes"].append({"name": f"{t.name}/part{p:02d}", "mesh": mesh_of[key]})
        gltf["scenes"].append(
            {"name": t.name, "nodes": [root], "extras": {EXTRAS_KEY: encode_thumbnail(t, blob)}}
        )
    if index_chunks:
        view = blob.add(np.frombuffer(b"".join(index_chunks), np.uint8), ELEMENT_ARRAY_BUFFER)
        for acc in pending:
            acc["bufferView"] = view


def _used_only(g: PartGeometry, budgets: list[int]) -> PartGeometry:
    """``g`` with only the vertices the strips of ``budgets`` use, renumbered."""
    strips = {b: i for b, i in g.indices.items() if b in budgets}
    used = np.unique(np.concatenate(list(strips.values())))
    if len(used) == len(g.positions):
        return g
    new = np.zeros(len(g.positions), np.uint32)
    new[used] = np.arange(len(used), dtype=np.uint32)
    return replace(g, positions=g.positions[used], normals=g.normals[used],
                   indices={b: new[i] for b, i in strips.items()})  # fmt: skip


def _quantized(positions: np.ndarray, normals: np.ndarray, center: np.ndarray, scale: float):
    """(rows (v, 12) uint8, position min, max) of KHR_mesh_quantization vertices.

    A row: int16 x, y, z, 2 padding bytes, int8 normalized normal, 1 padding
    byte (attribute offsets and the stride stay multiples of 4). The LOD root
    node's uniform scale keeps normals undistorted.
    """
    pos = positions.astype(np.float64)
    q = np.clip(np.round((pos - center) / scale), -32767, 32767).astype("<i2")
    n = np.clip(np.round(normals.astype(np.float64) * 127), -127, 127).astype(np.int8)
    rows = np.zeros((len(pos), 12), np.uint8)
    rows[:, 0:6] = q.view(np.uint8).reshape(-1, 6)
    rows[:, 8:11] = n.view(np.uint8)
    return rows, [int(v) for v in q.min(axis=0)], [int(v) for v in q.max(axis=0)]


def _material(part: int) -> dict:
    return {
        "name": f"part{part:02d}",
        "pbrMetallicRoughness": {
            "baseColorFactor": [*part_colour(part), 1.0],
            "metallicFactor": 0.0,
            "roughnessFactor": 0.7,
        },
    }


def _index_type(n_vertices: int) -> tuple[int, type]:
    if n_vertices < 256:
        return UBYTE, np.uint8
    if n_vertices < 65536:
        return USHORT, np.uint16
    return UINT, np.uint32


def _f32(value: float) -> float:
    """Shortest decimal that reads back as the same float32 (accessor min/max)."""
    return float(str(np.float32(value)))


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # mkstemp makes the file 0600; give it the mode a plain open() would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_glb(
    path: str | os.PathLike, descriptor: PartsDescriptor, geometry: Geometry, source: dict
) -> int:
    """Write the glb with every LOD; returns its size in bytes."""
    data = glb_bytes(descriptor, geometry, source)
    write_atomic(path, data)
    return len(data)


@dataclass(frozen=True)
class GlbContents:
    """What ``read_glb`` found: the raw glTF JSON, the descriptors, sizes."""

    gltf: dict
    descriptor: PartsDescriptor | None
    thumbnails: tuple[Thumbnail, ...]
    source: dict
    version: str | None
    size: int
    binary: bytes = b""

    def accessor(self, index: int) -> np.ndarray:
        """The data of accessor ``index`` (tightly packed or strided) as an array."""
        return Accessors(self.gltf, self.binary).read(index)


def read_glb(path: str | os.PathLike, require_descriptor: bool = True) -> GlbContents:
    """Read a glb written by gltf-thumbs back into descriptors."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    raw = path.read_bytes()
    if len(raw) < 20 or raw[:4] != b"glTF":
        raise InputError(path, "is not a glb file (no glTF magic bytes)")
    try:
        gltf, bin_chunk = unpack_glb(raw)
    except (struct.error, ValueError) as exc:
        raise InputError(path, f"is a damaged glb: {exc}") from None
    bin_chunk = bin_chunk or b""
    extras = _parts_extras(path, gltf, require_descriptor)
    views = gltf.get("bufferViews", [])

    def view_bytes(i: int) -> bytes:
        v = views[i]
        start = v.get("byteOffset", 0)
        chunk = bin_chunk[start : start + v["byteLength"]]
        if len(chunk) != v["byteLength"]:
            raise ValueError(f"bufferView {i} runs past the end of the binary chunk")
        return chunk

    try:
        descriptor = decode_parts(extras, view_bytes) if extras else None
        thumbs = []
        for scene in gltf.get("scenes", []):
            t = (scene.get("extras") or {}).get(EXTRAS_KEY)
            if t is not None:
                thumbs.append(decode_thumbnail(t, view_bytes))
    except (KeyError, ValueError, IndexError, TypeError) as exc:
        raise InputError(path, f"has a damaged gltf-thumbs descriptor: {exc}") from None
    return GlbContents(
        gltf=gltf,
        descriptor=descriptor,
        thumbnails=tuple(thumbs),
        source=(extras or {}).get("source", {}),
        version=(extras or {}).get("version"),
        size=len(raw),
        binary=bytes(bin_chunk),
    )


def _parts_extras(path: Path, gltf: dict, require: bool) -> dict | None:
    """The root ``extras.gltf_thumbs`` (None when absent and not ``require``d), version checked."""
    extras = (gltf.get("extras") or {}).get(EXTRAS_KEY)
    if extras is None:
        if require:
            raise InputError(
                path,
                f"has no gltf-thumbs parts descriptor (extras.{EXTRAS_KEY}); was it written by gltf-thumbs?",
            )
        return None
    file_version = extras.get("version")
    if str(file_version).split(".")[0] != DESCRIPTOR_VERSION.split(".")[0]:
        raise InputError(
            path,
            f"descriptor version {file_version} is not supported (this is {DESCRIPTOR_VERSION})",
        )
    return extras
