"""Stage 6, write (and read back) the glb.

Public: ``write_glb(path, descriptor, geometry, source)``, ``glb_bytes(...)``,
``read_glb(path) -> GlbContents``, ``write_atomic(path, data)``.

Layout (docs/descriptor.md has the whole contract):
- every LOD is a scene named ``lod<budget>``, scenes in increasing budget;
  the default scene is the finest LOD;
- a scene has one root node ``lod<budget>``; its children are one node per
  part, ``lod<budget>/part<NN>`` (part 00 is the main body), each with an
  unnamed mesh of one triangle-strip primitive (mode 5);
- one material per part (``part<NN>``), the same in every LOD, coloured
  from a palette so parts are told apart in any viewer;
- one POSITION and one NORMAL accessor for the whole file (one interleaved
  bufferView); every primitive has its own index accessor into it (unsigned
  byte when the file has < 256 vertices, else unsigned short, else unsigned
  int), all in one index bufferView. Measured on Princeton 1 (14 parts):
  the LOD 7 --split file 7240 -> 5728 bytes, LOD 20 14404 -> 11956, the
  whole glb 35492 -> 34404 (per-part accessors were ~190 bytes of JSON
  each; the cost is uint16 indices where a part alone fitted in uint8);
- the parts descriptor is in the root ``extras.gltf_thumbs``, each LOD's
  thumbnail descriptor in its scene's ``extras.gltf_thumbs``.

The GLB is assembled here (JSON chunk + BIN chunk, 4-byte aligned) rather
than through pygltflib's object model: the layout above is all we write, and
building the dict directly keeps the bytes under our control. pygltflib is
used to read files back (``read_glb``) and in the tests.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import __version__
from .codec import Blob, decode_parts, decode_thumbnail, encode_parts, encode_thumbnail
from ..errors import InputError
from ..options import DESCRIPTOR_VERSION, EXTRAS_KEY
from ..types import Geometry, PartGeometry, PartsDescriptor, Thumbnail

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
BYTE, SHORT = 5120, 5122
# accessor componentType -> NumPy dtype, and accessor type -> components
COMPONENT_DTYPE = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}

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
    accessors: list[dict] = []
    gltf: dict = {
        "asset": {"version": "2.0", "generator": f"gltf-thumbs {__version__}"},
        "scenes": [],
        "nodes": [],
        "meshes": [],
        "materials": [],
        "accessors": accessors,
        "bufferViews": blob.views,
        "buffers": [],
    }
    if descriptor is not None:
        gltf["extras"] = {EXTRAS_KEY: encode_parts(descriptor, blob, source, settings)}

    shown = sorted({p for t in thumbs for p in t.parts_kept})
    by_part = {g.part: g for g in geometry.parts}
    material_of = {p: i for i, p in enumerate(shown)}
    gltf["materials"] = [_material(p) for p in shown]

    # a file of some LODs only (--split) keeps only the vertices they use
    by_part = {p: _used_only(by_part[p], [t.budget for t in thumbs]) for p in shown}
    # one interleaved vertex bufferView and ONE POSITION/NORMAL accessor pair
    # for the whole file: every part of every LOD indexes into it (a part's
    # strip indices are offset by where its vertices start). Per-part
    # accessors cost ~190 bytes of JSON each (min/max, offsets): 12 of the 21
    # accessors of a 7-part LOD file.
    base: dict[int, int] = {}
    n_vertices = 0
    for p in shown:
        base[p] = n_vertices
        n_vertices += len(by_part[p].positions)
    stride = 12 if quantize else 24
    dequant: dict = {}  # the LOD root nodes' translation and scale
    if shown:
        positions = np.concatenate([by_part[p].positions for p in shown]).astype(np.float64)
        normals = np.concatenate([by_part[p].normals for p in shown])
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
        blob.views[vertex_view]["byteStride"] = stride
        accessors.append({"bufferView": vertex_view, "componentType": pos_type, "count": n_vertices,
                          "type": "VEC3", "min": pos_min, "max": pos_max})  # fmt: skip
        accessors.append({"bufferView": vertex_view, "byteOffset": 8 if quantize else 12,
                          "componentType": nrm_type, **nrm_norm, "count": n_vertices, "type": "VEC3"})  # fmt: skip
    attributes = {"POSITION": 0, "NORMAL": 1}

    # one index bufferView; identical LOD meshes are shared
    ctype, dtype = _index_type(n_vertices)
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
                       "count": len(raw) // np.dtype(dtype).itemsize, "type": "SCALAR"}  # fmt: skip
                accessors.append(acc)
                pending.append(acc)
                pad = (
                    -len(raw) % np.dtype(dtype).itemsize
                )  # accessor offsets: multiples of the size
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
    gltf["scene"] = len(gltf["scenes"]) - 1  # the finest LOD
    data = blob.padded()
    gltf["buffers"].append({"byteLength": len(data)})
    return pack_glb(gltf, data)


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


def pack_glb(gltf: dict, data: bytes) -> bytes:
    """GLB container: header, JSON chunk (space padded), BIN chunk (zero padded)."""
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    data = data + b"\x00" * (-len(data) % 4)
    total = 12 + 8 + len(js) + (8 + len(data) if data else 0)
    out = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), 0x4E4F534A) + js
    if data:
        out += struct.pack("<II", len(data), 0x004E4942) + data
    return out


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
        acc = self.gltf["accessors"][index]
        view = self.gltf["bufferViews"][acc["bufferView"]]
        dtype = np.dtype(COMPONENT_DTYPE[acc["componentType"]])
        width = TYPE_WIDTH[acc["type"]]
        stride = view.get("byteStride", dtype.itemsize * width)
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        rows = np.ndarray(
            (acc["count"], width),
            dtype,
            self.binary,
            offset=start,
            strides=(stride, dtype.itemsize),
        )
        if acc.get("normalized") and dtype.kind in "iu":  # KHR_mesh_quantization
            rows = np.maximum(rows.astype(np.float32) / np.iinfo(dtype).max, -1.0)
        return rows.copy() if width > 1 else rows[:, 0].copy()


def read_glb(path: str | os.PathLike, require_descriptor: bool = True) -> GlbContents:
    """Read a glb written by gltf-thumbs back into descriptors."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    raw = path.read_bytes()
    if len(raw) < 20 or raw[:4] != b"glTF":
        raise InputError(path, "is not a glb file (no glTF magic bytes)")
    try:
        _, version, total = struct.unpack("<4sII", raw[:12])
        js_len, js_type = struct.unpack("<II", raw[12:20])
        gltf = json.loads(raw[20 : 20 + js_len])
        bin_chunk = b""
        off = 20 + js_len
        if off + 8 <= len(raw):
            bin_len, bin_type = struct.unpack("<II", raw[off : off + 8])
            if bin_type == 0x004E4942:
                bin_chunk = raw[off + 8 : off + 8 + bin_len]
    except (struct.error, ValueError) as exc:
        raise InputError(path, f"is a damaged glb: {exc}") from None
    extras = (gltf.get("extras") or {}).get(EXTRAS_KEY)
    if extras is None:
        if require_descriptor:
            raise InputError(
                path,
                f"has no gltf-thumbs parts descriptor (extras.{EXTRAS_KEY}); was it written by gltf-thumbs?",
            )
    file_version = (extras or {}).get("version")
    if extras is not None and str(file_version).split(".")[0] != DESCRIPTOR_VERSION.split(".")[0]:
        raise InputError(
            path,
            f"descriptor version {file_version} is not supported (this is {DESCRIPTOR_VERSION})",
        )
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
        version=file_version,
        size=len(raw),
        binary=bytes(bin_chunk),
    )
