"""The instanced glb: every d-cylinder one instance of a unit frustum.

Public: ``fit_instances(descriptor, thumbnail, options) -> Instances``,
``instanced_glb_bytes(descriptor, thumbnails, source, ...)``,
``instanced_files(out, ...)`` (``OUT.instanced.glb`` and its ``--split``
files), ``instanced_path(out)``, ``unit_frustum(taper, nseg)``.

Each d-cylinder becomes an elliptic frustum fitted by least squares to the
baked tube's profile over it (linear between the part's rings fitted to all
its slices; ``InstancedOptions.fit``): that profile's centre line, radii
``(a, b) * (1 + (taper - 1) u)`` (u from the wide end), the taper (one of
``InstancedOptions.tapers``) and direction of least residual. A LOD is one
node per taper class drawing a capped unit frustum (radius 1 at x = -1,
``taper`` at x = +1) with ``EXT_mesh_gpu_instancing``: per-instance
TRANSLATION and SCALE (float), ROTATION (normalized byte) and the part colour
as ``_COLOR_0`` (normalized ubyte RGB, linear; three.js' ``instanceColor``),
one white material. Unit frustums use ``KHR_mesh_quantization`` and serve
every LOD; the descriptors are stored as in the baked glb. Measurements and
rejected variants: docs/decisions/instanced.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..options import EXTRAS_KEY, InstancedOptions
from ..types import PartsDescriptor, Thumbnail
from .codec import Blob, encode_parts, encode_thumbnail
from .container import pack_glb
from .glb import part_colour
from .rotation import quantized, quaternion
from .tube import fit_rings, ring_x, tube_strip

EXTENSION = "EXT_mesh_gpu_instancing"
TILT_ASPECT = 2.0  # the axis follows the centre line when length >= this x the larger radius
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
BYTE, UBYTE, SHORT, FLOAT = 5120, 5121, 5122, 5126


@dataclass(frozen=True)
class Instances:
    """The frustums of one LOD, in the source frame and units.

    part        : (n,) int, the part each d-cylinder belongs to
    taper_class : (n,) int, index into ``InstancedOptions.tapers``
    translation : (n, 3) float64, centre of the frustum's axis
    rotation    : (n, 4) float64, unit quaternion (x, y, z, w), w >= 0
    scale       : (n, 3) float64, half length along the axis, radii a, b
    """

    budget: int
    part: np.ndarray
    taper_class: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray


def fit_instances(
    descriptor: PartsDescriptor, thumbnail: Thumbnail, options: InstancedOptions, nseg: int
) -> Instances:
    """One fitted frustum per d-cylinder of ``thumbnail`` (see the module header).

    A LOD of n d-cylinders uses at most ceil(n / ``per_class``) and at most
    ``max_classes`` taper classes (each class costs a node, its accessors and a
    unit mesh): the subset, grown greedily then improved by swaps, with the
    least total residual.
    """
    tapers = np.asarray(options.tapers, np.float64)
    grow = np.sqrt((2 * np.pi / nseg) / np.sin(2 * np.pi / nseg)) if options.area_rings else 1.0
    box_grow = _box_grow(nseg) if options.area_rings else 1.0
    fits, geo, boxes, rings = [], [], [], {}
    for c in thumbnail.cylinders:
        part = descriptor.parts[c.part]
        sl = slice(c.first, c.last + 1)
        # between the d-cylinder's rings, as in the baked tube (neighbours share
        # their end slice; the part's ends reach its extent)
        xa, xb = ring_x(part, np.array([c.first, c.last]))
        if xb - xa <= 0:  # a one-slice d-cylinder: its own slab
            xa, xb = part.x0 + c.first * part.dx, part.x0 + (c.last + 1) * part.dx
        u = (part.slice_x()[sl] - xa) / (xb - xa)
        centres, radii = _targets(part, c, thumbnail, u, options.fit, rings)
        slope, icpt = np.polyfit(u, centres, 1) if len(u) > 1 else (np.zeros(2), centres[0])
        box = part.exponents is not None and float(part.exponents[sl].mean()) >= BOX_EXPONENT
        fits.append(_fit_profiles(u, radii * (box_grow if box else grow), tapers))
        geo.append((part, xa, xb, slope, icpt))
        boxes.append(box)
    classes = _choose_classes(np.array([[f[0] for f in fc] for fc in fits]).reshape(len(fits), -1),
                              min(-(-len(fits) // max(options.per_class, 1)),
                                  options.max_classes), options.class_gain)  # fmt: skip
    rows = []
    for c, fc, (part, xa, xb, slope, icpt), box in zip(thumbnail.cylinders, fits, geo, boxes):
        k = min(classes, key=lambda j: fc[j][0])
        _, wide_first, ab = fc[k]
        mid = icpt + 0.5 * slope
        # the axis follows the centre line only where the frustum is longer than
        # wide: TRS cannot shear, and a short wide one tilted (a table top's end)
        # swings its rim far out
        tilt = slope if xb - xa >= TILT_ASPECT * max(ab) else np.zeros(2)
        axis = np.array([xb - xa, tilt[0], tilt[1]])  # PCA frame, from xa to xb
        e0 = axis / np.linalg.norm(axis) * (1 if wide_first else -1)
        e1 = np.array([0.0, 1.0, 0.0]) - e0[1] * e0
        e1 /= np.linalg.norm(e1)
        frame = part.rotation @ np.stack([e0, e1, np.cross(e0, e1)], axis=1)
        centre = part.rotation @ np.array([(xa + xb) / 2, mid[0], mid[1]]) + part.translation
        half = 0.5 * np.linalg.norm(axis)
        k += len(tapers) if box else 0  # a man-made part's d-cylinder: the box of that taper
        rows.append((c.part, k, centre, _quaternion(frame), (half, ab[0], ab[1])))
    part, cls, t, q, s = zip(*rows)  # a thumbnail has at least one d-cylinder
    return Instances(thumbnail.budget, np.array(part), np.array(cls), np.array(t), np.array(q),
                     np.array(s, np.float64))  # fmt: skip


def _targets(part, c, thumbnail: Thumbnail, u: np.ndarray, fit: str, rings: dict):
    """(centres, radii) the frustum of d-cylinder ``c`` is fitted to, at its slices.

    "rings": the baked tube's profile there, linear between its rings (the
    part's rings of this LOD fitted to all its slices, ``tube.fit_rings``,
    cached in ``rings``); "slices": the slices' own measurements.
    """
    sl = slice(c.first, c.last + 1)
    if fit == "slices":
        return part.centers[sl], part.radii[sl]
    if fit != "rings":
        raise ValueError(f"InstancedOptions.fit must be 'rings' or 'slices', not {fit!r}")
    if c.part not in rings:
        cuts = sorted(
            {s for d in thumbnail.cylinders if d.part == c.part for s in (d.first, d.last)}
        )
        rings[c.part] = (np.array(cuts), *fit_rings(part, np.array(cuts))[:2])
    cuts, centres, radii = rings[c.part]
    i, j = np.searchsorted(cuts, [c.first, c.last])
    t = np.clip(u, 0.0, 1.0)[:, None]
    return centres[i] * (1 - t) + centres[j] * t, radii[i] * (1 - t) + radii[j] * t


def _fit_profiles(u: np.ndarray, radii: np.ndarray, tapers: np.ndarray) -> list:
    """Per taper: (residual, wide end first, (a, b)) of the least-squares a f(u), b f(u)."""
    out = []
    for taper in tapers:
        best = None
        for wide_first in (True, False) if taper != 1 else (True,):
            f = 1 + (taper - 1) * (u if wide_first else 1 - u)
            ab = np.maximum(f @ radii / (f @ f), 1e-12)
            res = float(((radii - f[:, None] * ab) ** 2).sum())
            if best is None or res < best[0] - 1e-15:
                best = (res, wide_first, ab)
        out.append(best)
    return out


def _choose_classes(residual: np.ndarray, most: int, gain: float = 0.0) -> list[int]:
    """Up to ``most`` columns of ``residual`` (cylinders x classes), grown greedily
    by the least sum over cylinders of their best chosen column; a column after
    the first only where it lowers that sum by at least ``gain`` of it."""
    chosen: list[int] = []
    now = np.inf
    for _ in range(min(most, residual.shape[1])):
        cost = [residual[:, chosen + [k]].min(axis=1).sum() if k not in chosen else np.inf
                for k in range(residual.shape[1])]  # fmt: skip
        if chosen and min(cost) > (1 - gain) * now:
            break
        chosen.append(int(np.argmin(cost)))
        now = min(cost)
    # then swap one column at a time while that lowers the sum (a fine family)
    best = residual[:, chosen].min(axis=1).sum()
    improved = len(chosen) > 1
    while improved:
        improved = False
        for i in range(len(chosen)):
            for k in set(range(residual.shape[1])) - set(chosen):
                trial = chosen[:i] + [k] + chosen[i + 1 :]
                cost = residual[:, trial].min(axis=1).sum()
                if cost < best - 1e-15:
                    chosen, best, improved = trial, cost, True
    return sorted(chosen)


def _quaternion(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of the rotation matrix ``m``."""
    q = quaternion(m)
    return -q if q[3] < 0 else q


# a d-cylinder of a part whose slices' mean superellipse exponent (stages/man_made.py)
# reaches this is drawn as a box frustum (exponent BOX_DRAWN, a vertex at each corner)
BOX_EXPONENT, BOX_DRAWN = 8.0, 40.0


def _box_ring(nseg: int) -> tuple[np.ndarray, np.ndarray]:
    """(y, z) of the unit superellipse ring of exponent BOX_DRAWN, corners at 45 + k 90 deg."""
    t = 2 * np.pi * (np.arange(nseg) + nseg / 8) / nseg
    return (np.sign(np.cos(t)) * np.abs(np.cos(t)) ** (2 / BOX_DRAWN),
            np.sign(np.sin(t)) * np.abs(np.sin(t)) ** (2 / BOX_DRAWN))  # fmt: skip


def _box_grow(nseg: int) -> float:
    """Radius factor that gives the box ring's polygon the area of the box of its radii."""
    y, z = _box_ring(nseg)
    return float(np.sqrt(4 / (0.5 * abs((y * np.roll(z, -1) - np.roll(y, -1) * z).sum()))))


def unit_frustum(
    taper: float, nseg: int, box: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (2 nseg, 3), normals (2 nseg, 3), strip) of the unit frustum of ``taper``.

    Ring 0 at x = -1 with radius 1, ring 1 at x = +1 with radius ``taper``;
    normals those of the frustum's side (the caps reuse the end rings).
    ``box``: rings of the box superellipse (``_box_ring``) instead of circles.
    """
    if box:
        cos, sin = _box_ring(nseg)
        pos = np.concatenate([np.stack([-np.ones(nseg), cos, sin], 1),
                              np.stack([np.ones(nseg), taper * cos, taper * sin], 1)])  # fmt: skip
        g = 2 - 2 / BOX_DRAWN  # the implicit form's gradient, as geometry._superellipse_rings
        ring = np.stack([np.full(nseg, (1 - taper) / 2), np.sign(cos) * np.abs(cos) ** (g / (2 / BOX_DRAWN)),
                         np.sign(sin) * np.abs(sin) ** (g / (2 / BOX_DRAWN))], 1)  # fmt: skip
        nrm = np.concatenate([ring, ring])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        return pos, nrm, tube_strip([(0, 1)], 2, nseg)
    theta = 2 * np.pi * np.arange(nseg) / nseg
    cos, sin = np.cos(theta), np.sin(theta)
    pos = np.concatenate([np.stack([-np.ones(nseg), cos, sin], 1),
                          np.stack([np.ones(nseg), taper * cos, taper * sin], 1)])  # fmt: skip
    ring = np.stack([np.full(nseg, (1 - taper) / 2), cos, sin], 1)
    nrm = np.concatenate([ring, ring]) / np.linalg.norm(ring, axis=1).max()
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return pos, nrm, tube_strip([(0, 1)], 2, nseg)


def instanced_glb_bytes(
    descriptor: PartsDescriptor,
    thumbnails,
    source: dict,
    options: InstancedOptions,
    budgets: list[int] | None = None,
    settings: dict | None = None,
    store_descriptor: bool = True,
) -> bytes:
    """The instanced glb of ``thumbnails`` (all, or ``budgets``) and the descriptors.

    ``store_descriptor`` False leaves both descriptors out (the ``--split``
    files: 0.4-0.9 KB of a 2-7 KB file); the parts descriptor is still
    needed to fit the frustums.
    """
    thumbs = sorted((t for t in thumbnails if budgets is None or t.budget in budgets),
                    key=lambda t: t.budget)  # fmt: skip
    lods = [fit_instances(descriptor, t, options, options.nseg) for t in thumbs]
    blob = Blob()
    gltf: dict = {
        "asset": {"version": "2.0", "generator": f"gltf-thumbs {__version__}"},
        "extensionsUsed": ["KHR_mesh_quantization", EXTENSION],
        # the extension has no fallback: the spec says files SHOULD require it
        "extensionsRequired": ["KHR_mesh_quantization", EXTENSION],
        "scenes": [],
        "nodes": [],
        "meshes": [],
        "materials": [{"pbrMetallicRoughness": {"metallicFactor": 0, "roughnessFactor": 0.7}}],
        "accessors": [],
        "bufferViews": blob.views,
        "buffers": [],
    }
    if store_descriptor:
        gltf["extras"] = {EXTRAS_KEY: encode_parts(descriptor, blob, source, settings)}
    # part colours: the source's (descriptor.colors), None: the palette
    _scenes(gltf, blob, thumbs, lods, options, store_descriptor, descriptor.colors)
    gltf["scene"] = len(gltf["scenes"]) - 1  # the finest LOD
    data = blob.padded()
    gltf["buffers"].append({"byteLength": len(data)})
    for obj in gltf["accessors"] + gltf["bufferViews"]:  # the default, not written
        if obj.get("byteOffset") == 0:
            del obj["byteOffset"]
    return pack_glb(gltf, data)


def _scenes(gltf: dict, blob: Blob, thumbs, lods: list[Instances], options, store_descriptor,
            colors=None):  # fmt: skip
    """The unit frustums, one scene per LOD with a node per taper class, the instance data."""
    used = sorted({int(k) for lod in lods for k in lod.taper_class})
    n_tapers = len(options.tapers)
    chunks: list[bytes] = []  # the strips' and instances' bufferView, filled below
    view = len(blob.views)
    # the strips make it an index bufferView (the validator hints at its target)
    blob.views.append({"buffer": 0, "byteOffset": 0, "byteLength": 0,
                       "target": ELEMENT_ARRAY_BUFFER})  # fmt: skip
    mesh_of = _unit_meshes(gltf, blob, [(options.tapers[k % n_tapers], k >= n_tapers) for k in used],
                           options.nseg, chunks, view)  # fmt: skip
    mesh_of = dict(zip(used, mesh_of))
    for t, lod in zip(thumbs, lods):
        roots = []  # one node per taper class, straight in the scene
        for k in used:
            sel = lod.taper_class == k
            if not sel.any():
                continue
            attributes = _instance_accessors(gltf, chunks, view, lod, sel, options, colors)
            roots.append(len(gltf["nodes"]))
            gltf["nodes"].append(
                {"mesh": mesh_of[k], "extensions": {EXTENSION: {"attributes": attributes}}}
            )
        scene = {"name": t.name, "nodes": roots}
        if store_descriptor:  # a --split file is for display: its scene name gives the budget
            scene["extras"] = {EXTRAS_KEY: encode_thumbnail(t, blob)}
        gltf["scenes"].append(scene)
    # the instance data goes last; its bufferView was reserved above
    while len(blob.data) % 4:
        blob.data.append(0)
    raw = b"".join(chunks)
    blob.views[view].update(byteOffset=len(blob.data), byteLength=len(raw))
    blob.data.extend(raw)


def _unit_meshes(gltf: dict, blob: Blob, classes: list[tuple[float, bool]], nseg: int,
                 chunks: list, view: int) -> list[int]:  # fmt: skip
    """One mesh per (taper, box) class: the unit frustums share one quantized vertex accessor
    pair; their strips open bufferView ``view`` (``chunks``, the instances follow)."""
    rows, strips = [], []
    for i, (taper, box) in enumerate(classes):
        pos, nrm, strip = unit_frustum(taper, nseg, box)
        row = np.zeros((len(pos), 8), np.int8)  # byte x, y, z, pad, normal x, y, z, pad
        row[:, 0:3] = np.clip(np.round(pos * 127), -127, 127)
        row[:, 4:7] = np.clip(np.round(nrm * 127), -127, 127)
        rows.append(row)
        strips.append(strip + i * len(pos))
    rows = np.concatenate(rows)
    vertex_view = blob.add(rows, ARRAY_BUFFER)
    blob.views[vertex_view]["byteStride"] = 8
    acc = gltf["accessors"]
    q = rows[:, 0:3].astype(int)
    acc.append({"bufferView": vertex_view, "componentType": BYTE, "normalized": True,
                "count": len(rows), "type": "VEC3", "min": q.min(0).tolist(), "max": q.max(0).tolist()})  # fmt: skip
    acc.append({"bufferView": vertex_view, "byteOffset": 4, "componentType": BYTE,
                "normalized": True, "count": len(rows), "type": "VEC3"})  # fmt: skip
    chunks.append(np.concatenate(strips).astype(np.uint8).tobytes())
    meshes, offset = [], 0
    for strip in strips:
        acc.append({"bufferView": view, "byteOffset": offset, "componentType": UBYTE,
                    "count": len(strip), "type": "SCALAR"})  # fmt: skip
        offset += len(strip)
        prim = {"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": len(acc) - 1,
                "material": 0, "mode": 5}  # fmt: skip
        gltf["meshes"].append({"primitives": [prim]})
        meshes.append(len(gltf["meshes"]) - 1)
    return meshes


def _instance_accessors(gltf, chunks, view, lod: Instances, sel, options, colors=None) -> dict:
    """Accessors of the instances ``sel`` of ``lod``, their bytes appended to ``chunks``."""
    bits = options.rotation_bits
    rot_type, rot_dtype, rot_max = (SHORT, "<i2", 32767) if bits == 16 else (BYTE, "i1", 127)
    colours = np.array([part_colour(int(p), colors) for p in lod.part[sel]])
    columns = {
        "TRANSLATION": (lod.translation[sel].astype("<f4"), FLOAT, "VEC3", {}),
        "ROTATION": (quantized(lod.rotation[sel], rot_max).astype(rot_dtype), rot_type, "VEC4",
                     {"normalized": True}),
        "SCALE": (lod.scale[sel].astype("<f4"), FLOAT, "VEC3", {}),
        "_COLOR_0": (np.round(colours * 255).astype(np.uint8), UBYTE, "VEC3", {"normalized": True}),
    }  # fmt: skip
    out = {}
    for name, (array, ctype, kind, extra) in columns.items():
        offset = sum(len(c) for c in chunks)
        pad = -offset % 4
        chunks.append(b"\x00" * pad + array.tobytes())
        acc = {"bufferView": view, "byteOffset": offset + pad, "componentType": ctype, **extra,
               "count": int(sel.sum()), "type": kind}  # fmt: skip
        gltf["accessors"].append(acc)
        out[name] = len(gltf["accessors"]) - 1
    return out


def instanced_path(out) -> Path:
    """``out.glb`` -> ``out.instanced.glb``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.instanced{out.suffix or '.glb'}")


def instanced_files(out, descriptor, thumbnails, source, options, settings, split_path) -> dict:
    """{path: bytes} of ``instanced_path(out)`` and, with ``options.write.split``,
    one file per LOD named by ``split_path(instanced_path(out), budget)``."""
    path = instanced_path(out)
    files = {path: instanced_glb_bytes(descriptor, thumbnails, source, options.instanced,
                                       settings=settings)}  # fmt: skip
    if options.write.split:
        for t in thumbnails:
            files[split_path(path, t.budget)] = instanced_glb_bytes(
                descriptor, thumbnails, source, options.instanced, [t.budget],
                store_descriptor=False)  # fmt: skip
    return files
