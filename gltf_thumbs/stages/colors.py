"""Source colours: one linear RGB colour per face, and per part by area.

Public: ``face_colors(geometry, gltf) -> (m, 3) float32 | None`` (called by
``load`` for each trimesh geometry), ``point_colors`` (the same at given
surface points), ``part_colors(mesh, decomposition)``, ``srgb_to_linear``,
``linear_to_srgb`` and ``lab`` (CIE L*a*b* for colour differences).

What a viewer shows on a face, averaged over the face: the base colour
texture sampled at points spread over the face's UV triangle (more points
on faces that cover more texels, 200 k samples a model at most beyond one
a face), times the glTF base colour factor; else the vertex colours' mean;
else the material's colour. Images and OBJ/MTL colours are sRGB, glTF
factors and COLOR_0 are linear (the glTF spec); everything is averaged in
linear light. A source with no colour of its own (no material, or a plain
white one with no texture) gives None, and the thumbnail keeps the palette.
Decisions and the colour error measured: docs/decisions/load.md.
"""

from __future__ import annotations

import numpy as np

_TEXTURE_SAMPLES = 200_000  # extra texture samples per model, spread by texel area


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB in 0..1 -> linear (IEC 61966-2-1)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


_LINEAR = srgb_to_linear(np.arange(256) / 255.0)  # sRGB byte -> linear


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def face_colors(geom, gltf: bool, seed: int = 0) -> np.ndarray | None:
    """(m, 3) float32 linear RGB per face of a trimesh geometry, or None."""
    look = _look(geom, gltf)
    if look is None:
        return None
    faces = np.asarray(geom.faces)
    m = len(faces)
    counts = np.ones(m, np.int64)
    if look[0] == "texture":  # more samples where a face covers more texels
        uv = look[1][faces]
        e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        texels = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) * look[2][:, :, 0].size
        if texels.sum() > 0:
            extra = max(0, _TEXTURE_SAMPLES - m)
            counts += np.floor(texels / texels.sum() * extra).astype(np.int64)
    owner = np.repeat(np.arange(m), counts)
    bary = np.random.default_rng(seed).dirichlet((1.0, 1.0, 1.0), len(owner))
    first = np.zeros(m, np.int64)
    first[1:] = np.cumsum(counts)[:-1]
    bary[first] = 1.0 / 3.0  # every face's first sample is its centroid
    lin = _colors_at(look, faces, owner, bary)
    out = np.stack([np.bincount(owner, weights=lin[:, c], minlength=m) for c in range(3)], 1)
    return (out / counts[:, None]).astype(np.float32)


def point_colors(geom, gltf: bool, face_index: np.ndarray, bary: np.ndarray) -> np.ndarray | None:
    """(k, 3) linear RGB a viewer shows at points (face, barycentric (k, 3)), or None."""
    look = _look(geom, gltf)
    return None if look is None else _colors_at(look, np.asarray(geom.faces), face_index, bary)


def _look(geom, gltf: bool):
    """What colours a geometry: ("vertex", (n, 3) linear), ("face", (m, 3) linear),
    ("texture", uv (n, 2), image (h, w, 3) sRGB uint8, factor), ("flat", factor) or None."""
    visual = geom.visual
    kind = getattr(visual, "kind", None)
    if kind == "vertex":
        rgb = np.asarray(visual.vertex_colors, np.float64)[:, :3] / 255.0
        return ("vertex", rgb if gltf else srgb_to_linear(rgb))
    if kind == "face":
        return ("face", srgb_to_linear(np.asarray(visual.face_colors, np.float64)[:, :3] / 255.0))
    material = getattr(visual, "material", None)
    if kind != "texture" or material is None:
        return None
    pbr = hasattr(material, "baseColorTexture")  # glTF, COLLADA, 3MF: linear factors
    if pbr:
        image = material.baseColorTexture
        given = getattr(material, "baseColorFactor", None)
        factor = np.ones(3) if given is None else np.asarray(given, np.float64)[:3] / 255.0
    else:  # OBJ/MTL: the texture alone where there is one, else Kd (sRGB)
        image = getattr(material, "image", None)
        diffuse = getattr(material, "diffuse", None)
        factor = np.ones(3)
        if image is None and diffuse is not None:
            factor = srgb_to_linear(np.asarray(diffuse, np.float64)[:3] / 255.0)
    uv = getattr(visual, "uv", None)
    if image is not None and uv is not None and len(uv) == len(geom.vertices):
        # the sRGB bytes; made linear only where sampled (_LINEAR, a table of
        # the 256 values: a 2048 x 2048 image in linear floats took 0.25 s)
        pixels = np.asarray(image.convert("RGB"), np.uint8)
        return ("texture", np.asarray(uv, np.float64), pixels, factor)
    if pbr and np.allclose(factor, 1.0):
        return None  # a plain white glTF material: no colour of its own
    return ("flat", factor)


def _colors_at(look, faces: np.ndarray, owner: np.ndarray, bary: np.ndarray) -> np.ndarray:
    kind = look[0]
    if kind == "vertex":
        return np.einsum("kj,kjc->kc", bary, look[1][faces[owner]])
    if kind == "face":
        return look[1][owner]
    if kind == "flat":
        return np.tile(look[1], (len(owner), 1))
    _, uv, pixels, factor = look
    t = np.einsum("kj,kjc->kc", bary, uv[faces[owner]])
    h, w = pixels.shape[:2]
    x = np.floor((t[:, 0] % 1.0) * w).astype(np.int64).clip(0, w - 1)
    y = np.floor((1.0 - t[:, 1] % 1.0) * h).astype(np.int64).clip(0, h - 1)  # v points up
    return _LINEAR[pixels[y, x]] * factor


def lab(srgb: np.ndarray) -> np.ndarray:
    """sRGB in 0..1 (..., 3) -> CIE L*a*b* (D65), for colour differences (CIE76)."""
    lin = srgb_to_linear(srgb)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1
    )


def part_colors(mesh, decomposition) -> np.ndarray | None:
    """(n_parts, 3) float32 linear RGB: each part's faces' colours by area."""
    if mesh.face_colors is None:
        return None
    tri = mesh.vertices[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    labels = decomposition.face_labels
    n = decomposition.n_parts
    weight = np.bincount(labels, weights=area, minlength=n)
    out = np.stack(
        [np.bincount(labels, weights=area * mesh.face_colors[:, c], minlength=n) for c in range(3)],
        axis=1,
    )
    return (out / np.maximum(weight, 1e-300)[:, None]).astype(np.float32)
