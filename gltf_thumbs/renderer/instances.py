"""EXT_mesh_gpu_instancing for the renderer: a node's instances as triangles.

Public: ``instance_transforms(node, read) -> (matrices (n, 4, 4), colours (n, 3)) | None``
and ``expand(parts, colours) -> list[RenderPart]``.

Each instance is the node's mesh drawn through ``T * R * S`` of its
TRANSLATION, ROTATION (a unit quaternion) and SCALE, applied before the
node's world transform; its ``_COLOR_0`` (RGB, linear) multiplies the
material's base colour, as three.js' ``InstancedMesh.instanceColor`` does.
Instances of one colour are merged into one ``RenderPart`` (one colour a
part in our files), so the renderer draws a few parts, not one per
d-cylinder.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..gltf.rotation import rotation_matrix

EXTENSION = "EXT_mesh_gpu_instancing"


def instance_transforms(node: dict, read) -> tuple[np.ndarray, np.ndarray] | None:
    """The (n, 4, 4) instance matrices and (n, 3) colours of ``node``, or None.

    ``read(accessor_index) -> array`` decodes an accessor (normalized
    integers as floats).
    """
    ext = (node.get("extensions") or {}).get(EXTENSION)
    if not isinstance(ext, dict) or not ext.get("attributes"):
        return None
    attrs = {k: np.asarray(read(v), np.float64) for k, v in ext["attributes"].items()}
    n = len(next(iter(attrs.values())))
    if any(len(a) != n for a in attrs.values()):
        raise ValueError("instance attributes of different counts")
    t = attrs.get("TRANSLATION", np.zeros((n, 3))).reshape(n, 3)
    q = attrs.get("ROTATION", np.tile([0.0, 0, 0, 1], (n, 1))).reshape(n, 4)
    s = attrs.get("SCALE", np.ones((n, 3))).reshape(n, 3)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    r = rotation_matrix(q)
    m = np.tile(np.eye(4), (n, 1, 1))
    m[:, :3, :3] = r * s[:, None, :]
    m[:, :3, 3] = t
    colours = attrs.get("_COLOR_0", np.ones((n, 3)))[:, :3].reshape(n, 3)
    return m, colours


def expand(parts: list, colours: np.ndarray) -> list:
    """Instance parts (one ``RenderPart`` per instance, in order) merged by colour.

    ``colours`` (n, 3) multiply each part's colour; parts of one colour are
    concatenated into one.
    """
    groups: dict[bytes, list] = {}
    for part, c in zip(parts, colours):
        rgba = part.color * np.append(c, 1.0).astype(np.float32)
        groups.setdefault(np.round(rgba, 4).tobytes(), []).append(replace(part, color=rgba))
    out = []
    for group in groups.values():
        offsets = np.cumsum([0] + [len(p.positions) for p in group[:-1]])
        normals = None if any(p.normals is None for p in group) else np.concatenate(
            [p.normals for p in group])  # fmt: skip
        out.append(replace(group[0], name=group[0].name.split("#")[0],
                           positions=np.concatenate([p.positions for p in group]), normals=normals,
                           faces=np.concatenate([p.faces + o for p, o in zip(group, offsets)]).astype(np.uint32)))  # fmt: skip
    return out
