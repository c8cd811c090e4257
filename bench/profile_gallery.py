"""Where a gallery page's time goes: a Chrome trace of one load, as tables.

    python bench/profile_gallery.py PAGE.html [--query ?mode=blit] [--until ready|turnable]
                                   [--trace out.json] [--window 1920x1080] [--idle 3]

Opens PAGE in Debian's headless Chromium (tests/chromium.py, SwiftShader),
records a trace over CDP (Tracing.start: toplevel, devtools.timeline,
blink.user_timing, v8) from navigation until the page is ready, and prints,
for the page's main thread and its dedicated worker thread, the busy time
per 250 ms window (ms of top-level tasks in the window) and the longest
kinds of work (EvaluateScript, FunctionCall, ParseHTML, Layout, image
decodes, ...: self time summed by event name). Times are ms after the
navigation (the trace's ``navigationStart`` mark). ``performance.mark``s of
gallery.js (``gt-*``) are listed too. The viewport is the bench's (every
cell on screen; ``--window WxH`` another, e.g. 1920x1080 with the bench's
compact ``fit.html``). Uses the bench's library when PAGE is omitted.

``--idle S``: once the page is ready (and 1 s later), S more seconds of an
idle page are traced with the compositor's categories (viz, cc, gpu) and
their frames counted: Display::DrawAndSwap (frames the display compositor
drew), SkiaOutputSurfaceImplOnGpu::SwapBuffers (their cost in the GPU
process), BeginMainFrame (frames the page's main thread took part in), and
the tasks per thread. An idle page should draw no frames.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import chromium  # noqa: E402

CATEGORIES = [
    "toplevel",
    "devtools.timeline",
    "blink.user_timing",
    "v8",
    "disabled-by-default-devtools.timeline",
]
if os.environ.get("GT_TRACE_GPU"):
    CATEGORIES += ["gpu", "viz", "cc", "gpu.service", "disabled-by-default-gpu.service", "skia"]


def record(
    page_path: Path, query: str, until: str, viewport, blank: bool, drag: bool, idle: float = 0
) -> list[dict]:
    with chromium.launch(viewport=viewport) as (ctx, _):
        page = ctx.new_page()
        if blank:  # what bench_gallery does (to read the CPU counters before the page)
            page.goto("about:blank")
        cdp = ctx.new_cdp_session(page)
        cats = CATEGORIES + (["viz", "cc", "gpu"] if idle else [])
        cdp.send("Tracing.start", {"transferMode": "ReturnAsStream",
                                   "traceConfig": {"includedCategories": cats}})  # fmt: skip
        page.goto(page_path.as_uri() + query)
        cond = {"ready": "document.documentElement.dataset.gtReady === '1'",
                "turnable": "window.GTGallery && GTGallery.state.turnableMs !== null"}[until]  # fmt: skip
        if drag:  # as bench_gallery: drag the middle cell by 60 px as soon as all are turnable
            page.wait_for_function("window.GTGallery && GTGallery.state.turnableMs !== null",
                                   timeout=120000, polling=10)  # fmt: skip
            n = page.evaluate("GTGallery.state.models")
            box = page.locator(".gt-view").nth(n // 2).bounding_box()
            x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
            page.evaluate("performance.mark('gt-bench-drag-sent')")
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x + 60, y)
            page.mouse.up()
            page.evaluate("performance.mark('gt-bench-drag-done')")
        page.wait_for_function(cond, timeout=120000, polling=20)
        page.wait_for_timeout(200)
        if idle:
            page.wait_for_timeout(1000)
            page.evaluate("performance.mark('gt-idle-start')")
            page.wait_for_timeout(int(idle * 1000))
            page.evaluate("performance.mark('gt-idle-end')")
        if drag:
            print(
                "probe cell paints [ms, az, kind]:", page.evaluate(f"GTGallery.cell({n // 2}).log")
            )
        done = {}
        cdp.on("Tracing.tracingComplete", lambda e: done.update(e))
        cdp.send("Tracing.end")
        while "stream" not in done:
            page.wait_for_timeout(50)
        chunks = []
        while True:
            r = cdp.send("IO.read", {"handle": done["stream"]})
            chunks.append(r["data"])
            if r.get("eof"):
                break
        cdp.send("IO.close", {"handle": done["stream"]})
    data = json.loads("".join(chunks))
    return data["traceEvents"] if isinstance(data, dict) else data


def analyse(events: list[dict], window_ms: float = 250.0) -> None:
    names = {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "thread_name":
            names[(e["pid"], e["tid"])] = e["args"]["name"]
    nav = [
        e
        for e in events
        if e.get("name") == "navigationStart" and "frame" in json.dumps(e.get("args", {}))
    ]
    t0 = min(e["ts"] for e in nav) if nav else min(e["ts"] for e in events if e.get("ts"))
    marks = sorted((e["ts"], e["name"]) for e in events
                   if e.get("cat", "").startswith("blink.user_timing") and e["name"].startswith("gt-"))  # fmt: skip
    threads = {
        k: v
        for k, v in names.items()
        if v in ("CrRendererMain", "Compositor") or v.startswith("DedicatedWorker")
    }
    # the page's renderer process: the one whose main thread has our marks
    pids = {e["pid"] for e in events if e.get("name", "").startswith("gt-")}
    for (pid, tid), tname in sorted(threads.items(), key=lambda kv: kv[1]):
        if pids and pid not in pids:
            continue
        evs = [e for e in events if e.get("pid") == pid and e.get("tid") == tid and e.get("ph") == "X"
               and "dur" in e and e["ts"] >= t0]  # fmt: skip
        # outermost tasks only (RunTask and ThreadControllerImpl::RunTask nest: one task)
        top, end_prev = [], -1.0
        for e in sorted(evs, key=lambda e: (e["ts"], -e["dur"])):
            if e["name"] in ("RunTask", "ThreadControllerImpl::RunTask", "ThreadPool_RunTask"):
                if e["ts"] >= end_prev:
                    top.append(e)
                    end_prev = e["ts"] + e["dur"]
        if not top:
            continue
        print(f"\n== {tname} (pid {pid} tid {tid}): {len(top)} tasks, "
              f"{sum(e['dur'] for e in top) / 1000:.0f} ms busy")  # fmt: skip
        end = max((e["ts"] + e["dur"] - t0) / 1000 for e in top)
        busy = defaultdict(float)
        for e in top:
            a, b = (e["ts"] - t0) / 1000, (e["ts"] + e["dur"] - t0) / 1000
            w = int(a // window_ms)
            while w * window_ms < b:
                lo, hi = max(a, w * window_ms), min(b, (w + 1) * window_ms)
                busy[w] += max(0.0, hi - lo)
                w += 1
        print("  busy ms per window: " + "  ".join(
            f"{w * window_ms:.0f}:{busy[w]:.0f}" for w in range(int(end // window_ms) + 1)))  # fmt: skip
        long = sorted(top, key=lambda e: -e["dur"])[:8]
        print("  longest tasks: " + ", ".join(f"{e['dur'] / 1000:.0f} ms at {(e['ts'] - t0) / 1000:.0f}"
                                               for e in long))  # fmt: skip
        # self time by name (children subtracted), nested events only
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        self_t = defaultdict(float)
        count = defaultdict(int)
        stack: list[list] = []
        for e in evs:
            while stack and stack[-1][0]["ts"] + stack[-1][0]["dur"] <= e["ts"]:
                stack.pop()
            if stack:
                stack[-1][1] -= e["dur"]
            item = [e, e["dur"]]
            stack.append(item)
            count[e["name"]] += 1
            self_t[id(item)] = 0  # placeholder so item stays referenced
            e["_item"] = item
        by = defaultdict(float)
        for e in evs:
            by[e["name"]] += max(0, e["_item"][1]) / 1000
        rows = sorted(by.items(), key=lambda kv: -kv[1])[:14]
        print("  self ms by event: " + ", ".join(f"{k} {v:.0f} ({count[k]})" for k, v in rows))
    if marks:
        print("\nmarks: " + ", ".join(f"{n} {(ts - t0) / 1000:.0f}" for ts, n in marks))
    idle = dict((n, ts) for ts, n in marks if n in ("gt-idle-start", "gt-idle-end"))
    if len(idle) == 2:
        idle_table(events, names, idle["gt-idle-start"], idle["gt-idle-end"])


FRAME_EVENTS = ("Display::DrawAndSwap", "SkiaOutputSurfaceImplOnGpu::SwapBuffers", "BeginMainFrame",
                "ProxyMain::BeginMainFrame")  # fmt: skip


def idle_table(events: list[dict], names: dict, a: float, b: float) -> None:
    """Frames and tasks between the gt-idle-start and gt-idle-end marks (--idle)."""
    secs = (b - a) / 1e6
    inside = [e for e in events if e.get("ph") == "X" and "dur" in e and a <= e["ts"] < b]
    print(f"\n== idle page, {secs:.1f} s after ready (--idle)")
    for name in FRAME_EVENTS:
        ev = [e for e in inside if e["name"] == name]
        print(
            f"  {name}: {len(ev)} ({len(ev) / secs:.1f}/s), {sum(e['dur'] for e in ev) / 1000:.0f} ms"
        )
    tasks = defaultdict(lambda: [0, 0.0])
    for e in inside:
        if e["name"] in ("ThreadControllerImpl::RunTask", "ThreadPool_RunTask", "RunTask"):
            t = tasks[names.get((e["pid"], e["tid"]), "?")]
            t[0] += 1
            t[1] += e["dur"] / 1000
    busiest = sorted(tasks.items(), key=lambda kv: -kv[1][0])[:8]
    print("  tasks per thread: " + ", ".join(f"{k} {n} ({ms:.0f} ms)" for k, (n, ms) in busiest))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "page", nargs="?", default=str(ROOT / "bench" / "_out" / "gallery" / "n100" / "index.html")
    )
    ap.add_argument("--query", default="")
    ap.add_argument("--until", default="ready", choices=("ready", "turnable"))
    ap.add_argument("--trace", help="also save the raw trace (chrome://tracing, Perfetto)")
    ap.add_argument(
        "--drag",
        action="store_true",
        help="drag the middle cell once all are turnable (the bench's probe)",
    )
    ap.add_argument(
        "--blank", action="store_true", help="navigate to about:blank first, as the bench does"
    )
    ap.add_argument(
        "--height", type=int, default=2900, help="viewport height (the bench's: every cell)"
    )
    ap.add_argument("--window", help="WxH viewport instead of 1984 x --height (e.g. 1920x1080)")
    ap.add_argument("--idle", type=float, default=0, help="trace S s of the idle page after ready")
    args = ap.parse_args()
    why = chromium.missing()
    if why:
        print(f"profile_gallery: {why}", file=sys.stderr)
        return 3
    events = record(
        Path(args.page).resolve(),
        args.query,
        args.until,
        tuple(int(v) for v in args.window.lower().split("x"))
        if args.window
        else (1984, args.height),
        args.blank,
        args.drag,
        args.idle,
    )
    if args.trace:
        Path(args.trace).write_text(json.dumps(events))
    analyse(events)
    return 0


if __name__ == "__main__":
    sys.exit(main())
