"""Benchmark of the headless renderer: a 12-frame 256 px turntable of a thumbnail.

    .venv/bin/python bench/bench_render.py [GLB ...] [--lod 50] [--repeat 5]

With no GLB, converts the bundled example figure (and dinopet from the corpus
when ../shared/corpus exists) at --lods 7,20,50 into bench/_out/. Prints one
table row per file: import time of pyrender (once per process), the first
turntable (context + shader compile), then the median and the max of
``--repeat`` warm ``gltf_thumbs.render(...)`` calls (load the glb + 12 frames),
their median CPU time, the median per frame, and the ratio to the 1 s target.
The machine is shared: the header prints the load average, and the wall
times should be read with it. Also times the
2D fallbacks (``write_fallbacks``: every LOD, poster, contact sheet, WebP).
A script, not a timed test (ENGINEERING.md lesson 8).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "_out"
CORPUS = ROOT.parent / "shared" / "corpus"
sys.path.insert(0, str(ROOT))  # the working tree, not an installed copy


def _inputs(args) -> list[Path]:
    if args.glb:
        return [Path(p) for p in args.glb]
    from gltf_thumbs.pipeline import convert

    OUT.mkdir(parents=True, exist_ok=True)
    sources = [OUT / "figure.obj"]
    subprocess.run([sys.executable, "-m", "gltf_thumbs.example", str(sources[0])], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    for extra in ("misc/dinopet.off", "psb/off/381.off"):
        if (CORPUS / extra).exists():
            sources.append(CORPUS / extra)
    out = []
    for src in sources:
        glb = OUT / (src.stem + ".glb")
        convert(src, glb, lods=(7, 20, 50))
        out.append(glb)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("glb", nargs="*")
    ap.add_argument("--lod", default="50")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--backend", default=os.environ.get("PYOPENGL_PLATFORM", "osmesa"))
    args = ap.parse_args()
    t0 = time.perf_counter()
    from gltf_thumbs.renderer import backend as render_backend

    render_backend.choose(args.backend)
    import pyrender  # noqa: F401

    t_import = time.perf_counter() - t0
    from gltf_thumbs.gltf.container import read_gltf
    from gltf_thumbs.renderer import render
    from gltf_thumbs.renderer.fallbacks import write_fallbacks
    from gltf_thumbs.renderer.model import load_model

    print(f"backend {args.backend}, {args.frames} frames of {args.size} px, LOD {args.lod}, "
          f"median of {args.repeat}; pyrender import {t_import:.2f} s (once per process)")  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times grow with it; "
          "cpu s = this process's CPU time, llvmpipe threads included)")  # fmt: skip
    head = (f"{'file':<16}{'cyl':>5}{'parts':>6}{'tris':>7}{'first s':>9}{'median s':>10}{'max s':>8}"
            f"{'cpu s':>8}{'ms/frame':>10}{'vs 1 s':>8}{'fallbacks s':>13}")  # fmt: skip
    print(head)
    print("-" * len(head))
    for glb in _inputs(args):
        lod = load_model(glb).lod(int(args.lod) if args.lod.isdigit() else args.lod)
        tris = sum(len(p.faces) for p in lod.parts)
        doc, _ = read_gltf(glb)
        scene = next((s for s in doc["scenes"] if s.get("name") == lod.name), {})
        cyl = (scene.get("extras") or {}).get("gltf_thumbs", {}).get("count", "?")

        def once(name: str = lod.name, glb: Path = glb) -> tuple[float, float]:
            t, c = time.perf_counter(), time.process_time()
            render(glb, lod=name, frames=args.frames, size=args.size, backend=args.backend)
            return time.perf_counter() - t, time.process_time() - c

        first = once()[0]
        runs = [once() for _ in range(args.repeat)]
        times = [w for w, _ in runs]
        med = statistics.median(times)
        cpu = statistics.median(c for _, c in runs)
        t = time.perf_counter()
        write_fallbacks(glb, OUT / (glb.stem + "_render"))
        fb = time.perf_counter() - t
        print(f"{glb.stem[:15]:<16}{cyl:>5}{len(lod.parts):>6}{tris:>7}{first:>9.3f}{med:>10.3f}{max(times):>8.3f}"
              f"{cpu:>8.3f}{1000 * med / args.frames:>10.1f}{med / 1.0:>8.2f}{fb:>13.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
