"""The renderer: headless pyrender turntables, posters and 2D fallbacks of glbs and sources.

``render(path, ...)`` is the entry point (``gltf_thumbs.render`` is this
function). ``draw`` renders views of one LOD, ``model`` reads a glb (or a
source model) into what ``draw`` needs, ``backend`` picks OSMesa or EGL,
``fallbacks`` chooses posters and writes contact sheets and animations.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .draw import Frame, RenderOptions, View, render_model, render_views, turntable_views
from .fallbacks import poster as _poster
from .fallbacks import write_fallbacks as _write
from .model import RenderLod, RenderModel, load_model

__all__ = ["Frame", "RenderLod", "RenderModel", "RenderOptions", "View", "load_model", "poster",
           "render", "render_model", "render_views", "turntable_views", "write_fallbacks"]  # fmt: skip


def render(path: str | Path, lod: int | str | None = None, frames: int = 12, size: int = 256,
           elevation: float = 20.0, background: str = "white", **options) -> list[np.ndarray]:  # fmt: skip
    """Turntable of one LOD of a glb (default scene = finest LOD) or of a source model.

    lod        : budget (7), scene name ('lod7') or None for the default scene
    frames     : views around the vertical (+Y) axis, frame 0 at ``azimuth``
    size       : output width and height in pixels
    elevation  : camera elevation, degrees
    background : 'white' -> (size, size, 3) uint8; 'transparent' -> (size, size, 4)
    options    : any other ``RenderOptions`` field (backend, azimuth, ...)

    Returns one uint8 array per frame.
    """
    opts = replace(RenderOptions(), frames=frames, size=size, elevation=elevation,
                   background=background, **options)  # fmt: skip
    model = load_model(path)
    return [f.image for f in render_model(model, lod, opts)]


def poster(path: str | Path, lod: int | str | None = None, **options) -> np.ndarray:
    """The poster of one LOD: see ``fallbacks.poster`` (options: RenderOptions fields)."""
    return _poster(path, lod, replace(RenderOptions(), **options))


def write_fallbacks(path: str | Path, out_dir: str | Path, lod=None, compare=None,
                    animation: str = "webp", **options):  # fmt: skip
    """Frames, poster, contact sheet, animation (and comparison) into ``out_dir``;
    see ``fallbacks.write_fallbacks`` (options: RenderOptions fields)."""
    return _write(path, out_dir, lod, replace(RenderOptions(), **options), compare, animation)
