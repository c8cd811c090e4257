"""The baked glb's geometry: vertex accessors, one mesh per LOD and box, joined strips.

Public: ``baked_geometry(gltf, blob, thumbs, parts, material_of, quantize,
colours, plan)`` fills ``gltf``'s nodes, meshes, accessors and the vertex
and index bufferViews of ``blob`` and returns each LOD's node (glb.py writes
the rest); ``box_plan``, ``plated``. Quantized, the parts are put in boxes
none wider than the widest part (``boxes``), int8 positions in each box's
254 steps under a node's translation and uniform scale (so no vertex is
coarser than the widest part's own step); a LOD is a node with one child
node and mesh per box (one box: the LOD node itself). A mesh's primitives
are one per material and vertex group, each its parts' strips joined by
degenerate triangles (every piece at an even position: its winding kept);
``extras.parts`` lists ``[part, first, count]``.
A vertex group may span boxes (each vertex in its box's frame).
With ``colours`` the parts' colours are COLOR_0 (one material, a primitive per
vertex group and box). A box holding a plate (``thin``: a tray, a coin,
whose thickness int8 gets wrong by a large share) is int16, the other boxes
int8; without a box plan every part is int16 in one box instead. The vertices
of all LODs are one interleaved bufferView per bit depth, an accessor set
per vertex group (< 256 vertices: one byte an index); identical index data
and meshes are stored once.
See docs/decisions/gltf.md.
"""

from __future__ import annotations

import numpy as np

from ..types import PartGeometry
from .codec import Blob
from .container import ARRAY_BUFFER, BYTE, ELEMENT_ARRAY_BUFFER, FLOAT, UBYTE
from .quantize import dequantization, f32, index_type, position_type, unit_i8, vertex_rows
from .quantize import quantize as quantize_positions
from .tube import join_strips

GROUP_JSON = 200  # bytes of JSON a POSITION + NORMAL accessor pair costs, about
# a plate, a part spanning at least THIN_SPAN of its box's width and thinner
# than THIN_STEPS of the box's int8 steps, puts its box in int16 (``thin``)
THIN_STEPS = 16
THIN_SPAN = 0.5


def baked_geometry(
    gltf: dict,
    blob: Blob,
    thumbs,
    parts: dict,
    material_of: dict,
    quantize: bool,
    colours=None,
    plan: list | None = None,
):
    """Append the vertex accessors and the nodes and meshes of every LOD of ``thumbs``;
    returns the LOD nodes. ``parts``: part -> PartGeometry (the vertices used only).

    ``colours``: part -> linear RGB, written as each vertex's COLOR_0: then every
    part has material 0 and the parts of a box can share a primitive; None:
    the parts' colours are their materials. Quantized, ``plan`` (the parts'
    ``box_plan``) puts positions in int8 in each box, int16 in a box holding
    a plate (``thin``); ``plan`` None puts them in int16 in one box (as
    precise as the boxes' int8 or more; fewer nodes and primitives: glb.py
    writes the layouts and keeps the smallest file)."""
    budgets = [t.budget for t in thumbs]
    geoms = [parts[p] for p in sorted(parts)]
    if quantize and plan is not None:  # int16 for a box holding a plate, int8 else
        in_boxes, bits = [box for box, _ in plan], [n for _, n in plan]
    else:
        in_boxes, bits = [geoms], [16]
    box_of = {g.part: b for b, box in enumerate(in_boxes) for g in box}
    dequant = [(*dequantization(np.concatenate([g.positions for g in box]), n), n)
               if quantize else None for box, n in zip(in_boxes, bits)]  # fmt: skip
    # a vertex group may span boxes of one bit depth (each vertex in its box's
    # frame: a primitive draws only its box's); with vertex colours a group
    # costs its own primitive in every LOD as well (~190 B each) and its
    # COLOR_0 accessor. Each bit depth is one interleaved view (one stride).
    unit = (lambda p: p) if colours else material_of.get
    cost = GROUP_JSON + (100 + 190 * len(budgets) if colours else 0)
    vertices = {}
    for n in sorted(set(bits)):
        members = [g for g in geoms if bits[box_of[g.part]] == n]
        groups = _vertex_groups(members, budgets, unit, cost)
        vertices.update(_vertex_accessors(gltf, blob, groups, box_of, dequant, colours))
    return _lod_nodes(gltf, blob, thumbs, parts, vertices, material_of, dequant)


def boxes(parts: list[PartGeometry]) -> list[list[PartGeometry]]:
    """``parts`` in boxes no wider (largest extent) than the widest part's box.

    Greedy, widest part first: a part joins the first box that stays within
    the width, else opens a new one. Most models need one to three.
    """
    if not parts:
        return []
    lo = {g.part: g.positions.min(axis=0) for g in parts}
    hi = {g.part: g.positions.max(axis=0) for g in parts}
    width = {p: float((hi[p] - lo[p]).max()) for p in lo}
    limit = max(width.values())
    out: list[list] = []  # [lo, hi, members]
    for g in sorted(parts, key=lambda g: (-width[g.part], g.part)):
        for box in out:
            a, b = np.minimum(box[0], lo[g.part]), np.maximum(box[1], hi[g.part])
            if float((b - a).max()) <= limit:
                box[0], box[1] = a, b
                box[2].append(g)
                break
        else:
            out.append([lo[g.part], hi[g.part], [g]])
    return [sorted(box[2], key=lambda g: g.part) for box in out]


def box_plan(parts: list[PartGeometry]) -> list[tuple[list[PartGeometry], int]]:
    """``parts`` in ``boxes``, each with its bit depth: 16 for a box holding a
    plate (``thin``), 8 for the others."""
    return [(box, 16 if thin(box) else 8) for box in boxes(parts)]


def plated(plan: list[tuple[list[PartGeometry], int]]) -> bool:
    """Whether a ``box_plan`` has several boxes, one holding a plate: then
    every part in int16 in one box is the other layout to try."""
    return len(plan) > 1 and any(n == 16 for _, n in plan)


def thin(box: list[PartGeometry]) -> bool:
    """Whether ``box`` holds a plate: a part that spans at least half the
    box's width (its vertices' greatest principal extent) and is thinner (the
    least) than THIN_STEPS of the box's int8 steps, so that int8 would get its
    thickness wrong by a large share (a 3.2 mm tray 356 mm wide is 2.3 steps)."""
    pos = np.concatenate([g.positions for g in box]).astype(np.float64)
    width = float(np.ptp(pos, axis=0).max())
    for g in box:
        p = g.positions.astype(np.float64)
        if len(p) < 3:
            continue
        p = p - p.mean(axis=0)
        extent = np.ptp(p @ np.linalg.svd(p, full_matrices=False)[2].T, axis=0)
        if extent[0] >= THIN_SPAN * width and extent[-1] < THIN_STEPS * width / 254:
            return True
    return False


def _vertex_groups(parts: list[PartGeometry], budgets: list[int], unit_of, group_json: int):
    """``parts`` split into groups that each get one POSITION + NORMAL accessor pair.

    The units (``unit_of(part)``) are the materials (the parts of one colour,
    drawn by one primitive per LOD when they share a group), or the parts with
    vertex colours. An index into a group of < 256 vertices takes one byte,
    else two; a group costs ``group_json`` bytes of JSON. The units with the
    most vertices get a group of their own one by one, and the split with the
    fewest estimated bytes wins.
    """

    def width(n: int) -> int:
        return np.dtype(index_type(n)[1]).itemsize

    units: dict[int, list[PartGeometry]] = {}
    for g in parts:
        units.setdefault(unit_of(g.part), []).append(g)
    size = {m: sum(len(g.positions) for g in u) for m, u in units.items()}
    count = {m: sum(len(g.indices[b]) for g in u for b in budgets if b in g.indices)
             for m, u in units.items()}  # fmt: skip
    order = sorted(units, key=lambda m: (-size[m], m))
    best, best_k = None, 0
    for k in range(len(order) + 1):
        own, rest = order[:k], order[k:]
        n_rest = sum(size[m] for m in rest)
        cost = group_json * (k + bool(rest))
        cost += sum(count[m] * width(size[m]) for m in own)
        cost += sum(count[m] for m in rest) * width(n_rest)
        if best is None or cost < best:
            best, best_k = cost, k
    groups = [[g for m in sorted(order[best_k:]) for g in units[m]]]
    groups += [units[m] for m in sorted(order[:best_k])]
    return [sorted(g, key=lambda g: g.part) for g in groups if g]


def _vertex_accessors(gltf, blob: Blob, groups: list, box_of: dict, dequant: list, colours=None):
    """One interleaved vertex bufferView; a POSITION + NORMAL (+ COLOR_0) accessor set per group.

    ``groups``: lists of parts; ``box_of``: part -> its box; ``dequant``: per box
    (translation, scale, bits), or None (float32); ``colours``: part -> RGB for
    COLOR_0 (RGBA uint8 normalized, alpha 1, 4 bytes a vertex). Returns part ->
    (box, attributes, first vertex in its group, index componentType, index dtype).
    """
    if not groups:
        return {}
    order = [g for group in groups for g in group]
    quantize = dequant[0] is not None
    normals = np.concatenate([g.normals for g in order])
    if quantize:
        values = np.concatenate([quantize_positions(g.positions, *dequant[box_of[g.part]])
                                 for g in order])  # fmt: skip
        rows, stride, normal_offset = vertex_rows(values, unit_i8(normals))
        pos_type, nrm_type, nrm_norm = position_type(values), BYTE, {"normalized": True}
        gltf["extensionsUsed"] = gltf["extensionsRequired"] = ["KHR_mesh_quantization"]
    else:
        values = np.concatenate([g.positions for g in order]).astype(np.float32)
        rows = np.concatenate([values, normals.astype(np.float32)], axis=1).view(np.uint8)
        stride, normal_offset = 24, 12
        pos_type, nrm_type, nrm_norm = FLOAT, FLOAT, {}
    if colours:
        rgb = [np.tile(np.round(np.asarray(colours[g.part]) * 255), (len(g.positions), 1))
               for g in order]  # fmt: skip
        rgba = np.full((len(rows), 4), 255, np.uint8)  # RGBA: trimesh exports only VEC4 colours
        rgba[:, :3] = np.concatenate(rgb)
        rows, colour_offset = np.concatenate([rows, rgba], axis=1), stride
        stride += 4
    view = blob.add(np.ascontiguousarray(rows), ARRAY_BUFFER)
    blob.views[view]["byteStride"] = stride
    out, start = {}, 0
    for group in groups:
        n = sum(len(g.positions) for g in group)
        v = values[start : start + n]
        lo, hi = v.min(axis=0).tolist(), v.max(axis=0).tolist()
        if not quantize:
            lo, hi = [f32(x) for x in lo], [f32(x) for x in hi]
        offset = {"byteOffset": start * stride} if start else {}
        attributes = {"POSITION": len(gltf["accessors"]), "NORMAL": len(gltf["accessors"]) + 1}
        gltf["accessors"].append({"bufferView": view, **offset, "componentType": pos_type,
                                  "count": n, "type": "VEC3", "min": lo, "max": hi})  # fmt: skip
        gltf["accessors"].append({"bufferView": view, "byteOffset": start * stride + normal_offset,
                                  "componentType": nrm_type, **nrm_norm, "count": n, "type": "VEC3"})  # fmt: skip
        if colours:
            attributes["COLOR_0"] = len(gltf["accessors"])
            gltf["accessors"].append({"bufferView": view, "byteOffset": start * stride + colour_offset,
                                      "componentType": UBYTE, "normalized": True, "count": n,
                                      "type": "VEC4"})  # fmt: skip
        first = 0
        for g in group:
            out[g.part] = (box_of[g.part], attributes, first, *index_type(n))
            first += len(g.positions)
        start += n
    return out


class _Indices:
    """The index bufferView under construction; identical index data is stored once."""

    def __init__(self, gltf: dict):
        self.gltf, self.chunks, self.size = gltf, [], 0
        self.pending: list[dict] = []
        self.index_of: dict[tuple, int] = {}

    def add(self, strip: np.ndarray, ctype: int, dtype) -> int:
        raw = strip.astype(dtype).tobytes()
        if (ctype, raw) not in self.index_of:
            pad = -self.size % np.dtype(dtype).itemsize  # offsets: multiples of the size
            self.chunks += [b"\x00" * pad, raw]
            self.size += pad
            acc = {"bufferView": -1, "byteOffset": self.size, "componentType": ctype,
                   "count": len(strip), "type": "SCALAR"}  # fmt: skip
            self.size += len(raw)
            self.gltf["accessors"].append(acc)
            self.pending.append(acc)
            self.index_of[(ctype, raw)] = len(self.gltf["accessors"]) - 1
        return self.index_of[(ctype, raw)]

    def close(self, blob: Blob) -> None:
        if self.chunks:
            view = blob.add(np.frombuffer(b"".join(self.chunks), np.uint8), ELEMENT_ARRAY_BUFFER)
            for acc in self.pending:
                acc["bufferView"] = view


def _lod_nodes(gltf, blob: Blob, thumbs, parts, vertices, material_of, dequant) -> list[int]:
    """Per LOD a node ``lod<budget>``: with one box its mesh, else a child node (the
    box's dequantization) and mesh per box; a primitive per (vertex group, material)."""
    indices = _Indices(gltf)
    mesh_of: dict[str, int] = {}
    nodes = []
    for t in thumbs:
        prims: dict[tuple, list[int]] = {}
        for p in sorted(t.parts_kept):
            b, attributes = vertices[p][:2]
            prims.setdefault((b, attributes["POSITION"], material_of[p]), []).append(p)
        meshes: dict[int, list] = {}
        for (b, _, material), members in prims.items():
            _, attributes, _, ctype, dtype = vertices[members[0]]
            strip, ranges = join_strips(
                [parts[p].indices[t.budget].astype(np.int64) + vertices[p][2] for p in members]
            )
            meshes.setdefault(b, []).append(
                {"attributes": attributes, "indices": indices.add(strip, ctype, dtype),
                 "material": material, "mode": 5,
                 "extras": {"parts": [[p, a, n] for p, (a, n) in zip(members, ranges)]}}
            )  # fmt: skip
        placed = []
        for b, primitives in meshes.items():
            key = repr(primitives)
            if key not in mesh_of:
                gltf["meshes"].append({"primitives": primitives})
                mesh_of[key] = len(gltf["meshes"]) - 1
            box = (
                {}
                if dequant[b] is None
                else {"translation": dequant[b][0], "scale": [dequant[b][1]] * 3}
            )
            placed.append({"mesh": mesh_of[key], **box})
        nodes.append(len(gltf["nodes"]))
        if len(dequant) == 1:
            gltf["nodes"].append({"name": t.name, **(placed[0] if placed else {})})
        else:
            gltf["nodes"].append(
                {
                    "name": t.name,
                    "children": list(range(nodes[-1] + 1, nodes[-1] + 1 + len(placed))),
                }
            )
            gltf["nodes"].extend(placed)
    indices.close(blob)
    return nodes
