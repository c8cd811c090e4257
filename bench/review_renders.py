"""Side-by-side review sheets: corpus models converted and rendered beside their source.

    .venv/bin/python bench/review_renders.py [REL_PATH ...] [--corpus ../shared/corpus]

Converts each model (default: the list below) at --lods 7,20,50 and writes
``bench/_out/review/<name>/contact.png`` (a row for the source and each LOD,
6 turntable frames, the same camera for all rows) plus the other 2D fallbacks,
then one ``bench/_out/review/index.png`` with every model's poster view:
source, lod50, lod20, lod7. Prints one line per model with the silhouette IoU
of each LOD against the source (mean over the 6 views, same camera): a quick
number to go with the look; a failure is reported and the run goes on. For a
person to look at, not a test.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
OUT = ROOT / "bench" / "_out" / "review"

# relative path -> vertical axis of the source (the converter keeps the source's frame)
MODELS = {
    "misc/dinopet.off": "+y",
    "psb/off/381.off": "+y",  # fourleg (a cow)
    "psb/off/1.off": "+z",  # human, modelled Z-up
    "misc/armadillo.off": "+y",
    "psb/off/121.off": "+y",  # octopus
    "psb/off/61.off": "+y",  # airplane
    "psb/off/21.off": "+y",  # cup
    "misc/teapot.obj": "+y",
    "misc/horse.ply": "+z",
    "misc/ogre.obj": "+y",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*")
    ap.add_argument("--corpus", default=str(ROOT.parent / "shared" / "corpus"))
    ap.add_argument("--size", type=int, default=160)
    args = ap.parse_args()
    from dataclasses import replace

    from PIL import Image

    from gltf_thumbs.pipeline import convert
    from gltf_thumbs.renderer import RenderOptions, load_model, render_model
    from gltf_thumbs.renderer.fallbacks import write_fallbacks

    corpus = Path(args.corpus)
    models = {m: MODELS.get(m, "+y") for m in args.models} if args.models else MODELS
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    for rel, up in models.items():
        src = corpus / rel
        name = src.stem
        t = time.perf_counter()
        try:
            glb = OUT / f"{name}.glb"
            convert(src, glb, lods=(7, 20, 50))
            opts = RenderOptions(size=args.size, frames=6, up=up)
            fb = write_fallbacks(glb, OUT / name, opts=opts, compare=src)
            model = load_model(glb)
            small = replace(opts, size=128)
            ref = [
                f.part_ids >= 0
                for f in render_model(replace(load_model(src), bounds=model.bounds), None, small)
            ]
            iou = {}
            for lod in model.lods:
                masks = [f.part_ids >= 0 for f in render_model(model, lod.name, small)]
                iou[lod.name] = np.mean(
                    [(a & b).sum() / max((a | b).sum(), 1) for a, b in zip(ref, masks)]
                )
        except Exception as exc:  # report and go on (ENGINEERING.md lesson 7)
            print(f"{rel:<22} FAILED {type(exc).__name__}: {exc}")
            continue
        rows.append(np.asarray(Image.open(fb.compare).convert("RGB")))
        ious = " ".join(f"{k} {v:.2f}" for k, v in iou.items())
        print(f"{rel:<22} up {up}  silhouette IoU {ious}  {time.perf_counter() - t:5.1f} s  "
              f"{OUT / name / 'contact.png'}")  # fmt: skip
    if rows:
        width = max(r.shape[1] for r in rows)
        rows = [
            np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows
        ]
        Image.fromarray(np.vstack(rows)).save(OUT / "index.png")
        print(f"index: {OUT / 'index.png'} (columns: source, lod50, lod20, lod7)")


if __name__ == "__main__":
    main()
