"""The static gallery: one HTML page of turnable thumbnails of a folder of glbs.

``build_gallery(folder, out_html, options) -> Gallery`` reads the models from
``FOLDER/index.sqlite`` (a ``batch`` output: its ``done`` rows and posters)
or, without one, every ``*.glb`` under FOLDER but the ``--split`` and
``--instanced`` files beside a model's glb; a glb that cannot be read is reported and left out.
Per model: the summary (parts, sizes, LODs) and the framing box of the glb,
a poster (found beside the glb, else rendered), the 2D turntable strip (one
WebP of the default LOD's frames, found or rendered), the glb (its
``NAME.instanced.glb`` when there is one) as base64 in a classic script
(Chromium loads ``<script src>`` from file://, not fetch or modules), and its
manifest entry. Then the page: the template of web/ with
the manifest as JSON (``<``, ``>``, ``&`` escaped), the scripts copied
beside it and the drawing Worker's source as one string (a file:// page
starts a Worker from a blob URL only). The page works from ``file://`` or
any static server and fetches nothing from the network; every name and path
goes in as text, never as HTML. The 3D view starts at the poster's azimuth,
so the swap from poster to 3D does not jump. Where each piece is looked
for, the measured drawing modes and the rejected variants:
docs/decisions/gallery.md.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
import shutil
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from string import Template
from urllib.parse import quote

import numpy as np

from .. import __version__
from ..errors import InputError
from ..gltf.glb import read_glb, write_atomic
from ..gltf.instanced import instanced_path
from ..gltf.summary import summary
from ..options import GalleryOptions, RenderOptions

WEB = Path(__file__).resolve().parent / "web"
ASSETS = ("gallery.css", "gallery.js", "view.js", "glview.js", "worker.js",
          "vendor/three.bundle.js", "vendor/LICENSE.three.txt")  # fmt: skip
# files beside a model's glb that are not models of their own: --split and --instanced ones
SPLIT = re.compile(r"\.lod\d+\.glb$", re.IGNORECASE)
INSTANCED = re.compile(r"\.instanced(\.lod\d+)?\.glb$", re.IGNORECASE)
RENDER_AZIMUTH, RENDER_FRAMES = RenderOptions.azimuth, RenderOptions.frames


@dataclass
class Gallery:
    """What ``build_gallery`` wrote and what it left out."""

    html: Path
    models: int
    posters_rendered: int
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (path, reason)
    source: str = "folder"  # or "index.sqlite"


@dataclass
class _Entry:
    glb: Path
    name: str
    source_path: str | None = None
    poster: Path | None = None


def _rel(target: Path, start: Path) -> str:
    """A relative URL (percent-encoded: names may hold '#', '?', '<' or spaces)."""
    return quote(Path(os.path.relpath(target, start)).as_posix())


def _from_index(folder: Path, skipped: list) -> list[_Entry]:
    db = sqlite3.connect(f"file:{folder / 'index.sqlite'}?mode=ro", uri=True)
    try:
        rows = db.execute(
            "SELECT id, source, source_path, glb, status, error FROM models ORDER BY source"
        ).fetchall()
        posters = dict(db.execute("SELECT model, path FROM files WHERE kind = 'poster'").fetchall())
    except sqlite3.DatabaseError as exc:
        raise InputError(folder / "index.sqlite", f"cannot read the batch index: {exc}") from None
    finally:
        db.close()
    out = []
    for mid, source, source_path, glb, status, error in rows:
        if status != "done" or not glb:
            skipped.append((source, f"batch status {status}: {error or 'no glb'}"))
            continue
        poster = folder / posters[mid] if mid in posters else None
        out.append(_Entry(folder / glb, Path(source).name, source_path, poster))
    return out


def _from_folder(folder: Path) -> list[_Entry]:
    glbs = sorted(p for p in folder.rglob("*") if p.suffix.lower() == ".glb" and p.is_file())
    return [_Entry(p, p.name) for p in glbs
            if not SPLIT.search(p.name) and not INSTANCED.search(p.name)]  # fmt: skip


def _render_dirs(glb: Path) -> list[Path]:
    stem = glb.with_suffix("")
    return [Path(f"{stem}.render"), Path(f"{stem}_render"), stem]


def _find_poster(entry: _Entry) -> Path | None:
    if entry.poster is not None and entry.poster.is_file():
        return entry.poster
    for d in _render_dirs(entry.glb):
        if (d / "poster.png").is_file():
            return d / "poster.png"
    return None


def _poster_azimuth(poster: Path, default_lod: str | None) -> float:
    """The azimuth of the turntable frame the poster was saved from: its side file
    POSTER.json, else the render folder's frame with the same pixels, else frame 0's."""
    from PIL import Image

    side = poster.with_suffix(".json")
    if side.is_file():
        try:
            return float(json.loads(side.read_text())["azimuth"]) % 360.0
        except (ValueError, KeyError, TypeError):
            pass

    try:
        want = np.asarray(Image.open(poster))
    except OSError:
        return RENDER_AZIMUTH
    for sub in ([default_lod] if default_lod else []) + ["."]:
        frames = sorted((poster.parent / sub).glob("frame_*.png"))
        for k, f in enumerate(frames):
            try:
                with Image.open(f) as im:
                    if im.size != want.shape[1::-1] or not np.array_equal(np.asarray(im), want):
                        continue
            except OSError:
                continue
            return (RENDER_AZIMUTH + 360.0 * k / len(frames)) % 360.0
    return RENDER_AZIMUTH


def _render_turntable(glb: Path, opts: GalleryOptions):
    """The renderer's turntable frames of the default LOD (renderer.draw.render_model)."""
    from dataclasses import replace

    from ..renderer.draw import RenderOptions, render_model
    from ..renderer.model import load_model

    ropts = replace(RenderOptions(), size=opts.poster_size, elevation=opts.elevation)
    return render_model(load_model(glb), None, ropts)


def _find_frames(poster: Path | None, entry: _Entry, default_lod: str | None) -> list[Path]:
    """Turntable frames a ``render``/``batch --render`` already wrote (default LOD first)."""
    dirs = [poster.parent] if poster is not None else []
    dirs += [d for d in _render_dirs(entry.glb) if d not in dirs]
    for d in dirs:
        for sub in ([default_lod] if default_lod else []) + ["."]:
            frames = sorted((d / sub).glob("frame_*.png"))
            if len(frames) >= 2:
                return frames
    return []


def _write_sprite(images: list, out: Path, size: int) -> None:
    """One strip image: the frames side by side, ``size`` px each, lossy WebP."""
    from PIL import Image

    strip = Image.new("RGB", (size * len(images), size), (255, 255, 255))
    for k, im in enumerate(images):
        im = im if isinstance(im, Image.Image) else Image.fromarray(im)
        if im.mode == "RGBA":  # a transparent render: on the page's white
            bg = Image.new("RGB", im.size, (255, 255, 255))
            bg.paste(im, mask=im.getchannel("A"))
            im = bg
        strip.paste(im.convert("RGB").resize((size, size), Image.Resampling.LANCZOS), (k * size, 0))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.webp")
    strip.save(tmp, "WEBP", quality=82, method=4)
    os.replace(tmp, out)


def _sprite(entry: _Entry, poster: Path | None, frames, default_lod, out: Path,
            opts: GalleryOptions, say) -> dict | None:  # fmt: skip
    """Write the model's 2D turntable strip; its manifest entry, or None."""
    from PIL import Image

    if opts.sprite_size <= 0:
        return None
    images = None
    if frames is None:
        paths = _find_frames(poster, entry, default_lod)
        if paths:
            try:
                images = [Image.open(f) for f in paths]
                for im in images:
                    im.load()
            except OSError as exc:
                say(f"unreadable turntable frame beside {entry.glb}: {exc}")
                images = None
        if images is None and opts.render_missing:
            try:
                frames = _render_turntable(entry.glb, opts)
            except Exception as exc:  # no OpenGL here: no strip, the poster stays still
                say(f"no turntable strip for {entry.glb}: {type(exc).__name__}: {exc}")
                return None
    if images is None:
        if frames is None:
            return None
        images = [f.image for f in frames]
        elevation = frames[0].view.elevation
        azimuth = frames[0].view.azimuth
    else:  # frames written by the renderer with its defaults (frame 0 at 30 deg)
        elevation, azimuth = opts.elevation, RENDER_AZIMUTH
    _write_sprite(images, out, opts.sprite_size)
    return {"frames": len(images), "azimuth": azimuth, "elevation": elevation,
            "size": opts.sprite_size, "lod": default_lod}  # fmt: skip


def _render_poster(glb: Path, out: Path, opts: GalleryOptions):
    """Write the poster write_fallbacks would write; returns (azimuth, frames)."""
    from PIL import Image

    from ..renderer.fallbacks import choose_poster

    frames = _render_turntable(glb, opts)
    best = choose_poster(frames)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.png")
    Image.fromarray(frames[best].image).save(tmp, optimize=True)
    os.replace(tmp, out)
    view = frames[best].view
    write_atomic(out.with_suffix(".json"),
                 json.dumps({"azimuth": view.azimuth, "elevation": view.elevation}).encode())  # fmt: skip
    return view.azimuth, frames


def _manifest_json(manifest: dict) -> str:
    text = json.dumps(manifest, separators=(",", ":"), ensure_ascii=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


WORKERS = {  # file in OUT_files/web -> the scripts it holds as one string, for a blob-URL Worker
    "worker-src.js": ("view.js", "glview.js", "worker.js"),  # plain WebGL 2, the default
    "worker-three-src.js": ("vendor/three.bundle.js", "view.js", "worker.js"),  # ?renderer=three
}


def _worker_source(scripts: tuple[str, ...]) -> bytes:
    """A classic script setting ``window.GTWorkerSource`` to ``scripts`` joined (see the header)."""
    text = "\n".join((WEB / a).read_text("utf-8") for a in scripts)
    return ("window.GTWorkerSource = " + json.dumps(text) + ";\n").encode("utf-8")


def _three_revision() -> str:
    head = (WEB / "vendor" / "three.bundle.js").read_text("utf-8", errors="replace")[:300]
    m = re.search(r"three@0\.(\d+)", head)
    return m.group(1) if m else "?"


def build_gallery(folder: str | os.PathLike, out_html: str | os.PathLike,
                  options: GalleryOptions = GalleryOptions(), log=None) -> Gallery:  # fmt: skip
    """Write ``out_html`` and ``<stem>_files/`` for the glbs of ``folder`` (see header).

    log : called with one line per poster rendered or file skipped (or None)
    """
    folder, out_html = Path(folder), Path(out_html)
    _check(folder, out_html)
    say = log or (lambda _line: None)
    skipped: list[tuple[str, str]] = []
    use_index = (folder / "index.sqlite").is_file()
    entries = _from_index(folder, skipped) if use_index else _from_folder(folder)
    files = out_html.parent / f"{out_html.stem}_files"
    models, rendered = [], 0
    for entry in entries:
        model, made_poster = _model(entry, f"m{len(models):04d}", files, out_html.parent,
                                    use_index, options, skipped, say)  # fmt: skip
        if model is not None:
            models.append(model)
            rendered += made_poster
    if not models:
        where = " in index.sqlite" if use_index else " files in this folder"
        raise InputError(folder, "no readable gltf-thumbs glb" + where)
    title = options.title or folder.resolve().name or "gallery"
    _write_page(out_html, files, models, title, options)
    return Gallery(
        out_html, len(models), rendered, skipped, "index.sqlite" if use_index else "folder"
    )


def _check(folder: Path, out_html: Path) -> None:
    if not folder.is_dir():
        raise InputError(folder, "not a folder")
    if out_html.suffix.lower() not in (".html", ".htm"):
        raise InputError(out_html, "the gallery page must end in .html")
    missing = [a for a in ASSETS if not (WEB / a).is_file()]
    if missing:
        raise InputError(
            WEB, f"the package is missing {', '.join(missing)} (scripts/vendor_three.sh)"
        )


def _poster_of(entry: _Entry, default: str | None, made: Path, options: GalleryOptions, say):
    """(poster, its azimuth, the turntable if rendered here, whether one was rendered)."""
    poster = _find_poster(entry)
    if poster is not None:
        return poster, _poster_azimuth(poster, default), None, False
    if not options.render_missing:
        return None, RENDER_AZIMUTH, None, False
    try:
        azimuth, frames = _render_poster(entry.glb, made, options)
    except Exception as exc:  # no OpenGL here: the page shows 3D only
        say(f"no poster for {entry.glb}: {type(exc).__name__}: {exc}")
        return None, RENDER_AZIMUTH, None, False
    say(f"rendered poster {made}")
    return made, azimuth, frames, True


def _model(entry: _Entry, mid: str, files: Path, base: Path, use_index: bool,
           options: GalleryOptions, skipped: list, say) -> tuple[dict | None, bool]:  # fmt: skip
    """Write one model's poster, strip and data script; (its manifest entry, poster rendered)."""
    try:
        info = summary(entry.glb)
        bounds = read_glb(entry.glb).gltf["extras"]["gltf_thumbs"]["bounds"]
    except InputError as exc:
        skipped.append((str(entry.glb), exc.reason))
        say(f"skipped {entry.glb}: {exc.reason}")
        return None, False
    except (KeyError, TypeError):
        skipped.append((str(entry.glb), "no extras.gltf_thumbs.bounds"))
        return None, False
    lods = sorted(info["lods"], key=lambda l: -(l["budget"] or 0))  # noqa: E741 (finest first)
    default = info["default_scene"] or (lods[0]["name"] if lods else None)
    made = files / "posters" / f"{mid}.png"
    poster, azimuth, frames, rendered = _poster_of(entry, default, made, options, say)
    strip = files / "sprites" / f"{mid}.webp"
    sprite = _sprite(entry, poster, frames, default, strip, options, say)
    if sprite is not None:
        sprite["src"] = _rel(strip, base)
    src = entry.source_path or str(entry.glb.parent / info["source"].get("name", ""))
    src_file = Path(src) if src and Path(src).is_file() else None
    data = files / "models" / f"{mid}.js"
    drawn = instanced_path(entry.glb)  # the page draws NAME.instanced.glb when present
    drawn = drawn if drawn.is_file() else entry.glb
    b64 = base64.b64encode(drawn.read_bytes()).decode("ascii")
    write_atomic(data, f'GTGallery.data("{mid}","{b64}");\n'.encode("ascii"))
    return {
        "id": mid,
        "name": entry.name if use_index else (info["source"].get("name") or entry.name),
        "glb": _rel(entry.glb, base),
        "data": _rel(data, base),
        "bytes": info["bytes"],
        "parts": info["parts"],
        "source_name": info["source"].get("name") or entry.name,
        "source_href": _rel(src_file, base) if src_file else None,
        "poster": _rel(poster, base) if poster else None,
        "azimuth": azimuth,
        "elevation": options.elevation,
        "sprite": sprite,
        "bounds": bounds,
        "default_lod": default,
        "lods": [{k: l[k] for k in ("name", "budget", "cylinders", "triangles", "geometry_bytes")}
                 for l in lods],  # noqa: E741
    }, rendered  # fmt: skip


def _write_page(out_html: Path, files: Path, models: list[dict], title: str,
                options: GalleryOptions) -> None:  # fmt: skip
    """The scripts beside the page, the worker sources, then the page with its manifest."""
    base = out_html.parent
    for a in ASSETS:
        dst = files / "web" / Path(a).name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(WEB / a, dst)
    for name, scripts in WORKERS.items():
        write_atomic(files / "web" / name, _worker_source(scripts))
    budgets = sorted({l["budget"] for m in models for l in m["lods"] if l["budget"] is not None})  # noqa: E741
    manifest = {"title": title, "version": __version__, "all_lods": [f"lod{b}" for b in budgets],
                "assets": _rel(files / "web", base), "models": models}  # fmt: skip
    page = Template((WEB / "gallery.html").read_text("utf-8")).substitute(
        title=html.escape(title),
        version=html.escape(__version__),
        assets=html.escape(_rel(files / "web", base)),
        three=_three_revision(),
        manifest=_manifest_json(manifest),
    )
    body = (' class="gt-compact"' if options.compact else "") + (
        f' style="--gt-cell: {int(options.cell)}px"' if options.cell != GalleryOptions.cell else ""
    )
    page = page.replace("<body>", f"<body{body}>", 1)
    write_atomic(out_html, page.encode("utf-8"))
