"""The static gallery: one HTML page of turnable thumbnails of a folder of glbs.

Public entry point: ``build_gallery(folder, out_html, options) -> Gallery``.
The page (template and scripts in gltf_thumbs/gallery/web/) works from ``file://``
and from any static server; nothing is fetched from the network at view time.

What is read, in order:
- ``FOLDER/index.sqlite`` when present (written by ``gltf-thumbs batch``,
  gltf_thumbs/index.py, schema 1): the ``models`` rows with
  ``status = 'done'`` (``source``, ``source_path``, ``glb``, ``glb_bytes``,
  ``parts``) in ``source`` order, and each model's poster from ``files``
  (``kind = 'poster'``); ``glb`` and ``files.path`` are relative to FOLDER.
  Failed rows are counted and listed in the command's output, not shown.
- otherwise every ``*.glb`` under FOLDER (recursively, sorted), except the
  per-LOD ``NAME.lod<N>.glb`` files of ``convert --split``.
For every glb, ``inspect.summary`` gives parts, sizes, LODs and triangles,
and the root ``extras.gltf_thumbs.bounds`` the framing box (the renderer's).
A glb that cannot be read is reported and left out; the page still builds.

Posters (the 2D image that shows until the 3D view has loaded, and stays
without WebGL): from the index, else ``NAME.render/poster.png``,
``NAME_render/poster.png`` or ``NAME/poster.png`` beside the glb; else the
gallery renders one (render.render_model over the default LOD's turntable and
render_2d.choose_poster: the poster ``write_fallbacks`` would write, without
its other files) into ``OUT_files/posters/``. The 3D view starts at the
poster's azimuth, so the swap from poster to 3D does not jump: the azimuth
is read from ``POSTER.json`` beside it when there is one (``{"azimuth": A,
"elevation": E}``, which the gallery writes beside the posters it renders),
else the poster's frame is found by matching its pixels against the render folder's frames
(``write_fallbacks`` saves the same array to both; not the bytes, which it
compresses differently), else azimuth 30 (the renderer's frame 0) is assumed.

2D turntable strips (turnable before the 3D view is up, and without WebGL):
per model one WebP, ``OUT_files/sprites/ID.webp``, the default LOD's
turntable frames side by side (``sprite_size`` = 128 px each, lossy q 82,
~10 KB a model; ``--strip 0`` writes none). The frames are those a
``render``/``batch --render`` wrote beside the poster or the glb
(``DIR/<default LOD>/frame_NN.png``, or ``DIR/frame_NN.png``), assumed at the
renderer's defaults (frame k at azimuth 30 + 360 k / frames, elevation 20);
else the turntable the gallery renders for a missing poster (one render for
both); else, with ``render_missing``, a turntable rendered for the strip
alone. Manifest: ``sprite = {src, frames, azimuth, elevation, size, lod}``.
The page shows frame k as the view of azimuth ``azimuth + 360 k / frames``,
the 3D view's convention, so the 3D view takes over at the same angle.

Output: ``OUT.html`` plus ``OUT_files/`` (``web/`` = three.js bundle, its
licence and our scripts, copied from the package, and ``worker-src.js``,
view.js + glview.js + worker.js as one JavaScript string (40 KB), from which
the page starts its drawing Worker through a blob URL, since a file:// page
cannot start a worker from a file; ``worker-three-src.js`` the same with
three.js instead of glview.js (650 KB, ``?renderer=three``);
``sprites/``; ``models/ID.js`` = each
glb as base64 in a classic script, because Chromium refuses fetch, XHR and
ES modules from file:// but not ``<script src>``). Base64 costs a third more
bytes than the glb (about 45 KB a model); it was chosen over one big inline
page so models load in parallel and the page's HTML stays small.

Drawing (gltf_thumbs/gallery/web/gallery.js has the details): one WebGL context for
the page, since browsers cap contexts at ~16. Two ways were built and
measured with ``make bench-gallery`` (100 models, every cell on screen in a
1984 x 2900 window, headless Chromium on SwiftShader, 3 interleaved repeats,
load average ~7 on 2 cores): "scissor" (one window-sized canvas behind the
page, a viewport per cell) was ready in 11.7 s median, 8.9 s of browser CPU,
993 MB PSS, 571 ms from a mouse move to the turned cell redrawn; "blit" (one
cell-sized offscreen canvas, each cell copied into its own 2D canvas) in
5.6 s, 6.1 s CPU, 720 MB, 303 ms; the posters-only page (no WebGL) decodes
its posters in 1.8 s with 1.75 s CPU and 650 MB. "blit" is the default
(``?mode=scissor`` keeps the other). Where the time goes (CDP profile, load
3): ~2.3 s is WebGL starting on SwiftShader (getContext, getExtension, the
first setSize, the first program check), a fixed cost whatever N; parsing,
merging and drawing 100 models are ~0.4 s of JavaScript. WebGL starting on
the page's thread also held back the posters (3 models: posters at 1.66 s
with WebGL, 0.29 s without). So the default is now mode "worker": the same
blit drawing in a Worker (web/worker.js, OffscreenCanvas per cell), started
from worker-src.js at once, the models' scripts loaded after the 2D strips.
``bench/bench_gallery.py --sizes 10,100 --repeats 3`` (load 2.8 -> 3.5;
"answered" = a mouse drag sent as soon as every cell is turnable, until the
cell shows the turned view, page clock): 100 models, worker: posters 2.0 s,
turnable 2.1 s, drag answered 2.7 s (2D strip), all in 3D 3.4 s, 786 MB
PSS; main-thread blit: posters 1.5 s, turnable 2.6 s, answered 5.2 s (3D;
the page answers nothing while WebGL starts), 3D 4.7 s, 806 MB; no WebGL
(posters and strips only): posters 1.4 s, turnable 1.7 s, answered 1.9 s,
726 MB. 10 models, worker: answered 0.95 s, 3D 1.4 s. Rerun of the same
command on the final code (load 1.1 -> 4.6): 100 worker answered 2.5 s, 3D
3.1 s, 799 MB; main-thread blit answered 5.3 s, 3D 4.1 s, 818 MB; no WebGL
answered 2.9 s (this run's noise: it was 1.9 s before), 690 MB. A second run (load
1.6 -> 5.2) also tried starting the worker only after the strips were
decoded: turnable 2.0 s but answered 3.7 s (the page busy with the worker's
650 KB script and the canvases just then) against 2.9 s starting at once.
The 2 s target for 100 is met by the page without WebGL (1.9 s) but not
with it on this 2-core machine: SwiftShader starting up takes CPU from the
page's image decoding (posters 2.0 s against 1.4 s).
Since then the page shows the strip's frame at the poster's azimuth as the
poster (one image per model, decoded once; the manifest's ``poster`` only with
``?posterimg`` or without a strip). Same command, ``--sizes 100``, two runs,
strip-poster vs separate poster image: load 2.3 -> 3.0: turnable 1.35 vs
1.92 s, answered 2.31 vs 2.55 s, 3D 3.1 vs 2.9 s; load 1.3 -> 3.1: turnable
2.12 vs 2.27 s, answered 2.64 vs 2.65 s, 3D 3.0 vs 3.5 s. Starting the worker
after the posters were decoded: answered 2.58 s, 3D 3.43 s (slower; not kept).
The 2 s target with WebGL is still not met (answered 2.3-2.6 s).
Then the worker's three.js was replaced by web/glview.js: plain WebGL 2, a
reader of our glbs through generic accessors (strips, KHR_mesh_quantization,
the shared vertex accessors glb.py now writes) and three.js' shading, checked
against three.js pixel by pixel (tests/test_gallery.py: worst IoU 0.983,
mean 0.8 / 255); worker-src.js is 40 KB instead of 650 KB (``?renderer=three``
keeps three.js). ``bench/bench_gallery.py --sizes 10,100 --repeats 3`` (load
6.2 -> 4.7; "screen" = the probe drag's turned image on screen, the second
animation frame after its paint), 100 models, glview vs three.js worker vs
no WebGL: turnable 1.88 / 2.18 / 1.60 s, drag on screen 2.57 / 2.88 / 2.46 s
(runs 2.1-4.0 s), all in 3D 2.84 / 4.04 s, reloaded 2.65 / 2.35 s, drag
during use 174 / 303 / 170 ms, browser CPU 5.4 / 6.1 / 3.9 s, PSS 829 / 834
/ 669 MB; 10 models: on screen 0.82 s, 3D 1.11 s. The same command on 100
only (load 2.9 -> 5.6): on screen 4.11 / 4.15 / 3.05 s, 3D 4.43 / 4.20 s,
reloaded 2.23 / 2.95 s, CPU 5.3 / 5.5 / 3.3 s, PSS 714 / 768 / 738 MB.
``--sizes 100 --repeats 5 --quick`` (load 3.1 -> 6.7): on screen 4.30 /
4.13 / 3.77 s, 3D 4.09 / 4.53 s, CPU 5.9 / 6.3 / 4.2 s, PSS 790 / 787 MB.
So: 3D sooner in two runs of three (by 10-30%), less browser CPU in all
three (3-11%), drags on screen no sooner or later beyond the noise;
the 2 s target is not met on this machine while others' benchmarks load it
(load 3-7): the page without WebGL, a floor for any page, answers at 2.5-3 s
itself. Why (bench/profile_gallery.py, CDP traces): on SwiftShader the GPU
process composites every frame of the 1984 x 2900 window the bench needs
(150-250 ms idle, up to 1 s while 100 strips upload and WebGL starts:
SkiaOutputSurfaceImplOnGpu::SwapBuffers), input waits for frames, and the
page's main thread is mostly idle after the cells are built. Tried and
measured, not kept (gallery.js' header): the worker reading its pixels back
into software canvases, the worker started after the strips, GPU 2D canvases,
a separate 128 px poster image, 10 models per data script.

``--compact`` (GalleryOptions.compact, ``body.gt-compact``): a one-line caption
(the name) under each view, the LOD buttons, sizes and links in a box shown
on hover or keyboard focus, so 100 cells of ``--cell 115`` fit a 1920 x 1080
window (15 x 7), all on screen without the 1984 x 2700 window the bench
needed before. ``bench/bench_gallery.py --sizes 10,100 --repeats 3 --variants
nowebgl`` (tables per window: "tall" = index.html, --cell 150, every cell on
screen in 1984 x 2698; 1920x1080 = fit.html, --compact --cell 115), load 0.9
-> 3.5, 100 models: tall: drag on screen 1.73 s (runs 1.42-1.97), all in 3D
2.04 s, CPU 3.7 s, PSS 965 MB (no WebGL: 1.69 s, 658 MB); 1920 x 1080: on
screen 1.50 s (1.34-1.50), all in 3D 1.76 s, CPU 3.1 s, PSS 696 MB (no WebGL:
1.36 s, 647 MB). A second run, 1920 x 1080 only (load 2.2): on screen 1.43 s
(1.40-1.62), 3D 1.85 s, 804 MB. So the 2 s target is met on a quiet machine,
in both windows for the first drag and in the realistic window for all-3D;
under load 3-7 (earlier runs above) it is not. Tried, not kept: the worker
drawing every cell into one grid-sized canvas (one compositing layer instead
of 100, ``drawImage`` from the WebGL canvas): on screen 2.16 s vs 1.43 s, 3D
2.92 vs 1.85 s, CPU 5.2 vs 3.3 s (the 2D copy of a 1900 x 900 canvas per
frame costs more than the layers saved). An idle page draws no frames:
``bench/profile_gallery.py fit.html --window 1920x1080 --idle 3`` counted 1
Display::DrawAndSwap and 0 BeginMainFrame in the 3 s after ready (ready at
1.46 s in that trace).

Escaping: the manifest is JSON inside ``<script type="application/json">``
with ``<``, ``>`` and ``&`` written as \\u escapes (so a name cannot close the
script element), the title goes through ``html.escape``, and the page puts
every name and path in with textContent, never innerHTML.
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
ASSETS = (
    "gallery.css",
    "gallery.js",
    "view.js",
    "glview.js",
    "worker.js",
    "vendor/three.bundle.js",
    "vendor/LICENSE.three.txt",
)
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
    """The azimuth of the turntable frame the poster was saved from (see header)."""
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
    """The renderer's turntable frames of the default LOD (render.render_model)."""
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
    if not folder.is_dir():
        raise InputError(folder, "not a folder")
    if out_html.suffix.lower() not in (".html", ".htm"):
        raise InputError(out_html, "the gallery page must end in .html")
    missing = [a for a in ASSETS if not (WEB / a).is_file()]
    if missing:
        raise InputError(
            WEB, f"the package is missing {', '.join(missing)} (scripts/vendor_three.sh)"
        )
    say = log or (lambda _line: None)
    skipped: list[tuple[str, str]] = []
    use_index = (folder / "index.sqlite").is_file()
    entries = _from_index(folder, skipped) if use_index else _from_folder(folder)
    base = out_html.parent
    files = base / f"{out_html.stem}_files"
    models, rendered = [], 0
    for entry in entries:
        try:
            info = summary(entry.glb)
            bounds = read_glb(entry.glb).gltf["extras"]["gltf_thumbs"]["bounds"]
        except InputError as exc:
            skipped.append((str(entry.glb), exc.reason))
            say(f"skipped {entry.glb}: {exc.reason}")
            continue
        except (KeyError, TypeError):
            skipped.append((str(entry.glb), "no extras.gltf_thumbs.bounds"))
            continue
        mid = f"m{len(models):04d}"
        lods = sorted(info["lods"], key=lambda l: -(l["budget"] or 0))  # noqa: E741 (finest first)
        default = info["default_scene"] or (lods[0]["name"] if lods else None)
        poster = _find_poster(entry)
        frames = None  # the turntable, when the gallery renders it here
        if poster is not None:
            azimuth = _poster_azimuth(poster, default)
        elif options.render_missing:
            poster = files / "posters" / f"{mid}.png"
            try:
                azimuth, frames = _render_poster(entry.glb, poster, options)
            except Exception as exc:  # no OpenGL here: the page shows 3D only
                say(f"no poster for {entry.glb}: {type(exc).__name__}: {exc}")
                poster, azimuth = None, RENDER_AZIMUTH
            else:
                rendered += 1
                say(f"rendered poster {poster}")
        else:
            azimuth = RENDER_AZIMUTH
        sprite = _sprite(entry, poster, frames, default, files / "sprites" / f"{mid}.webp",
                         options, say)  # fmt: skip
        if sprite is not None:
            sprite["src"] = _rel(files / "sprites" / f"{mid}.webp", base)
        src = entry.source_path or str(entry.glb.parent / info["source"].get("name", ""))
        src_file = Path(src) if src and Path(src).is_file() else None
        data = files / "models" / f"{mid}.js"
        drawn = instanced_path(entry.glb)  # the page draws NAME.instanced.glb when present
        drawn = drawn if drawn.is_file() else entry.glb
        b64 = base64.b64encode(drawn.read_bytes()).decode("ascii")
        write_atomic(data, f'GTGallery.data("{mid}","{b64}");\n'.encode("ascii"))
        models.append({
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
        })  # fmt: skip
    if not models:
        why = "no readable gltf-thumbs glb" + (
            " in index.sqlite" if use_index else " files in this folder"
        )
        raise InputError(folder, why)
    for a in ASSETS:
        dst = files / "web" / Path(a).name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(WEB / a, dst)
    for name, scripts in WORKERS.items():
        write_atomic(files / "web" / name, _worker_source(scripts))
    budgets = sorted({l["budget"] for m in models for l in m["lods"] if l["budget"] is not None})  # noqa: E741
    title = options.title or folder.resolve().name or "gallery"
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
        f' style="--gt-cell: {int(options.cell)}px"' if options.cell != 200 else ""
    )
    page = page.replace("<body>", f"<body{body}>", 1)
    write_atomic(out_html, page.encode("utf-8"))
    return Gallery(
        out_html, len(models), rendered, skipped, "index.sqlite" if use_index else "folder"
    )
