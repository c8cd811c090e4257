"""Rendering of one LOD: camera, lights, outlines, supersampling (pyrender).

``render_views(lod, bounds, views, opts)`` renders any list of ``View`` of one
``RenderLod`` and returns ``Frame`` objects: the image ((size, size, 3) uint8,
RGBA with a transparent background) and a per-pixel part index (the poster
measure in fallbacks.py uses it). ``render_model`` is the turntable of a
loaded model; ``gltf_thumbs.render`` (renderer/__init__.py) the one call.

Method: a perspective camera at one distance for every frame, every LOD and
the source (the smallest at which the source's bounding box fits the image
at every azimuth), turning around the model's vertical axis (+Y, or ``up``)
with the lights turning along; all parts of a LOD merged into one lit draw
call with per-vertex colours; a second, unlit pass coloured by part index,
from which a dark outline is drawn where the visible part changes or the
depth jumps; 2x2 supersampling, box-filtered (OSMesa has no MSAA). Why each,
with the timings: docs/decisions/renderer.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..options import RenderOptions
from . import backend as render_backend
from .model import RenderLod, RenderModel

BACKGROUNDS = ("white", "transparent")


@dataclass(frozen=True)
class View:
    azimuth: float  # degrees, 0 = camera on +Z looking toward -Z
    elevation: float  # degrees above the horizon


@dataclass(frozen=True)
class Frame:
    """One rendered view.

    image    : (s, s, 3) uint8 RGB, or (s, s, 4) RGBA when transparent
    part_ids : (s, s) int16, index into the LOD's parts of the visible part
               at each pixel's centre sample, -1 for background
    """

    view: View
    image: np.ndarray
    part_ids: np.ndarray


def turntable_views(frames: int, elevation: float, azimuth: float = 30.0) -> list[View]:
    if frames < 1:
        raise ValueError("frames must be at least 1")
    return [View((azimuth + 360.0 * k / frames) % 360.0, elevation) for k in range(frames)]


# rotation taking the model's vertical axis to +Y (and, for +z, the model's -y to +z:
# a Z-up model's front, -Y in Blender's convention, faces azimuth 0)
UP_AXES = {
    "+y": np.eye(3),
    "-y": np.diag([1.0, -1.0, -1.0]),
    "+z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
    "+x": np.array([[0, -1.0, 0], [1.0, 0, 0], [0, 0, 1.0]]),
    "-x": np.array([[0, 1.0, 0], [-1.0, 0, 0], [0, 0, 1.0]]),
}


def _basis(view: View, up: str = "+y") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera right, up and back (toward the camera) unit vectors, model frame."""
    if up not in UP_AXES:
        raise ValueError(f"up must be one of {', '.join(UP_AXES)}")
    a, e = np.radians(view.azimuth), np.radians(view.elevation)
    back = np.array([np.sin(a) * np.cos(e), np.sin(e), np.cos(a) * np.cos(e)])
    right = np.array([np.cos(a), 0.0, -np.sin(a)])
    r = UP_AXES[up].T  # Y-up frame -> model frame
    return r @ right, r @ np.cross(back, right), r @ back


def camera_distance(bounds: np.ndarray, elevation: float, opts: RenderOptions) -> float:
    """Distance from the box centre at which the box fits every azimuth (see header)."""
    bounds = np.asarray(bounds, np.float64)
    center = bounds.mean(axis=0)
    corners = np.array([[bounds[i, 0], bounds[j, 1], bounds[k, 2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)]) - center  # fmt: skip
    t = np.tan(np.radians(opts.yfov) / 2) * (1.0 - opts.margin)
    d = 0.0
    for az in np.arange(0.0, 360.0, 5.0):
        right, up, back = _basis(View(az, elevation), opts.up)
        x, y, z = corners @ right, corners @ up, corners @ back
        d = max(d, float(np.max(z + np.maximum(np.abs(x), np.abs(y)) / t)))
    return max(d, 1e-6)


def camera_pose(bounds: np.ndarray, view: View, distance: float, up: str = "+y") -> np.ndarray:
    """(4, 4) camera-to-world matrix (pyrender looks down the camera's -Z)."""
    center = np.asarray(bounds, np.float64).mean(axis=0)
    right, up, back = _basis(view, up)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = right, up, back
    pose[:3, 3] = center + distance * back
    return pose


def _light_pose(cam_pose: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """A directional light turned (yaw right, pitch down, degrees) from the view axis."""
    cy, sy = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    cp, sp = np.cos(np.radians(pitch)), np.sin(np.radians(pitch))
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])
    pose = cam_pose.copy()
    pose[:3, :3] = cam_pose[:3, :3] @ ry @ rx
    return pose


class _LodScene:
    """A pyrender scene of one LOD: one merged lit mesh, and the same triangles
    again with part-index colours, drawn unlit (FLAT) for the part-index image."""

    def __init__(self, lod: RenderLod, bounds: np.ndarray, opts: RenderOptions):
        import pyrender

        self.pyrender = pyrender
        bg = [1.0, 1.0, 1.0, 1.0] if opts.background == "white" else [0.0, 0.0, 0.0, 0.0]
        self.scene = pyrender.Scene(bg_color=bg, ambient_light=[opts.ambient] * 3)
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0],
            metallicFactor=opts.metallic,
            roughnessFactor=opts.roughness,
            doubleSided=True,  # open source models (teapot) show their inside
        )
        pos, nrm, col, ids, idx = [], [], [], [], []
        offset = 0
        for k, part in enumerate(lod.parts):
            p, n, f = part.positions, part.normals, part.faces
            if n is None:  # flat shading: one vertex per corner
                p = p[f.reshape(-1)]
                tri = p.reshape(-1, 3, 3)
                fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-12)
                n = np.repeat(fn, 3, axis=0).astype(np.float32)
                f = np.arange(len(p), dtype=np.uint32).reshape(-1, 3)
            pos.append(p)
            nrm.append(n)
            col.append(np.broadcast_to(part.color, (len(p), 4)))
            ids.append(np.broadcast_to(_id_color(k), (len(p), 4)))
            idx.append(f + offset)
            offset += len(p)
        positions = np.concatenate(pos).astype(np.float32)
        indices = np.concatenate(idx).astype(np.uint32)
        merged = pyrender.Primitive(
            positions=positions,
            normals=np.concatenate(nrm).astype(np.float32),
            color_0=np.concatenate(col).astype(np.float32),
            indices=indices,
            material=material,
        )
        self.lit_mesh = pyrender.Mesh([merged])
        self.scene.add(self.lit_mesh)
        # FLAT shading writes base colour x vertex colour, exactly: k + 1 in R (low
        # byte) and G (high byte). One draw call; pyrender's SEG mode needs one
        # node (one draw) per part, 13 ms a frame for 20 parts against ~5 ms.
        id_material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0] * 4, doubleSided=True
        )
        self.id_mesh = pyrender.Mesh([pyrender.Primitive(
            positions=positions, color_0=np.concatenate(ids), indices=indices, material=id_material
        )])  # fmt: skip
        self.scene.add(self.id_mesh)
        b = np.asarray(bounds, np.float64)
        self.radius = 0.5 * float(np.linalg.norm(b[1] - b[0])) or 1.0
        self.camera = pyrender.PerspectiveCamera(yfov=np.radians(opts.yfov), aspectRatio=1.0)
        self.cam_node = self.scene.add(self.camera)
        self.key = self.scene.add(pyrender.DirectionalLight(intensity=opts.key_light))
        self.fill = self.scene.add(pyrender.DirectionalLight(intensity=opts.fill_light))

    def place(self, pose: np.ndarray, distance: float) -> None:
        self.camera.znear = max(distance - 1.8 * self.radius, distance * 1e-3)
        self.camera.zfar = distance + 1.8 * self.radius
        self.scene.set_pose(self.cam_node, pose)
        self.scene.set_pose(self.key, _light_pose(pose, -35.0, 35.0))
        self.scene.set_pose(self.fill, _light_pose(pose, 50.0, 10.0))

    def draw(self, ctx: render_backend.Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(color (h, w, 3) uint8, depth (h, w) float32, ids (h, w) int16)."""
        flags = self.pyrender.RenderFlags
        self.lit_mesh.is_visible, self.id_mesh.is_visible = False, True
        seg, _ = ctx.render(self.scene, flags.FLAT | flags.SKIP_CULL_FACES, depth=False)
        self.lit_mesh.is_visible, self.id_mesh.is_visible = True, False
        color, depth = ctx.render(self.scene, flags.NONE)
        return color, depth, _decode_ids(seg, depth)


def _id_color(k: int) -> np.ndarray:
    """(4,) float32 vertex colour that FLAT shading writes as bytes (k+1) % 256, (k+1) // 256."""
    return np.array([((k + 1) & 255) / 255.0, (((k + 1) >> 8) & 255) / 255.0, 0.0, 1.0], np.float32)


def _decode_ids(seg: np.ndarray, depth: np.ndarray) -> np.ndarray:
    ids = seg[..., 0].astype(np.int16) + (seg[..., 1].astype(np.int16) << 8) - 1
    ids[depth <= 0] = -1
    return ids


def _edges(ids: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels on a change of part or a jump in depth (> 3% of it)."""
    e = np.zeros(ids.shape, bool)
    for a, b in (((slice(1, None), slice(None)), (slice(None, -1), slice(None))),
                 ((slice(None), slice(1, None)), (slice(None), slice(None, -1)))):  # fmt: skip
        d1, d2 = depth[a], depth[b]
        diff = ids[a] != ids[b]
        diff |= np.abs(d1 - d2) > 0.03 * np.maximum(d1, d2)
        e[a] |= diff
        e[b] |= diff
    return e & (ids >= 0)


def _box(a: np.ndarray, s: int) -> np.ndarray:
    """Sum of each s x s block of a (H, W, C) float32 array (strided adds: 5x
    faster than reshape().mean() at 512 px)."""
    out = a[0::s, 0::s].copy()
    for i in range(s):
        for j in range(s):
            if i or j:
                out += a[i::s, j::s]
    return out


def _finish(color, depth, ids, opts: RenderOptions) -> tuple[np.ndarray, np.ndarray]:
    """Outline, downsample and (for transparent output) add alpha."""
    s = opts.supersample
    rgb = color.astype(np.float32)
    if opts.outline > 0:
        rgb[_edges(ids, depth)] *= 1.0 - opts.outline
    ids_out = ids[s // 2 :: s, s // 2 :: s].copy()
    if opts.background == "transparent":
        mask = (ids >= 0).astype(np.float32)[..., None]
        cov = _box(mask, s)
        num = _box(rgb * mask, s)
        out = np.concatenate([num / np.maximum(cov, 1e-6), 255.0 * cov / (s * s)], axis=2)
    else:
        out = _box(rgb, s) * (1.0 / (s * s))
    return np.clip(out + 0.5, 0, 255).astype(np.uint8), ids_out


def render_views(lod: RenderLod, bounds: np.ndarray, views: list[View],
                 opts: RenderOptions = RenderOptions()) -> list[Frame]:  # fmt: skip
    """Render ``views`` of one LOD framed by ``bounds`` ((2, 3), source frame)."""
    if opts.background not in BACKGROUNDS:
        raise ValueError(f"background must be one of {BACKGROUNDS}")
    px = opts.size * opts.supersample
    ctx = render_backend.context(opts.backend, px, px)
    scene = _LodScene(lod, bounds, opts)
    distances: dict[float, float] = {}
    frames = []
    for view in views:
        if view.elevation not in distances:
            distances[view.elevation] = camera_distance(bounds, view.elevation, opts)
        d = distances[view.elevation]
        scene.place(camera_pose(bounds, view, d, opts.up), d)
        color, depth, ids = scene.draw(ctx)
        image, ids_out = _finish(color, depth, ids, opts)
        frames.append(Frame(view, image, ids_out))
    return frames


def render_model(model: RenderModel, lod=None, opts: RenderOptions = RenderOptions(),
                 views: list[View] | None = None) -> list[Frame]:  # fmt: skip
    """Turntable (or ``views``) of one LOD of a loaded model."""
    if views is None:
        views = turntable_views(opts.frames, opts.elevation, opts.azimuth)
    return render_views(model.lod(lod), model.bounds, views, opts)
