"""Stage 6, write (and read back) the glb.

Public: ``write_glb(path, descriptor, geometry, source)``, ``glb_bytes(...)``,
``read_glb(path) -> GlbContents``, ``write_atomic(path, data)``.

Every LOD is a scene ``lod<budget>`` (increasing budget, the finest is the
default) whose node holds the LOD's meshes: its parts as primitives, one per
material colour, their triangle strips joined, part identity in the
primitives' ``extras.parts`` (``layout``). Quantized (the default), positions
are int8 in a few boxes of parts (int16 in a box holding a plate), each
dequantized by its node's translation and uniform scale (``quantize``); the
colours are materials or per vertex (COLOR_0), the positions in those boxes
or int16 in one box, whichever file is smaller. The parts descriptor sits in
the root extras, each LOD's thumbnail descriptor in its scene's extras (``codec``).
The JSON is a dict packed by ``container``.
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
from .container import COMPONENT_DTYPE, TYPE_WIDTH, Accessors, pack_glb, unpack_glb
from .layout import baked_geometry, box_plan, plated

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


def part_colour(part: int, colors=None) -> tuple[float, float, float]:
    """Colour of part ``part``: ``colors[part]`` (linear RGB from the source) when
    given, else the palette: the body is grey, the others cycle it."""
    if colors is not None:
        return tuple(round(float(c), 4) for c in colors[part])
    return PALETTE[0] if part == 0 else PALETTE[1 + (part - 1) % (len(PALETTE) - 1)]


def glb_bytes(
    descriptor: PartsDescriptor | None,
    geometry: Geometry,
    source: dict,
    budgets: list[int] | None = None,
    quantize: bool = False,
    settings: dict | None = None,
    colors=None,
) -> bytes:
    """The glb of ``geometry``'s LODs (all, or ``budgets``) and descriptors.

    ``colors``: (n_parts, 3) linear RGB per part (the source's); None: the palette.

    ``quantize``: KHR_mesh_quantization, int8 positions (each box of parts in
    254 steps, dequantized by the translation and uniform scale of its node)
    and int8 normalized normals: 8 bytes a vertex instead of 24.

    ``descriptor`` None leaves the parts descriptor out (the ``--split`` files).

    The part colours are materials (one per colour, a primitive per colour and
    box and LOD) or each vertex's COLOR_0 (one white material, a primitive per
    vertex group, box and LOD; 4 bytes more a vertex), the positions int8 per
    box of parts (int16 for a box holding a plate) or int16 in one box (fewer
    nodes and primitives), whichever file is smaller: vertex colours win for
    files of few vertices and several colours (most LOD 7 files).
    """
    thumbs = [t for t in geometry.thumbnails if budgets is None or t.budget in budgets]
    thumbs.sort(key=lambda t: t.budget)
    shown = sorted({p for t in thumbs for p in t.parts_kept})
    # a file of some LODs only (--split) keeps only the vertices they use
    by_part = {g.part: g for g in geometry.parts}
    by_part = {p: _used_only(by_part[p], [t.budget for t in thumbs]) for p in shown}
    head = Blob()  # the parts descriptor, the same in every layout: encoded once
    extras = None
    if descriptor is not None:
        extras = {EXTRAS_KEY: encode_parts(descriptor, head, source, settings)}
    plan = box_plan([by_part[p] for p in shown]) if quantize else None  # taken once
    args = (head, extras, thumbs, by_part, quantize, colors)
    # materials in boxes (int8; int16 for a plate's box); with a plate also
    # every part int16 in one box; vertex colours in one box (int16) and,
    # quantized, in the boxes: the smallest file (the first of a tie)
    files = [_glb(*args, plan, vertex_colours=False)]
    if quantize and plated(plan):
        files.append(_glb(*args, None, vertex_colours=False))
    if all(_bytes_keep(part_colour(p, colors)) for p in shown):
        files.append(_glb(*args, None, vertex_colours=True))
        if quantize:
            files.append(_glb(*args, plan, vertex_colours=True))
    return min(files, key=len)


def _bytes_keep(colour) -> bool:
    """Whether a linear colour as COLOR_0 bytes (q / 255) shows within 2 levels of 255
    of it in sRGB (near black a linear byte is a coarse step: then materials)."""

    def srgb(x):
        x = np.asarray(x, np.float64)
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.abs(x) ** (1 / 2.4) - 0.055)

    q = np.round(np.asarray(colour, np.float64) * 255) / 255
    return bool(np.abs(srgb(q) - srgb(colour)).max() * 255 <= 2)


def _glb(head: Blob, extras, thumbs, by_part: dict, quantize, colors, plan, vertex_colours):
    """``glb_bytes`` of ``thumbs`` with the colours as materials or as COLOR_0.
    ``head``: the buffer so far (the parts descriptor's tables, ``extras`` its
    JSON, or nothing and None); ``by_part``: part -> geometry of the parts
    shown; ``plan``: their ``layout.box_plan``, or None for every part in one
    box (int16 when quantized)."""
    blob = Blob()
    blob.data, blob.views = bytearray(head.data), [dict(v) for v in head.views]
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
    if extras is not None:
        gltf["extras"] = extras
    shown = sorted(by_part)
    # one material per colour: parts past the palette's length share them
    colours = list(dict.fromkeys(part_colour(p, colors) for p in shown))
    gltf["materials"] = [_material(c) for c in colours]
    material_of = {p: colours.index(part_colour(p, colors)) for p in shown}
    per_vertex = None
    if vertex_colours:  # one white material, the colours in COLOR_0
        gltf["materials"] = [{"pbrMetallicRoughness": {"metallicFactor": 0}}]
        per_vertex = {p: part_colour(p, colors) for p in shown}
        material_of = dict.fromkeys(shown, 0)
    nodes = baked_geometry(gltf, blob, thumbs, by_part, material_of, quantize, per_vertex, plan)
    for t, node in zip(thumbs, nodes):
        gltf["scenes"].append(
            {"name": t.name, "nodes": [node], "extras": {EXTRAS_KEY: encode_thumbnail(t, blob)}}
        )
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


def _material(colour: tuple[float, float, float]) -> dict:
    """A part colour, not metallic, rough (the default roughness 1); the part
    names are on the nodes."""
    return {"pbrMetallicRoughness": {"baseColorFactor": [*colour, 1], "metallicFactor": 0}}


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
                _check_version(path, t)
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
    _check_version(path, extras)
    return extras


def _check_version(path: Path, obj: dict) -> None:
    """Refuse a descriptor of another major version (1.x files: see docs/descriptor.md)."""
    version = obj.get("version")
    if str(version).split(".")[0] != DESCRIPTOR_VERSION.split(".")[0]:
        raise InputError(
            path,
            f"descriptor version {version} is not supported (this is {DESCRIPTOR_VERSION}); "
            "convert the source model again",
        )
