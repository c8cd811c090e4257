"""2D fallbacks for asset systems that show no 3D: poster, contact sheet, animation.

``write_fallbacks(path, out_dir)`` is the one call: it renders the turntable of
every LOD of a glb (and of a source model given as ``compare``, with the same
camera), and writes the frames, a poster, a contact sheet, an animated
turntable and (with ``compare``) a side-by-side image.

Poster measure: among the turntable frames of the shown LOD, the view with the
largest ``visible parts + silhouette share`` (a part is visible when it covers
at least 0.1% of the image, at least 4 pixels): a view that shows one more
part always wins, and among views that show as many parts the largest
silhouette wins. The frames are rendered anyway, so choosing costs no extra
render (docs/decisions/renderer.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .draw import Frame, RenderOptions, render_model
from .model import RenderModel, load_model

ANIMATIONS = ("webp", "gif")


def poster_score(frame: Frame, min_share: float = 0.001) -> float:
    """visible parts + silhouette share of one frame (see the module header)."""
    ids = frame.part_ids
    counts = (
        np.bincount(ids[ids >= 0].ravel().astype(np.int64)) if np.any(ids >= 0) else np.zeros(0)
    )
    visible = int(np.sum(counts >= max(4, min_share * ids.size)))
    return visible + float(np.mean(ids >= 0))


def choose_poster(frames: list[Frame]) -> int:
    """Index of the best frame by ``poster_score`` (first one on ties)."""
    scores = [poster_score(f) for f in frames]
    return int(np.argmax(scores))


def _to_rgb(image: np.ndarray, background=(255, 255, 255)) -> np.ndarray:
    if image.shape[2] == 3:
        return image
    a = image[..., 3:4].astype(np.float32) / 255.0
    out = image[..., :3] * a + np.asarray(background, np.float32) * (1 - a)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def contact_sheet(rows: list[tuple[str, list[np.ndarray]]], cell: int = 128) -> np.ndarray:
    """One image: a row per LOD (label at the left), a column per frame.

    rows : (label, frames) with frames (s, s, 3|4) uint8; RGBA is put on white.
    Returns (rows * cell, label_w + columns * cell, 3) uint8.
    """
    from PIL import Image, ImageDraw, ImageFont

    label_w = 64
    font = ImageFont.load_default(size=max(10, cell // 9))
    ncol = max(len(frames) for _, frames in rows)
    sheet = Image.new("RGB", (label_w + ncol * cell, len(rows) * cell), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for r, (label, frames) in enumerate(rows):
        draw.text((6, r * cell + cell // 2), label, fill=(60, 60, 60), font=font, anchor="lm")
        for c, frame in enumerate(frames):
            im = Image.fromarray(_to_rgb(frame))
            if im.size != (cell, cell):
                im = im.resize((cell, cell), Image.Resampling.LANCZOS)
            sheet.paste(im, (label_w + c * cell, r * cell))
        if r:
            draw.line([(0, r * cell), (sheet.width, r * cell)], fill=(225, 225, 225))
    return np.asarray(sheet)


def save_animation(frames: list[np.ndarray], path: str | Path, fps: float = 8.0) -> Path:
    """Animated WebP (keeps alpha) or GIF (RGBA is put on white), by the suffix."""
    from PIL import Image

    path = Path(path)
    kind = path.suffix.lower().lstrip(".")
    if kind not in ANIMATIONS:
        raise ValueError(f"animation must end in one of {ANIMATIONS}: {path}")
    duration = int(round(1000.0 / fps))
    if kind == "gif":
        ims = [Image.fromarray(_to_rgb(f)).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
               for f in frames]  # fmt: skip
        ims[0].save(path, save_all=True, append_images=ims[1:], duration=duration, loop=0,
                    disposal=2, optimize=False)  # fmt: skip
    else:
        ims = [Image.fromarray(f) for f in frames]
        ims[0].save(path, save_all=True, append_images=ims[1:], duration=duration, loop=0,
                    quality=88, method=4)  # fmt: skip
    return path


def poster(path: str | Path, lod=None, opts: RenderOptions = RenderOptions()) -> np.ndarray:
    """The poster image of one LOD (default scene) of a file: the best of its
    ``opts.frames`` turntable views by ``poster_score``."""
    frames = render_model(load_model(path), lod, opts)
    return frames[choose_poster(frames)].image


@dataclass(frozen=True)
class Fallbacks:
    """What ``write_fallbacks`` wrote, and which view the poster is."""

    frames: dict[str, list[Path]]  # LOD name (or 'source') -> frame PNGs
    poster: Path
    poster_frame: int
    contact: Path
    animation: Path
    compare: Path | None


def _save(image: np.ndarray, path: Path, optimize: bool = True) -> Path:
    """PNG; ``optimize`` costs ~33 ms a 256 px frame against ~9 ms for 4% fewer bytes,
    so the turntable frames are written without it, posters and sheets with it."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path, optimize=optimize)
    return path


def write_fallbacks(path: str | Path | RenderModel, out_dir: str | Path, lod=None,
                    opts: RenderOptions = RenderOptions(), compare: str | Path | None = None,
                    animation: str = "webp", sheet_cell: int = 128) -> Fallbacks:  # fmt: skip
    """Render and write turntables, poster, contact sheet and animation (see header).

    lod     : the LOD for frames, poster and animation (None: default scene);
              the contact sheet always shows every LOD
    compare : a source model rendered with the same framing (the glb's bounds)
    """
    model = path if isinstance(path, RenderModel) else load_model(path)
    out = Path(out_dir)
    shown = model.lod(lod)
    rendered = {l.name: render_model(model, l.name, opts) for l in model.lods}  # noqa: E741
    source_frames = None
    if compare is not None:
        src = load_model(compare)
        src = replace(src, bounds=model.bounds)  # the thumbnail's framing
        source_frames = render_model(src, None, opts)
    written: dict[str, list[Path]] = {}
    names = [shown.name] if lod is not None else [l.name for l in model.lods]  # noqa: E741
    groups = [(n, rendered[n]) for n in names]
    if source_frames is not None:
        groups.append(("source", source_frames))
    for name, frames in groups:
        written[name] = [
            _save(f.image, out / name / f"frame_{k:02d}.png", optimize=False)
            for k, f in enumerate(frames)
        ]
    best = choose_poster(rendered[shown.name])
    poster = _save(rendered[shown.name][best].image, out / "poster.png")
    rows = [("source", [f.image for f in source_frames])] if source_frames else []
    rows += [(l.name, [f.image for f in rendered[l.name]]) for l in model.lods]  # noqa: E741
    contact = _save(contact_sheet(rows, sheet_cell), out / "contact.png")
    anim = save_animation([f.image for f in rendered[shown.name]], out / f"turntable.{animation}")
    cmp_path = None
    if source_frames is not None:
        side = [_to_rgb(source_frames[best].image)]
        side += [_to_rgb(rendered[l.name][best].image) for l in model.lods]  # noqa: E741
        cmp_path = _save(np.hstack(side), out / "compare.png")
    return Fallbacks(written, poster, best, contact, anim, cmp_path)
