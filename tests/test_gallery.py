"""The gallery page in headless Chromium: loads, turns, switches LOD, escapes names.

The library: generated models (the bundled example figure, a table, and a
model whose source is named ``<img src=x onerror=alert(1)>.obj``) plus up to
two small corpus models when ../shared/corpus is there. The page is opened
from file:// (and once over a loopback static server). Checks:

- every model is drawn in 3D with no console error, and each drawn cell's
  poster is hidden; without WebGL (``?nowebgl``) the posters stay;
- the first 3D frame shows the poster's view (silhouette IoU >= 0.85 between
  the cell and its poster; the poster has outlines and 2x supersampling);
- a mouse drag on one thumbnail turns that one only: its pixels change, the
  neighbour's do not, its new view matches our pyrender render at the new
  azimuth/elevation (silhouette IoU >= 0.9, and better than the old view's),
  and dragging back restores the first image;
- the LOD buttons (one model, and all models) switch what is drawn;
- before its 3D view is there (or without WebGL), a drag turns a cell's 2D
  turntable strip: the frame nearest the new azimuth shows (pixels change,
  the neighbour's do not, silhouette IoU >= 0.85 with pyrender at the
  frame's azimuth), and the 3D view, when it takes over (``?hold3d`` holds
  it back), starts at that frame's azimuth (IoU >= 0.85 with the 2D frame);
  the 2D comparisons at the strip's 128 px, masks at 246/255 (a lit white table top
  sits at 230-240: a lower cut splits it differently in the two renderers);
- the main-thread drawing (``?mode=blit``) still draws and turns;
- ``--compact``: shorter cells, a cell's details and LOD buttons on hover;
- a name with markup shows as text: no <img src=x> in the DOM, no dialog;
- ``gltf-thumbs gallery`` on bad input prints one line, exits 2, writes nothing;
- a ``batch --render`` folder is read through its index.sqlite and its posters.
Screenshots of a failing check go to tests/_failures/gallery/.
"""

from __future__ import annotations

import dataclasses
import functools
import http.server
import io
import json
import re
import subprocess
import sys
import threading
from pathlib import Path
from urllib.parse import unquote

import chromium
import numpy as np
import pytest
from helpers import CORPUS, ROOT

XSS = "<img src=x onerror=alert(1)>"
FAILURES = ROOT / "tests" / "_failures" / "gallery"
CLI = [sys.executable, "-m", "gltf_thumbs.cli"]


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    from test_viewers import _table_obj

    from gltf_thumbs import example
    from gltf_thumbs.pipeline import convert

    src = tmp_path_factory.mktemp("gallery_src")
    lib = tmp_path_factory.mktemp("gallery_lib")
    example.write_obj(str(src / "figure.obj"))
    _table_obj(src / "table.obj")
    (src / f"{XSS}.obj").write_bytes((src / "table.obj").read_bytes())
    sources = [src / "figure.obj", src / "table.obj", src / f"{XSS}.obj"]
    if (CORPUS / "index.json").is_file():
        entries = json.loads((CORPUS / "index.json").read_text())
        entries = entries if isinstance(entries, list) else entries.get("models", [])
        small = sorted((e for e in entries if str(e.get("path", e.get("file", ""))).startswith("psb/")),
                       key=lambda e: e.get("faces", 1e9))[:2]  # fmt: skip
        sources += [CORPUS / e.get("path", e.get("file")) for e in small]
    for s in sources:
        try:
            convert(s, lib / f"{s.stem}.glb", lods=(7, 20, 50))
        except Exception as exc:  # a corpus model the converter cannot do yet is not this test's
            if s.parent == src:
                raise
            print(f"gallery library: left out {s}: {exc}")
    proc = subprocess.run([*CLI, "gallery", str(lib), "-o", str(lib / "index.html")],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "posters rendered" in proc.stdout
    return lib


def _manifest(html_path: Path) -> dict:
    text = html_path.read_text()
    m = re.search(r'<script type="application/json" id="gt-manifest">(.*?)</script>', text, re.S)
    return json.loads(m.group(1))


@pytest.fixture(scope="module")
def browser():
    why = chromium.missing()
    if why:
        pytest.skip(why)
    with chromium.launch(viewport=(1000, 1400)) as (ctx, _):
        yield ctx


def _open(ctx, url: str):
    page = ctx.new_page()
    errors = chromium.watch_console(page)
    dialogs: list[str] = []
    page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
    page.goto(url)
    page.wait_for_function("document.documentElement.dataset.gtReady === '1'", timeout=60000)
    return page, errors, dialogs


def _shot(page, index: int) -> np.ndarray:
    from PIL import Image

    png = page.locator(".gt-view").nth(index).screenshot()
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)
    s = min(rgb.shape[:2])  # fractional CSS sizes round to s or s + 1 pixels
    return rgb[:s, :s]


def _inner(a: np.ndarray) -> np.ndarray:
    """Leave out a 3 px frame (the cell's rounded border shows in its corners)."""
    return a[3:-3, 3:-3]


def _mask(rgb: np.ndarray) -> np.ndarray:
    # the background is pure white; 246, not lower: a lit white table top sits at 230-240,
    # where our renderer and the browser differ by a few levels (235 split it: IoU 0.80-0.87)
    return np.any(rgb < 246, axis=2)


def _at(rgb: np.ndarray, size: int) -> np.ndarray:
    """``rgb`` resized to size x size: a 2D strip frame is compared at its own resolution
    (a 128 px frame upscaled blurs a table's thin legs out of an IoU at the cell's size)."""
    from PIL import Image

    img = Image.fromarray(np.clip(rgb, 0, 255).astype(np.uint8))
    return np.asarray(img.resize((size, size), Image.Resampling.LANCZOS)).astype(np.int16)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = _inner(a), _inner(b)
    return float((a & b).sum() / max((a | b).sum(), 1))


def _save(name: str, *images: np.ndarray) -> Path:
    from PIL import Image

    FAILURES.mkdir(parents=True, exist_ok=True)
    images = [np.repeat(np.atleast_3d(i), 3, axis=2) if np.atleast_3d(i).shape[2] == 1 else i
              for i in images]  # fmt: skip
    h = max(i.shape[0] for i in images)
    padded = [np.pad(i, ((0, h - i.shape[0]), (0, 0), (0, 0)), constant_values=255) for i in images]
    path = FAILURES / f"{name}.png"
    Image.fromarray(np.hstack(padded).astype(np.uint8)).save(path)
    return path


def _pyrender_mask(glb: Path, lod: str, az: float, el: float, size: int) -> np.ndarray:
    from gltf_thumbs.renderer import RenderOptions, View, load_model, render_views

    model = load_model(glb)
    opts = dataclasses.replace(RenderOptions(), size=size)
    # the same pixel test on both images (near-white lit parts fall out of both alike)
    return _mask(render_views(model.lod(lod), model.bounds, [View(az, el)], opts)[0].image)


@pytest.mark.browser
@pytest.mark.gl
def test_gallery_loads_turns_and_switches_lod(library, browser):
    page, errors, dialogs = _open(browser, (library / "index.html").as_uri())
    manifest = _manifest(library / "index.html")
    n = len(manifest["models"])
    st = page.evaluate("GTGallery.state")
    assert st["webgl"] and st["loaded"] == n and st["drawn"] == n and st["failed"] == 0, st
    hidden = page.evaluate("""[...document.querySelectorAll('.gt-poster')]
        .map((p) => getComputedStyle(p).visibility)""")
    assert hidden == ["hidden"] * n
    print(
        f"\ngallery of {n}: ready {st['readyMs']:.0f} ms after navigation, posters {st['postersMs']} ms"
    )

    m0 = manifest["models"][0]
    glb0 = library / unquote(m0["glb"])  # the manifest holds URLs
    side = json.loads((library / m0["poster"]).with_suffix(".json").read_text())
    assert side["azimuth"] == m0["azimuth"]  # the gallery rendered this poster and kept its view
    a, b = _shot(page, 0), _shot(page, 1)
    size = a.shape[1]
    # the first 3D frame is the poster's view
    from PIL import Image

    poster = (
        Image.open(library / m0["poster"])
        .convert("RGB")
        .resize((size, size), Image.Resampling.LANCZOS)
    )
    poster = np.asarray(poster).astype(np.int16)
    iou_poster = _iou(_mask(a), _mask(poster))
    if iou_poster < 0.85:
        pytest.fail(
            f"3D start view vs poster IoU {iou_poster:.3f}; see {_save('poster_vs_3d', a, poster)}"
        )

    # drag thumbnail 0 to the right by 120 px: azimuth -72 deg (0.6 deg/px), elevation unchanged
    box = page.locator(".gt-view").nth(0).bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    before = page.evaluate("GTGallery.cells()[0]")
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, 7):
        page.mouse.move(x + 20 * k, y)
    page.mouse.up()
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    after = page.evaluate("GTGallery.cells()[0]")
    assert abs(((before["az"] - after["az"]) % 360) - 72) < 1e-6 and after["el"] == before["el"]
    a2, b2 = _shot(page, 0), _shot(page, 1)
    changed = float(np.mean(np.any(np.abs(a2 - a) > 24, axis=2)))
    assert changed > 0.02, f"dragging did not change thumbnail 0 ({changed:.1%} of pixels)"
    assert np.abs(b2 - b).max() <= 2, "dragging thumbnail 0 changed thumbnail 1"
    want = _pyrender_mask(glb0, after["lod"], after["az"], after["el"], size)
    old = _pyrender_mask(glb0, before["lod"], before["az"], before["el"], size)
    iou_new, iou_old = _iou(_mask(a2), want), _iou(_mask(a2), old)
    if not (iou_new >= 0.9 and iou_new > iou_old):
        pytest.fail(f"turned view vs pyrender: IoU {iou_new:.3f} (old view {iou_old:.3f}); "
                    f"see {_save('drag', a, a2, 255 - want * 200)}")  # fmt: skip
    print(f"drag: {changed:.1%} of thumbnail 0 changed, neighbour unchanged, IoU with pyrender "
          f"at the new azimuth {iou_new:.3f} (old azimuth {iou_old:.3f}); poster IoU {iou_poster:.3f}")  # fmt: skip

    # drag back: the first image again
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, 7):
        page.mouse.move(x - 20 * k, y)  # the view holds the pointer past its edge
    page.mouse.up()
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    a3 = _shot(page, 0)
    assert np.abs(a3 - a).mean() < 0.5, "dragging back did not restore the view"

    # one model's LOD switch
    coarse = m0["lods"][-1]["name"]
    page.locator(".gt-cell").nth(0).locator(f'button.gt-lod[data-lod="{coarse}"]').click()
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    assert page.evaluate("GTGallery.cells()[0].lod") == coarse
    a4 = _shot(page, 0)
    lod_changed = float(np.mean(np.any(np.abs(a4 - a) > 24, axis=2)))
    assert lod_changed > 0.005, f"switching to {coarse} changed {lod_changed:.2%} of the pixels"
    info = page.locator(".gt-cell").nth(0).locator(".gt-info").text_content()
    assert f"{coarse}: {m0['lods'][-1]['cylinders']} d-cyl" in info
    want = _pyrender_mask(glb0, coarse, before["az"], before["el"], size)
    assert _iou(_mask(a4), want) >= 0.9
    # every model's LOD switch
    page.locator('#gt-bar button.gt-lod[data-lod="finest"]').click()
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    lods = [c["lod"] for c in page.evaluate("GTGallery.cells()")]
    assert lods == [m["lods"][0]["name"] for m in manifest["models"]]
    assert np.abs(_shot(page, 0) - a).mean() < 0.5
    print(f"lod: {coarse} changed {lod_changed:.1%} of thumbnail 0; 'finest' for all restored it")
    assert errors == [] and dialogs == [], (errors, dialogs)
    page.close()


@pytest.mark.browser
@pytest.mark.gl
def test_names_with_markup_show_as_text(library, browser):
    html_text = (library / "index.html").read_text()
    assert XSS not in html_text  # not even inside the manifest's JSON
    page, errors, dialogs = _open(browser, (library / "index.html").as_uri())
    names = page.locator(".gt-name").all_text_contents()
    assert f"{XSS}.obj" in names
    assert page.evaluate("document.querySelectorAll('img[src=\"x\"]').length") == 0
    assert page.evaluate("[...document.images].every((i) => !i.getAttribute('onerror'))")
    assert page.evaluate("GTGallery.state.failed") == 0
    assert dialogs == [] and errors == [], (dialogs, errors)
    page.close()


@pytest.mark.browser
@pytest.mark.gl
def test_posters_stay_without_webgl(library, browser):
    page, errors, _ = _open(browser, (library / "index.html").as_uri() + "?nowebgl")
    st = page.evaluate("GTGallery.state")
    assert not st["webgl"] and st["drawn"] == 0
    shown = page.evaluate("""[...document.querySelectorAll('.gt-poster')].map((p) =>
        p.complete && p.naturalWidth > 0 && getComputedStyle(p).visibility === 'visible')""")
    assert shown and all(shown)
    assert "3D off" in page.locator(".gt-status").text_content()
    assert errors == []
    page.close()


@pytest.mark.browser
@pytest.mark.gl
def test_gallery_over_a_static_server(library, browser):
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(library))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.RequestHandlerClass.log_message = lambda *a: None
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        page, errors, _ = _open(browser, f"http://127.0.0.1:{server.server_port}/index.html")
        st = page.evaluate("GTGallery.state")
        assert st["drawn"] == st["models"] and st["failed"] == 0 and errors == []
        page.close()
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.browser
@pytest.mark.gl
def test_compact_page_shows_details_on_hover(library, browser):
    """``--compact``: one-line captions (shorter cells than the default page); a cell's LOD
    buttons, sizes and links show on hover, and its LOD buttons still switch what is drawn."""
    proc = subprocess.run([*CLI, "gallery", str(library), "-o", str(library / "compact.html"),
                           "--compact", "--cell", "115", "--no-render", "--quiet"],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    page, errors, dialogs = _open(browser, (library / "index.html").as_uri())
    tall = page.locator(".gt-cell").nth(0).bounding_box()["height"]
    page.close()
    page, errors, dialogs = _open(browser, (library / "compact.html").as_uri())
    st = page.evaluate("GTGallery.state")
    assert st["drawn"] == st["models"] and st["failed"] == 0, st
    cell = page.locator(".gt-cell").nth(0)
    box = cell.bounding_box()
    assert box["width"] < 200 and box["height"] < tall - 20, (box, tall)
    more = cell.locator(".gt-more")
    assert not more.is_visible()
    assert cell.locator(".gt-name").is_visible()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] - 4)  # the caption
    assert more.is_visible() and "d-cyl" in cell.locator(".gt-info").text_content()
    a = _shot(page, 0)
    coarse = _manifest(library / "compact.html")["models"][0]["lods"][-1]["name"]
    cell.locator(f'button.gt-lod[data-lod="{coarse}"]').click()
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    assert page.evaluate("GTGallery.cells()[0].lod") == coarse
    assert more.is_visible()  # the clicked button has focus: the box stays (keyboard users)
    page.mouse.move(1, 1)
    page.evaluate("document.activeElement.blur()")
    assert not more.is_visible()
    # no hover on a touch screen: a tap (here a click, then the pointer away) on the
    # caption focuses it, and the box stays open while it has focus
    cell.locator(".gt-name").click()
    page.mouse.move(1, 1)
    assert page.evaluate("document.activeElement.classList.contains('gt-meta')")
    assert more.is_visible()
    changed = float(np.mean(np.any(np.abs(_shot(page, 0) - a) > 24, axis=2)))
    assert changed > 0.005, f"switching to {coarse} changed {changed:.2%} of the pixels"
    assert errors == [] and dialogs == [], (errors, dialogs)
    page.close()


@pytest.mark.slow  # three CLI processes (about 0.6 s of imports each)
def test_gallery_cli_bad_input(tmp_path):
    def run(*args):
        return subprocess.run([*CLI, "gallery", *map(str, args)], capture_output=True, text=True,
                              timeout=120)  # fmt: skip

    p = run(tmp_path / "missing")
    assert p.returncode == 2 and p.stderr.strip() == f"error: {tmp_path / 'missing'}: not a folder"
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "broken.glb").write_bytes(b"not a glb at all")
    p = run(tmp_path / "empty")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith(f"error: {tmp_path / 'empty'}: no readable")
    assert not (tmp_path / "empty" / "index.html").exists()
    assert not (tmp_path / "empty" / "index_files").exists()
    p = run(tmp_path / "empty", "-o", tmp_path / "gallery.txt")
    assert p.returncode == 2 and "must end in .html" in p.stderr


@pytest.mark.browser
@pytest.mark.gl
@pytest.mark.slow
def test_gallery_reads_a_batch_index(tmp_path, browser):
    from test_viewers import _table_obj

    if subprocess.run([*CLI, "batch", "--help"], capture_output=True).returncode != 0:
        pytest.skip("the batch command is not there yet")
    (tmp_path / "src").mkdir()
    _table_obj(tmp_path / "src" / "table.obj")
    out = tmp_path / "out"
    p = subprocess.run([*CLI, "batch", str(tmp_path / "src"), "-o", str(out), "--render", "-j", "1", "-q"],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr
    p = subprocess.run([*CLI, "gallery", str(out)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "1 models from index.sqlite (0 posters rendered" in p.stdout
    m = _manifest(out / "index.html")["models"][0]
    assert m["name"] == "table.obj" and m["poster"] == "table.render/poster.png"
    assert m["source_href"] == "../src/table.obj"
    # the poster is one of the renderer's turntable frames; the 3D view starts there
    frames = sorted((out / "table.render" / m["default_lod"]).glob("frame_*.png"))
    from PIL import Image

    poster = np.asarray(Image.open(out / m["poster"]))
    same = [k for k, f in enumerate(frames) if np.array_equal(np.asarray(Image.open(f)), poster)]
    assert len(same) >= 1, "the batch poster is none of its turntable frames"
    k = same[0]
    assert m["azimuth"] == pytest.approx((30 + 360 * k / len(frames)) % 360)
    page, errors, _ = _open(browser, (out / "index.html").as_uri())
    assert page.evaluate("GTGallery.state.drawn") == 1 and errors == []
    page.close()


def _drag(page, index: int, dx: int, steps: int = 6) -> None:
    box = page.locator(".gt-view").nth(index).bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(x + dx * k / steps, y)
    page.mouse.up()
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")


def _open_turnable(ctx, url: str):
    page = ctx.new_page()
    errors = chromium.watch_console(page)
    page.goto(url)
    page.wait_for_function("GTGallery.state.turnableMs !== null", timeout=60000)
    return page, errors


@pytest.mark.browser
@pytest.mark.gl
def test_drag_turns_the_2d_strip_without_webgl(library, browser):
    manifest = _manifest(library / "index.html")
    m0 = manifest["models"][0]
    sp = m0["sprite"]
    assert sp and sp["frames"] == 12 and sp["azimuth"] == 30 and (library / sp["src"]).is_file()
    page, errors = _open_turnable(browser, (library / "index.html").as_uri() + "?nowebgl")
    st = page.evaluate("GTGallery.state")
    assert (
        not st["webgl"]
        and st["strips"] == len(manifest["models"])
        and st["turnable"] == st["models"]
    )
    a, b = _shot(page, 0), _shot(page, 1)
    before = page.evaluate("GTGallery.cell(0)")
    assert before["shown"] == "poster"
    _drag(page, 0, 120)  # 0.6 deg/px: -72 deg, the strip's frame nearest to it
    after = page.evaluate("GTGallery.cell(0)")
    want_az = (before["az"] - 72) % 360
    assert after["shown"] == "2d" and abs((after["az"] - want_az + 180) % 360 - 180) < 1e-6
    k = round((after["az"] - sp["azimuth"]) / 30) % 12
    assert after["frame"] == k and after["shownAz"] == pytest.approx((30 + 30 * k) % 360)
    assert after["el"] == before["el"]  # the strip has one elevation: 2D does not tilt
    a2, b2 = _shot(page, 0), _shot(page, 1)
    changed = float(np.mean(np.any(np.abs(a2 - a) > 24, axis=2)))
    assert changed > 0.02, f"dragging the 2D strip changed {changed:.1%} of thumbnail 0"
    assert np.abs(b2 - b).max() <= 2, "dragging thumbnail 0 changed thumbnail 1"
    size = sp["size"]  # the strip frame's own resolution (see _at)
    glb0 = library / unquote(m0["glb"])  # the manifest holds URLs
    want = _pyrender_mask(glb0, m0["default_lod"], after["shownAz"], before["el"], size)
    old = _pyrender_mask(glb0, m0["default_lod"], before["az"], before["el"], size)
    iou_new, iou_old = _iou(_mask(_at(a2, size)), want), _iou(_mask(_at(a2, size)), old)
    if not (iou_new >= 0.85 and iou_new > iou_old):
        pytest.fail(f"2D strip frame vs pyrender at {after['shownAz']}: IoU {iou_new:.3f} "
                    f"(old view {iou_old:.3f}); see {_save('strip', _at(a, size), _at(a2, size), 255 - want * 200)}")  # fmt: skip
    _drag(page, 0, -120)  # back to the poster's frame
    back = page.evaluate("GTGallery.cell(0)")
    assert back["shownAz"] == pytest.approx(before["az"]) and back["shown"] == "2d"
    a3 = _shot(page, 0)
    assert _iou(_mask(a3), _mask(a)) >= 0.9, "dragging back did not show the poster's view"
    print(f"\n2D strip: frame {k} ({after['shownAz']:.0f} deg), {changed:.1%} of the cell changed, "
          f"IoU with pyrender {iou_new:.3f} (old view {iou_old:.3f}); turnable at {st['turnableMs']:.0f} ms")  # fmt: skip
    # without WebGL a LOD button cannot change the image: the cell says which LOD it shows
    coarse = m0["lods"][-1]["name"]
    page.locator(".gt-cell").nth(0).locator(f'button.gt-lod[data-lod="{coarse}"]').click()
    assert page.locator(".gt-view").nth(0).get_attribute("data-note") == (
        f"3D off: the image shows {sp['lod']}"
    )
    page.locator(".gt-cell").nth(0).locator(f'button.gt-lod[data-lod="{sp["lod"]}"]').click()
    assert page.locator(".gt-view").nth(0).get_attribute("data-note") is None
    assert errors == []
    page.close()


@pytest.mark.browser
@pytest.mark.gl
def test_3d_takes_over_at_the_strip_angle(library, browser):
    # ?hold3d: WebGL is on but the models' 3D views wait for GTGallery.go3d()
    page, errors = _open_turnable(browser, (library / "index.html").as_uri() + "?hold3d")
    assert page.evaluate("GTGallery.state.mode") == "worker"
    _drag(page, 0, 100)  # -60 deg: two frames on
    # a LOD picked before the 3D view is there: the 2D strip cannot show it, the cell says so
    m1 = _manifest(library / "index.html")["models"][1]
    coarse1 = m1["lods"][-1]["name"]
    page.locator(".gt-cell").nth(1).locator(f'button.gt-lod[data-lod="{coarse1}"]').click()
    assert page.locator(".gt-view").nth(1).get_attribute("data-note") == f"{coarse1}: loading 3D…"
    two_d = page.evaluate("GTGallery.cell(0)")
    assert two_d["shown"] == "2d" and two_d["paints"] >= 1
    s2d = _shot(page, 0)
    page.evaluate("GTGallery.go3d()")
    page.wait_for_function("document.documentElement.dataset.gtReady === '1'", timeout=60000)
    st = page.evaluate("GTGallery.state")
    assert st["webgl"] and st["drawn"] == st["models"], st
    page.evaluate("new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    three_d = page.evaluate("GTGallery.cell(0)")
    assert three_d["shown"] == "3d"
    # the picked LOD is what 3D shows, and the note is gone
    assert page.evaluate("GTGallery.cell(1).lod") == coarse1
    assert page.locator(".gt-view").nth(1).get_attribute("data-note") is None
    # the 3D view starts at the frame on screen, not at the pointer's unsnapped azimuth
    assert three_d["az"] == pytest.approx(two_d["shownAz"]) and three_d["shownAz"] == pytest.approx(
        two_d["shownAz"]
    )
    s3d = _shot(page, 0)
    n = _manifest(library / "index.html")["models"][0]["sprite"]["size"]
    iou = _iou(_mask(_at(s3d, n)), _mask(_at(s2d, n)))  # at the 2D frame's resolution
    if iou < 0.85:
        pytest.fail(
            f"3D takeover vs the 2D frame: IoU {iou:.3f}; see {_save('takeover', s2d, s3d)}"
        )
    # and a drag goes on turning in 3D from there
    _drag(page, 0, 50)
    turned = page.evaluate("GTGallery.cell(0)")
    assert (
        turned["shown"] == "3d"
        and abs((turned["shownAz"] - (three_d["az"] - 30) + 180) % 360 - 180) < 1e-6
    )
    print(
        f"\ntakeover: 2D frame at {two_d['shownAz']:.0f} deg -> 3D at {three_d['az']:.0f} deg, IoU {iou:.3f}"
    )
    assert errors == []
    page.close()


@pytest.mark.browser
@pytest.mark.gl
def test_main_thread_drawing_still_works(library, browser):
    page, errors, _ = _open(browser, (library / "index.html").as_uri() + "?mode=blit")
    st = page.evaluate("GTGallery.state")
    assert (
        st["mode"] == "blit" and st["webgl"] and st["drawn"] == st["models"] and st["failed"] == 0
    )
    a = _shot(page, 0)
    _drag(page, 0, 120)
    assert float(np.mean(np.any(np.abs(_shot(page, 0) - a) > 24, axis=2))) > 0.02
    assert errors == []
    page.close()


# ---- the worker's plain-WebGL drawing (web/glview.js) against three.js (web/view.js) ----

GL_IOU_MIN, GL_MEAN_MAX, GL_P95_MAX = 0.97, 2.5, 8.0  # see test_plain_webgl_matches_three

COMPARE_HTML = """<!doctype html><html><body style="margin:0;background:#fff">
<canvas id="a" width="{s}" height="{s}"></canvas><canvas id="b" width="{s}" height="{s}"></canvas>
<script src="{web}/vendor/three.bundle.js"></script><script src="{web}/view.js"></script>
<script src="{web}/glview.js"></script></body></html>"""

COMPARE_JS = """async ({b64, size, shots}) => {
  if (!window.R3) {
    window.R3 = GTView.makeRenderer(document.getElementById('a'), {preserveDrawingBuffer: true});
    R3.setClearColor(0xffffff, 1); R3.setPixelRatio(1); R3.setSize(size, size, false);
    window.RG = new GTGL.Renderer(document.getElementById('b'));
  }
  const buf = GTView.base64ToBuffer(b64);
  const v3 = new GTView.ThumbView(await GTView.parseGlb(buf.slice(0)), {});
  const vg = GTGL.loadModel(buf, {});
  const out = [];
  for (const [lod, az, el, azGl] of shots) {
    v3.setLod(lod); v3.setView(az, el); vg.setLod(lod); vg.setView(azGl, el);
    R3.clear(); R3.render(v3.scene, v3.camera);
    RG.draw(vg, size, size);
    let tris = 0;
    v3.shown.root.traverse((m) => {
      if (!m.isMesh) return;
      const ix = m.geometry.index.array;
      for (let i = 0; i + 2 < ix.length; i += 3)
        if (ix[i] !== ix[i + 1] && ix[i + 1] !== ix[i + 2] && ix[i] !== ix[i + 2]) tris++;
    });
    out.push({lod, tris3: tris, trisGl: vg.shown.indices.length / 3, lods: vg.lodNames().join(),
              three: document.getElementById('a').toDataURL(), gl: document.getElementById('b').toDataURL()});
  }
  return out;
}"""


@pytest.fixture(scope="module")
def compare_models(tmp_path_factory) -> list[Path]:
    """The example figure and the table as glb.py writes them (a mesh per LOD and box of
    parts, joined strips per colour), quantized and float32, the figure's LOD 7 alone
    (its colours per vertex, COLOR_0, int16) and the table's (COLOR_0, int8),
    the figure's instanced glb and a board
    beside a ball (two vertex views: int16 and int8)."""
    from test_viewers import _plate_ball_obj, _table_obj

    from gltf_thumbs import example
    from gltf_thumbs.options import GeometryOptions, Options
    from gltf_thumbs.pipeline import convert

    d = tmp_path_factory.mktemp("glview")
    example.write_obj(str(d / "figure.obj"))
    _table_obj(d / "table.obj")
    out = []
    for name in ("figure", "table"):
        for q in (True, False):
            opts = dataclasses.replace(Options(), geometry=GeometryOptions(quantize=q))
            glb = d / f"{name}{'' if q else '_float'}.glb"
            convert(d / f"{name}.obj", glb, lods=(7, 20, 50), options=opts)
            out.append(glb)
    # a LOD 7 file: its colours per vertex (COLOR_0 times the white material), int16
    from gltf_thumbs.gltf.glb import read_glb
    from gltf_thumbs.options import InstancedOptions

    convert(d / "figure.obj", d / "figure_7.glb", lods=(7,))
    prims = [p for m in read_glb(d / "figure_7.glb").gltf["meshes"] for p in m["primitives"]]
    assert all("COLOR_0" in p["attributes"] for p in prims)
    out.append(d / "figure_7.glb")
    # the table's LOD 7: COLOR_0 with int8 positions in its box
    convert(d / "table.obj", d / "table_7.glb", lods=(7,))
    g = read_glb(d / "table_7.glb").gltf
    prims = [p for m in g["meshes"] for p in m["primitives"]]
    assert all("COLOR_0" in p["attributes"] for p in prims)
    assert {g["accessors"][p["attributes"]["POSITION"]]["componentType"] for p in prims} == {5120}
    out.append(d / "table_7.glb")
    # and the instanced figure (EXT_mesh_gpu_instancing: glview expands the instances)
    from gltf_thumbs.gltf.instanced import instanced_path

    opts = dataclasses.replace(Options(), instanced=InstancedOptions(enabled=True))
    convert(d / "figure.obj", d / "figure_i.glb", lods=(7, 20, 50), options=opts)
    out.append(instanced_path(d / "figure_i.glb"))
    _plate_ball_obj(d / "plates.obj")
    convert(d / "plates.obj", d / "plates.glb", lods=(7, 20, 50))
    views = read_glb(d / "plates.glb").gltf["bufferViews"]
    assert sorted(v["byteStride"] for v in views if "byteStride" in v) == [8, 12]
    out.append(d / "plates.glb")
    return out


def _data_rgb(url: str) -> np.ndarray:
    import base64

    from PIL import Image

    png = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def _gl_vs_three(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Silhouette IoU, and mean / 95th percentile of the RGB difference where either has the model."""
    ma, mb = _mask(a), _mask(b)
    iou = float((ma & mb).sum() / max((ma | mb).sum(), 1))
    diff = np.abs(a - b).max(axis=2)[ma | mb]
    return iou, float(diff.mean()), float(np.percentile(diff, 95))


@pytest.mark.browser
@pytest.mark.gl
def test_plain_webgl_matches_three(compare_models, browser, tmp_path):
    """glview.js (the worker's drawing) against view.js + three.js, same glb and view, 256 px.

    Every LOD of each model at azimuths 30 and 150, elevation 20: the same
    triangle count (three.js' strips to triangles, degenerates left out),
    silhouette IoU >= 0.97, and over the pixels either calls the model's, mean
    absolute RGB difference (largest channel) <= 2.5 / 255 and 95th percentile
    <= 8 / 255 (measured: IoU >= 0.987, mean <= 0.9, p95 <= 3). A negative control: glview 30 deg further round is out of
    that tolerance. Failing pairs go to tests/_failures/gallery/.
    """
    import base64

    web = (ROOT / "gltf_thumbs" / "gallery" / "web").as_uri()
    page_path = tmp_path / "compare.html"
    page_path.write_text(COMPARE_HTML.format(s=256, web=web))
    worst = [1.0, 0.0, 0.0]
    page = browser.new_page()
    errors = chromium.watch_console(page)
    page.goto(page_path.as_uri())
    for glb in compare_models:
        from gltf_thumbs.gltf.summary import summary

        lods = [lod["name"] for lod in summary(glb)["lods"]]
        shots = [[lod, az, 20.0, az] for lod in lods for az in (30.0, 150.0)]
        shots.append([lods[0], 30.0, 20.0, 60.0])  # the negative control
        b64 = base64.b64encode(glb.read_bytes()).decode()
        res = page.evaluate(COMPARE_JS, {"b64": b64, "size": 256, "shots": shots})
        assert res[0]["lods"] == ",".join(lods)
        for shot, r in zip(shots, res):
            a, b = _data_rgb(r["three"]), _data_rgb(r["gl"])
            iou, mean, p95 = _gl_vs_three(a, b)
            control = shot[3] != shot[1]
            ok = iou >= GL_IOU_MIN and mean <= GL_MEAN_MAX and p95 <= GL_P95_MAX
            if control:
                assert not ok, (
                    f"{glb.name}: the comparison cannot fail (IoU {iou:.3f}, mean {mean:.1f})"
                )
                continue
            assert r["trisGl"] == r["tris3"], (glb.name, shot, r["trisGl"], r["tris3"])
            worst = [min(worst[0], iou), max(worst[1], mean), max(worst[2], p95)]
            if not ok:
                path = _save(f"glview_{glb.stem}_{shot[0]}_{shot[1]:.0f}", a, b, np.abs(a - b) * 4)
                pytest.fail(f"{glb.name} {shot[0]} az {shot[1]}: glview vs three.js IoU {iou:.3f}, "
                            f"mean {mean:.2f}, p95 {p95:.1f}; see {path}")  # fmt: skip
    assert errors == [], errors
    page.close()
    print(f"\nglview vs three.js over {len(compare_models)} glbs: worst IoU {worst[0]:.3f}, "
          f"mean {worst[1]:.2f}, p95 {worst[2]:.1f} (of 255)")  # fmt: skip
