"""Read what the renderer draws: every LOD scene of a glb, or a source model.

A glb is read through ``gltf.container`` (chunks, accessors, strips), not
trimesh: ``trimesh.load(..., force='scene')`` places only the default
scene's nodes in its scene graph (checked with trimesh 5.2, see
tests/test_render.py), and the converter writes one scene per LOD. Node
transforms (matrix or TRS) are applied; each triangle primitive (list,
strip or fan) becomes one ``RenderPart`` with its material's
``baseColorFactor`` (textures are ignored: thumbnails have none).

Source models (OBJ, OFF, PLY, STL, ...) are loaded with trimesh as one mesh
(every piece concatenated) and drawn in one neutral clay colour; a closed
mesh wound inward (negative volume) is turned outward first.

Framing bounds come from the glTF root ``extras.gltf_thumbs.bounds`` (the
source model's bounding box) when present, so every LOD and the source get the
same camera; otherwise from the geometry of all scenes together.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..gltf.container import Accessors, read_gltf, triangles
from ..options import EXTRAS_KEY
from .instances import expand, instance_transforms

SOURCE_COLOR = (0.72, 0.70, 0.66, 1.0)  # clay, linear RGBA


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


def _load_gltf(path: Path) -> RenderModel:
    gltf, blob = read_gltf(path)
    scenes = gltf.get("scenes") or []
    if not scenes:
        raise InputError(path, "the file holds no scene")
    reader = Accessors(gltf, blob, path)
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
        parts.sort(key=lambda part: _part_order(part.name))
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


def _collect(
    gltf: dict, reader: Accessors, index: int, parent: np.ndarray, out: list, depth=0, named=None
):
    """Append the parts of node ``index`` and its children; a node without a name
    takes its parent's (``named``)."""
    if depth > 64:
        raise InputError(reader.path, "node hierarchy deeper than 64 (a cycle?)")
    try:
        node = gltf["nodes"][index]
    except (KeyError, IndexError, TypeError):
        raise InputError(reader.path, f"scene refers to a missing node {index}") from None
    world = parent @ _node_matrix(node)
    if node.get("mesh") is not None:
        try:
            inst = instance_transforms(node, reader.read)
        except ValueError as exc:
            raise InputError(reader.path, f"node {index}: {exc}") from None
        worlds = [world] if inst is None else [world @ m for m in inst[0]]
        mesh = gltf["meshes"][node["mesh"]]
        prims = mesh.get("primitives") or []
        for k, prim in enumerate(prims):
            if prim.get("mode", 4) not in (4, 5, 6) or "POSITION" not in prim.get("attributes", {}):
                continue  # lines and points are not drawn
            name = node.get("name") or named or mesh.get("name") or f"node{index}"
            for sub, idx in _pieces(reader, prim, name, "" if len(prims) == 1 else f"#{k}"):
                drawn = [_part(gltf, reader, sub, prim, w, idx) for w in worlds]
                out.extend(drawn if inst is None else expand(drawn, inst[1]))
    for child in node.get("children") or []:
        _collect(gltf, reader, child, world, out, depth + 1, node.get("name") or named)


def _pieces(
    reader: Accessors, prim: dict, name: str, suffix: str
) -> list[tuple[str, np.ndarray | None]]:
    """(name, indices or None: the primitive's own) of each part a primitive draws.

    Our baked files join the strips of several parts in one primitive and list
    them in ``extras.parts`` as ``[part, first, count]`` (gltf/layout.py): each
    becomes a part of its own, ``<node name>/partNN``. Other files: the primitive
    (``<node name><suffix>``, the suffix ``#k`` when the mesh has several).
    """
    ranges = (
        (prim.get("extras") or {}).get("parts") if isinstance(prim.get("extras"), dict) else None
    )
    if not ranges or prim.get("indices") is None:
        return [(name + suffix, None)]
    idx = reader.read(prim["indices"]).astype(np.uint32).reshape(-1)
    try:
        return [(f"{name}/part{int(p):02d}", idx[int(a) : int(a) + int(n)]) for p, a, n in ranges]
    except (TypeError, ValueError):
        raise InputError(
            reader.path, f"{name}: extras.parts is not [[part, first, count], ...]"
        ) from None


def _part_order(name: str) -> tuple[int, str]:
    """Sort key: the parts of a LOD by part number (``.../partNN``), others as read."""
    m = re.search(r"/part(\d+)$", name)
    return (int(m.group(1)), name) if m else (-1, "")


def _part(
    gltf: dict, reader: Accessors, name: str, prim: dict, world: np.ndarray, idx=None
) -> RenderPart:
    """One primitive (or the indices ``idx`` of it) as a RenderPart in the world frame."""
    attrs = prim["attributes"]
    pos = reader.read(attrs["POSITION"]).astype(np.float64)
    pos = pos @ world[:3, :3].T + world[:3, 3]
    normals = None
    if "NORMAL" in attrs:
        nrm = reader.read(attrs["NORMAL"]).astype(np.float64)
        nrm = nrm @ np.linalg.inv(world[:3, :3])  # inverse transpose, row vectors
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        normals = nrm.astype(np.float32)
    if idx is None and prim.get("indices") is not None:
        idx = reader.read(prim["indices"]).astype(np.uint32).reshape(-1)
    elif idx is None:
        idx = np.arange(len(pos), dtype=np.uint32)
    faces = triangles(idx, prim.get("mode", 4))
    if len(faces) and faces.max() >= len(pos):
        raise InputError(reader.path, f"{name}: index out of range")
    used, inverse = np.unique(faces, return_inverse=True)
    if len(faces) and len(used) < len(pos):
        # the primitive draws some of its accessor's vertices (our files: an
        # accessor serves several parts, or every LOD of a part): keep those
        faces = inverse.reshape(-1, 3).astype(np.uint32)
        pos = pos[used]
        normals = normals[used] if normals is not None else None
    if np.linalg.det(world[:3, :3]) < 0:
        faces = faces[:, ::-1].copy()
    color = np.ones(4, np.float32)
    if prim.get("material") is not None:
        pbr = gltf["materials"][prim["material"]].get("pbrMetallicRoughness") or {}
        if "baseColorFactor" in pbr:
            color = np.asarray(pbr["baseColorFactor"], np.float32)
    if "COLOR_0" in attrs and len(faces):
        # vertex colours (our baked files colour a part per vertex): one colour a part
        rgb = reader.read(attrs["COLOR_0"])[used][:, :3]
        color = color * np.append(rgb.mean(axis=0), 1).astype(np.float32)
    return RenderPart(name, pos.astype(np.float32), normals, faces, color)
