"""``inspect``: what a gltf-thumbs glb holds, read from the file alone.

Public: ``summary(path) -> dict`` (the ``--json`` output of ``gltf-thumbs
inspect``). Vertices of a LOD are the ones its strips use (every LOD of
our files indexes one shared vertex accessor); geometry bytes count those
vertices' attribute bytes and the index data the scene draws, so vertices
shared with other LODs count in each of them.
Triangles are the drawn ones (the degenerate joins of a strip do not count;
an instanced node's mesh counts once per instance, and the bytes of its
instance attributes count as geometry; ``instances`` is 0 in baked files).
"""

from __future__ import annotations

import os
import re

import numpy as np

from ..options import EXTRAS_KEY
from .container import COMPONENT_DTYPE, TYPE_WIDTH, triangles
from .glb import GlbContents, read_glb
from .instanced import EXTENSION as INSTANCING


def summary(path: str | os.PathLike) -> dict:
    contents = read_glb(path, require_descriptor=False)  # --split files have none
    gltf = contents.gltf
    desc = contents.descriptor
    by_budget = {t.budget: t for t in contents.thumbnails}
    lods = []
    for i, scene in enumerate(gltf.get("scenes", [])):
        budget = ((scene.get("extras") or {}).get(EXTRAS_KEY) or {}).get("budget")
        t = by_budget.get(budget)
        geometry = _scene_geometry(contents, scene)
        if budget is None and (m := re.fullmatch(r"lod(\d+)", scene.get("name", ""))):
            budget = int(m.group(1))  # an instanced --split file has no descriptors
        lods.append(
            {
                "name": scene.get("name", f"scene{i}"),
                "budget": budget,
                "cylinders": len(t.cylinders) if t else (geometry["instances"] or None),
                "parts_kept": list(t.parts_kept) if t else [],
                "parts_dropped": list(t.parts_dropped) if t else [],
                "error": t.error if t else float("nan"),
                **geometry,
            }
        )
    default = gltf.get("scene")
    return {
        "file": str(path),
        "bytes": contents.size,
        "version": contents.version or _scene_version(gltf),
        "source": contents.source,
        "parts": len(desc.parts) if desc else 0,
        "slices": sum(p.n_slices for p in desc.parts) if desc else 0,
        "default_scene": gltf["scenes"][default].get("name") if default is not None else None,
        "instanced": INSTANCING in gltf.get("extensionsUsed", []),
        "lods": lods,
    }


def _scene_geometry(contents: GlbContents, scene: dict) -> dict:
    """Vertices, triangles and geometry bytes that ``scene`` draws."""
    gltf = contents.gltf
    n_triangles = nbytes = 0
    used: dict[tuple, set] = {}  # vertex attributes -> the indices drawn from them
    instances = 0  # EXT_mesh_gpu_instancing: each draws its node's mesh once
    for node_index in _scene_nodes(gltf, scene):
        node = gltf["nodes"][node_index]
        if "mesh" not in node:
            continue
        copies, inst_bytes = _instancing(gltf, node)
        instances += copies if inst_bytes else 0
        nbytes += inst_bytes
        for prim in gltf["meshes"][node["mesh"]]["primitives"]:
            idx = gltf["accessors"][prim["indices"]]
            indices = contents.accessor(prim["indices"])
            used.setdefault(tuple(sorted(prim["attributes"].items())), set()).update(
                np.unique(indices).tolist()
            )
            nbytes += _accessor_bytes(idx)
            n_triangles += copies * len(triangles(indices, prim.get("mode", 4)))
    for attrs, v in used.items():
        nbytes += len(v) * sum(
            _accessor_bytes(gltf["accessors"][a]) // gltf["accessors"][a]["count"] for _, a in attrs
        )
    return {
        "vertices": sum(len(v) for v in used.values()),
        "triangles": n_triangles,
        "geometry_bytes": nbytes,
        "instances": instances,
    }


def _instancing(gltf: dict, node: dict) -> tuple[int, int]:
    """(copies drawn, bytes of the instance attributes) of a node: (1, 0) without
    EXT_mesh_gpu_instancing."""
    attrs = ((node.get("extensions") or {}).get(INSTANCING) or {}).get("attributes") or {}
    if not attrs:
        return 1, 0
    accs = [gltf["accessors"][a] for a in attrs.values()]
    return accs[0]["count"], sum(_accessor_bytes(a) for a in accs)


def _scene_version(gltf: dict) -> str | None:
    """The thumbnail descriptors' version (a --split file has no parts descriptor)."""
    for s in gltf.get("scenes", []):
        version = ((s.get("extras") or {}).get(EXTRAS_KEY) or {}).get("version")
        if version is not None:
            return version
    return None


def _scene_nodes(gltf: dict, scene: dict) -> list[int]:
    out, stack = [], list(scene.get("nodes", []))
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(gltf["nodes"][n].get("children", []))
    return out


def _accessor_bytes(acc: dict) -> int:
    return (
        acc["count"]
        * np.dtype(COMPONENT_DTYPE[acc["componentType"]]).itemsize
        * TYPE_WIDTH[acc["type"]]
    )
