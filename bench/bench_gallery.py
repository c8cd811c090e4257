"""Gallery benchmark: N turnable thumbnails on one page in headless Chromium.

    python bench/bench_gallery.py [--sizes 10,50,100] [--repeats 3] [--distinct 20]
                                  [--variants three,nowebgl] [--reuse] [--quick]

Builds a library of generated models (``--distinct`` different random
"creatures" of capsules, converted by the pipeline with LODs 7, 20, 50, then
copied to N files; every copy is its own glb file, script, poster and 2D
strip on the page; the renderer's turntable frames of the default LOD are
laid out beside each glb as ``batch --render`` leaves them, so the gallery
packs them into strips without rendering), writes the gallery with ``gltf-thumbs gallery`` and opens it in
Debian's Chromium (SwiftShader WebGL, see tests/chromium.py) with a viewport
large enough that every cell is on screen at once. For each N and repeat (a
fresh browser each time) it measures:

- posters : ms from navigation start until every poster image is decoded
- turnable: ms until every cell can be turned: its 2D turntable strip is
            decoded or its 3D view drawn (GTGallery.state.turnableMs)
- issued, answered, screen: at that moment one cell (the middle one) is
            dragged by 60 px with the mouse; issued = when the drag was sent
            (after Playwright's mouse down returned), answered = when the page
            first painted the turned view into the cell (page clock, from
            navigation start; "as" says whether that was the 2D strip or 3D),
            screen = when that paint was on screen (the second animation
            frame after it: rAF waits for the frame before to be drawn; on
            SwiftShader one frame of this 1984 x 2900 window takes 150-250 ms
            idle, more while the page loads). This is the honest "visible and
            turnable" time. The target is < 2000 ms for N = 100.
- 3D ms   : ms until every model is parsed and drawn in 3D
            (GTGallery.state.readyMs)
- turned  : of 10 cells spread over the grid dragged after everything
            loaded, how many changed their pixels (> 2% of the cell)
- drag    : median ms from a mouse move to the turned cell repainted (3D
            redraws on every move, 2D on every move that reaches the next
            frame; includes Playwright's round trips, a few ms)
- warm    : ready ms of the same page in a new tab of the running browser
            (cold or warm, a page spends ~2.3 s of its time starting WebGL
            on SwiftShader: getContext, getExtension, the first setSize and
            program checks wait on the GPU process; CDP profile at load 3)
- cpu     : CPU seconds of all the browser's processes from navigation to
            ready (robust to the machine's load, unlike the wall times)
- heap    : JS heap in use (CDP Performance.getMetrics JSHeapUsedSize), MB
- pss     : proportional set size of all the browser's processes, MB
            (/proc/PID/smaps_rollup of the processes using our profile dir)

Variants, interleaved in each repeat (``--variants``, names from VARIANTS or
any ``?query``): the default page for every N (mode "worker": plain WebGL 2 in
a Worker, web/glview.js, the main thread free for posters and 2D strips), and
for the largest N by default ``three`` (``?renderer=three``: the same worker
with three.js, the default before glview.js) and the baseline ``nowebgl``
(posters and 2D strips only, what a machine without WebGL shows, always run
last; the pss ratio is against it); also ``blit`` (three.js on the main
thread), ``scissor``, ``posterimg``. ``--reuse`` keeps the converted library
of the last run (the pages are written again from the current code);
``--quick`` measures only the load (no drag loop, no reload). The machine is
shared and noisy: medians of the repeats are printed, with the load average
before and after; compare variants of the same run only.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import chromium  # noqa: E402

OUT = ROOT / "bench" / "_out" / "gallery"


def creature(seed: int):
    """A body capsule with 2-6 limbs of random length and direction, one mesh (trimesh)."""
    import trimesh

    rng = np.random.default_rng(seed)
    parts = [trimesh.creation.capsule(height=rng.uniform(0.6, 1.4), radius=rng.uniform(0.2, 0.35))]
    parts[0].apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    for _ in range(rng.integers(2, 7)):
        limb = trimesh.creation.capsule(
            height=rng.uniform(0.3, 0.9), radius=rng.uniform(0.05, 0.14)
        )
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        z = np.array([0.0, 0.0, 1.0])
        axis = np.cross(z, d)
        ang = np.arccos(np.clip(d @ z, -1, 1))
        if np.linalg.norm(axis) > 1e-6:
            limb.apply_transform(trimesh.transformations.rotation_matrix(ang, axis))
        limb.apply_translation(d * 0.45 + rng.uniform(-0.3, 0.3, 3) * [1, 0.2, 0.2])
        parts.append(limb)
    return trimesh.util.concatenate(parts)


FIT_CELL = 115  # --cell of the compact page for realistic windows: 15 x 7 cells in 1920 x 1080


def write_pages(d: Path) -> None:
    """The bench's two pages of one library: index.html (--cell 150, the 'tall' window) and
    fit.html (--compact --cell FIT_CELL, for realistic windows such as 1920x1080)."""
    from gltf_thumbs.gallery.page import GalleryOptions, build_gallery

    for name in ("index", "fit"):
        shutil.rmtree(d / f"{name}_files", ignore_errors=True)
    build_gallery(d, d / "index.html", GalleryOptions(cell=150))
    build_gallery(d, d / "fit.html", GalleryOptions(cell=FIT_CELL, compact=True))


def build_library(distinct: int, sizes: list[int], reuse: bool = False) -> dict[int, Path]:
    from gltf_thumbs.pipeline import convert

    src = OUT / "src"
    if reuse and all((OUT / f"n{n}" / "m000.glb").is_file() for n in sizes):
        pages = {}
        for n in sizes:  # the same models; the pages and their scripts written again from this code
            write_pages(OUT / f"n{n}")
            pages[n] = OUT / f"n{n}" / "index.html"
        print(f"library: reused {OUT} (--reuse), galleries written again")
        return pages
    shutil.rmtree(OUT, ignore_errors=True)
    src.mkdir(parents=True)
    t = time.perf_counter()
    k, seed, failed = 0, 0, []
    while k < distinct and seed < 3 * distinct:
        creature(seed).export(src / f"c{k:02d}.obj")
        try:
            convert(src / f"c{k:02d}.obj", src / f"c{k:02d}.glb", lods=(7, 20, 50))
            k += 1
        except Exception as exc:  # the converter's business; this bench needs glbs
            failed.append(f"seed {seed}: {type(exc).__name__}: {exc}")
        seed += 1
    if failed:
        print(f"library: the converter failed on {len(failed)} generated models ({failed[0]}, ...)")
    distinct = k
    t_convert = time.perf_counter() - t
    t = time.perf_counter()
    for k in range(distinct):  # what `batch --render` leaves: frames of the default LOD + poster
        write_turntable(src / f"c{k:02d}.glb", src / f"c{k:02d}.render")
    t_posters = time.perf_counter() - t
    print(f"library: {distinct} distinct models converted in {t_convert:.1f} s, "
          f"turntables rendered in {t_posters:.1f} s")  # fmt: skip
    pages = {}
    for n in sizes:
        d = OUT / f"n{n}"
        d.mkdir()
        for i in range(n):
            k = i % distinct
            shutil.copyfile(src / f"c{k:02d}.glb", d / f"m{i:03d}.glb")
            shutil.copytree(src / f"c{k:02d}.render", d / f"m{i:03d}.render")
        t = time.perf_counter()
        write_pages(d)
        print(f"galleries of {n}: written in {time.perf_counter() - t:.2f} s "
              f"({sum(f.stat().st_size for f in d.rglob('*') if f.is_file()) / 1e6:.1f} MB with glbs)")  # fmt: skip
    return pages | {n: OUT / f"n{n}" / "index.html" for n in sizes}


def write_turntable(glb: Path, out: Path) -> None:
    """The default LOD's 12 frames (frame_NN.png), poster.png and poster.json, as the renderer lays them out."""
    from PIL import Image

    from gltf_thumbs.gallery.page import GalleryOptions, _render_turntable
    from gltf_thumbs.gltf.summary import summary
    from gltf_thumbs.renderer.fallbacks import choose_poster

    frames = _render_turntable(glb, GalleryOptions())
    lod = summary(glb)["default_scene"]
    (out / lod).mkdir(parents=True)
    for k, f in enumerate(frames):
        Image.fromarray(f.image).save(out / lod / f"frame_{k:02d}.png")
    best = choose_poster(frames)
    Image.fromarray(frames[best].image).save(out / "poster.png")
    v = frames[best].view
    (out / "poster.json").write_text(f'{{"azimuth": {v.azimuth}, "elevation": {v.elevation}}}')


def pss_mb(profile: str) -> float:
    total = 0
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            if profile.encode() not in cmd:
                continue
            for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
                if line.startswith("Pss:"):
                    total += int(line.split()[1])
        except OSError:
            continue
    return total / 1024


def cpu_s(profile: str) -> float:
    """User + system CPU seconds so far of every process of the browser using ``profile``."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            if profile.encode() not in Path(f"/proc/{pid}/cmdline").read_bytes():
                continue
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime
        except (OSError, IndexError, ValueError):
            continue
    return total / tick


VIEWPORTS: dict[int, tuple[int, int]] = {}
WIDTH = 1984  # 12 columns of 150 px cells


def shot(handle) -> np.ndarray:
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(handle.screenshot())).convert("RGB")).astype(np.int16)


def viewport_for(page_path: Path, n: int, window: str) -> tuple[int, int]:
    """``window`` "tall": 1984 px wide and as tall as the page (every cell on screen, the
    page's height measured once); else "WxH" as given (the compact page, fit.html)."""
    if window != "tall":
        w, h = window.lower().split("x")
        return int(w), int(h)
    if n not in VIEWPORTS:
        with chromium.launch(viewport=(WIDTH, 800)) as (ctx, _):
            page = ctx.new_page()
            page.goto(page_path.as_uri() + "?nowebgl")
            page.wait_for_function("document.documentElement.dataset.gtReady === '1'")
            VIEWPORTS[n] = (WIDTH, int(page.evaluate("document.documentElement.scrollHeight")) + 4)
    return VIEWPORTS[n]


def page_for(index: Path, window: str) -> Path:
    return index if window == "tall" else index.with_name("fit.html")


def measure(index: Path, n: int, query: str, quick: bool = False, window: str = "tall") -> dict:
    page_path = page_for(index, window)
    vp = viewport_for(page_path, n, window)
    webgl = "nowebgl" not in query
    with chromium.launch(viewport=vp) as (ctx, profile):
        page = ctx.new_page()
        errors = chromium.watch_console(page)
        page.goto("about:blank")
        cpu0 = cpu_s(profile)
        page.goto(page_path.as_uri() + query)
        # turnable: every cell has its 2D strip (or its 3D view); then drag one cell at once
        # and note when its image shows the turned view (page clock), whatever WebGL is doing
        probe = n // 2
        page.wait_for_function("window.GTGallery !== undefined", timeout=120000, polling=10)
        box = page.locator(".gt-view").nth(probe).bounding_box()  # the layout does not move
        x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        origin = page.evaluate("performance.timeOrigin")
        az0 = page.evaluate(f"GTGallery.cell({probe}).shownAz")
        page.wait_for_function("GTGallery.state.turnableMs !== null", timeout=120000, polling=10)
        page.mouse.move(x, y)
        page.mouse.down()
        issued = time.time() * 1000 - origin  # the move that turns (press and hover change nothing)
        page.mouse.move(x + 60, y)  # 36 deg: past the next 30 deg strip frame
        page.mouse.up()
        page.wait_for_function(f"Math.abs(((GTGallery.cell({probe}).shownAz - {az0}) % 360 + 540) % 360 - 180) > 10",
                               timeout=120000, polling=10)  # fmt: skip
        page.wait_for_function(
            f"GTGallery.cell({probe}).log.every((p) => p[3] !== null)", timeout=60000
        )
        probe_cell = page.evaluate(f"GTGallery.cell({probe})")
        # the first paint that showed the turned view (a later 3D paint may have followed it)
        turned_paints = [p for p in probe_cell["log"] if abs((p[1] - az0) % 360 - 180) < 170]
        if turned_paints:
            probe_cell["shownMs"], _, probe_cell["shown"], probe_cell["screenMs"] = turned_paints[0]
        page.wait_for_function("document.documentElement.dataset.gtReady === '1'", timeout=120000)
        cpu = cpu_s(profile) - cpu0
        page.wait_for_function("GTGallery.state.postersMs !== null", timeout=60000)
        st = page.evaluate("GTGallery.state")
        rects = page.evaluate("""() => [...document.querySelectorAll('.gt-view')].map((v) => {
            const r = v.getBoundingClientRect();
            return r.top >= 0 && r.left >= 0 && r.bottom <= innerHeight && r.right <= innerWidth; })""")
        drag = []
        turned = 0
        views = page.query_selector_all(".gt-view")
        for i in np.linspace(0, n - 1, min(10, n)).astype(int) if not quick else []:
            before = shot(views[i])
            box = views[i].bounding_box()
            x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            page.mouse.move(x, y)
            page.mouse.down()
            # 3D redraws on every move; 2D on every move that reaches the next frame (30 deg = 50 px)
            step_px = 12 if webgl else 50
            for step in range(1, 6):
                n0 = page.evaluate(f"GTGallery.cell({i}).paints")
                t = time.perf_counter()
                page.mouse.move(x + step_px * step, y)
                page.wait_for_function(f"GTGallery.cell({i}).paints > {n0}", timeout=10000)
                drag.append(1000 * (time.perf_counter() - t))  # move -> cell repainted
            page.mouse.up()
            after = shot(views[i])
            turned += float(np.mean(np.any(np.abs(after - before) > 24, axis=2))) > 0.02
        # warm: the same page in a new tab of the same, running browser (its GPU
        # process and SwiftShader already started), the first tab closed
        if not quick:
            page.close()
            page = ctx.new_page()
            page.goto(page_path.as_uri() + query)
            page.wait_for_function(
                "document.documentElement.dataset.gtReady === '1'", timeout=120000
            )
        warm = page.evaluate("GTGallery.state.readyMs") if not quick else float("nan")
        cdp = ctx.new_cdp_session(page)
        cdp.send("Performance.enable")
        metrics = {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}
        out = {
            "posters": st["postersMs"],
            "turnable": st["turnableMs"],
            "answered": probe_cell["shownMs"],  # the probe drag's turned image painted
            "screen": probe_cell.get("screenMs") or float("nan"),  # ... and on screen
            "issued": issued,
            "probe_shown": probe_cell["shown"],
            "cpu": cpu,
            "warm": warm,
            "ready": st["readyMs"],
            "drawn": st["drawn"],
            "visible": sum(rects),
            "turned": turned,
            "drag": statistics.median(drag) if drag else float("nan"),
            "heap": metrics["JSHeapUsedSize"] / 2**20,
            "pss": pss_mb(profile),
            "errors": errors + st["errors"],
            "webgl": st["webgl"],
        }
    return out


VARIANTS = {  # name -> (query, label)
    "three": ("?renderer=three", "three.js worker"),  # the default before glview.js
    "blit": ("?mode=blit", "main thread (blit)"),
    "scissor": ("?mode=scissor", "main (scissor)"),
    "posterimg": ("?posterimg", "poster img"),
    "nowebgl": ("?nowebgl", "2D only"),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10,50,100")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--distinct", type=int, default=20)
    ap.add_argument(
        "--variants",
        default="three,nowebgl",
        help="pages besides the default one, for the largest size: names of VARIANTS or "
        "?queries; 2D only (nowebgl) is always run last, as the baseline",
    )
    ap.add_argument(
        "--windows",
        default="tall,1920x1080",
        help="browser windows, each a table of its own: 'tall' = 1984 px wide and as tall as "
        "the --cell 150 page (index.html), WxH = that window on the compact page (fit.html, "
        f"--compact --cell {FIT_CELL})",
    )
    ap.add_argument(
        "--reuse",
        action="store_true",
        help="keep the converted library of the last run (pages are written again)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="only the load, turnable, first drag and 3D times (no drag loop, no reload)",
    )
    args = ap.parse_args()
    why = chromium.missing()
    if why:
        print(f"bench_gallery: {why}", file=sys.stderr)
        return 3
    sizes = [int(s) for s in args.sizes.split(",")]
    windows = [w for w in args.windows.split(",") if w]
    pages = build_library(args.distinct, sizes, args.reuse)
    big = max(sizes)
    names = [v for v in args.variants.split(",") if v and v != "nowebgl"] + ["nowebgl"]
    runs = []  # (window, n, query, label); per window: the default page for every N, then variants
    for w in windows:
        runs += [(w, n, "", f"{n} default") for n in sizes]
        for v in names:
            query, label = VARIANTS.get(v, (v, v))
            runs.append((w, big, query, f"{big} {label}"))
    for w in windows:
        vp = viewport_for(page_for(pages[big], w), big, w)
        what = "index.html, --cell 150" if w == "tall" else f"fit.html, --compact --cell {FIT_CELL}"
        print(f"window {w}: {vp[0]} x {vp[1]} px ({what})")
    print(f"load average before: {os.getloadavg()[0]:.1f} (2 cores, shared machine)")
    results: dict[tuple, list[dict]] = {(w, label): [] for w, _, _, label in runs}
    for _ in range(args.repeats):  # interleaved, so load changes hit every variant alike
        for w, n, query, label in runs:
            results[w, label].append(measure(pages[n], n, query, args.quick, w))
    print(f"load average after: {os.getloadavg()[0]:.1f}")
    for w in windows:
        table([r for r in runs if r[0] == w], results, w, sizes, args.repeats)
    return 0


KEYS = ("posters", "turnable", "answered", "screen", "issued", "ready", "warm", "cpu", "drag",
        "heap", "pss", "drawn", "visible", "turned")  # fmt: skip


def table(runs: list, results: dict, window: str, sizes: list[int], repeats: int) -> None:
    rows = []
    for w, n, query, label in runs:
        res = results[w, label]
        errs = [e for r in res for e in r["errors"]]
        med = {k: statistics.median(r[k] for r in res) for k in KEYS}
        med.update(label=label, n=n, webgl="nowebgl" not in query, errors=len(errs),
                   all_ready=[round(r["screen"]) for r in res],
                   probe=",".join(sorted({r["probe_shown"] for r in res})))  # fmt: skip
        rows.append(med)
        if errs:
            print(f"  errors on {label} ({window}): {errs[:3]}")
    vp = viewport_for(page_for(OUT / f"n{max(sizes)}" / "index.html", window), max(sizes), window)
    print(f"\n== window {window} ({vp[0]} x {vp[1]} px)")
    base = rows[-1]
    print(f"{'page':<24}{'posters':>8}{'turnable':>9}{'issued':>7}{'answered':>9}{'screen':>7}{'runs (screen)':>22}"
          f"{'as':>7}{'3D ms':>7}{'warm 3D':>8}{'cpu s':>6}{'drawn':>6}{'visible':>8}{'turned':>7}"
          f"{'drag ms':>8}{'heap MB':>8}{'pss MB':>7}{'pss x':>6}{'errors':>7}")  # fmt: skip
    for r in rows:
        print(f"{r['label']:<24}{r['posters']:>8.0f}{r['turnable']:>9.0f}{r['issued']:>7.0f}{r['answered']:>9.0f}{r['screen']:>7.0f}"
              f"{str(r['all_ready']):>22}{r['probe']:>7}"
              f"{r['ready'] if r['webgl'] else float('nan'):>7.0f}{r['warm'] if r['webgl'] else float('nan'):>8.0f}"
              f"{r['cpu']:>6.2f}{r['drawn'] if r['webgl'] else '-':>6}{r['visible']:>8.0f}"
              f"{r['turned']:>5.0f}/{min(10, r['n'])}{r['drag']:>8.1f}{r['heap']:>8.1f}"
              f"{r['pss']:>7.0f}{r['pss'] / base['pss']:>6.2f}{r['errors']:>7}")  # fmt: skip
    big = max(sizes)
    top = rows[len(sizes) - 1]
    sc = rows[len(sizes)]  # the first variant
    print(f"\n{big} thumbnails (default page, window {window}): posters in {top['posters']:.0f} ms, all turnable in {top['turnable']:.0f} ms, "
          f"a drag issued at {top['issued']:.0f} ms answered at {top['answered']:.0f} ms, on screen at {top['screen']:.0f} ms (target < 2000 ms), "
          f"all in 3D in {top['ready']:.0f} ms (medians of {repeats}), "
          f"{top['warm']:.0f} ms reloaded in a running browser, browser CPU {top['cpu']:.2f} s, {top['drawn']:.0f} drawn in 3D, "
          f"{top['visible']:.0f} on screen, {top['turned']:.0f}/10 turned by mouse drags; "
          f"memory {top['pss']:.0f} MB PSS, JS heap {top['heap']:.1f} MB, vs {base['pss']:.0f} MB posters only; "
          f"{sc['label']} / default: answered ratio {sc['answered'] / top['answered']:.2f}, on screen {sc['screen'] / top['screen']:.2f}, "
          f"3D ratio {sc['ready'] / top['ready']:.2f}, PSS ratio {sc['pss'] / top['pss']:.2f}")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
