"""A/B of option changes on our thumbnails only (no alternatives): fast iteration.

    python bench/_quality_ab.py --corpus ../shared/corpus describe.trim=0 geometry.rings=ends

Prints, per LOD, the mean silhouette IoU, Chamfer, worst part and split-file
bytes of the default options (A) and of the options with every KEY=VALUE
applied (B), and the share of models where B beats A on IoU.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _quality_metrics as qm  # noqa: E402
from bench_quality import LODS, psb_entries, thumbnail_mesh  # noqa: E402

from gltf_thumbs.gltf.glb import glb_bytes  # noqa: E402
from gltf_thumbs.options import Options, with_preset  # noqa: E402
from gltf_thumbs.pipeline import convert  # noqa: E402


def variant(settings: list[str]) -> Options:
    opts = Options()
    for item in settings:
        key, value = item.split("=", 1)
        if key == "preset":
            opts = with_preset(opts, value)
            continue
        stage, field = key.split(".")
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            pass
        opts = replace(opts, **{stage: replace(getattr(opts, stage), **{field: value})})
    return opts


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--models", default="")
    ap.add_argument("--base", default="", help="KEY=VALUE,... for A (default: the defaults)")
    ap.add_argument("--train", action="store_true",
                    help="the 76 psb-train/ models (corpus/psb-train/index.json) instead of psb/")  # fmt: skip
    ap.add_argument("settings", nargs="*")
    args = ap.parse_args()
    corpus = Path(args.corpus)
    entries = psb_entries(corpus, args.models, args.train)
    opts = {"A": variant(list(filter(None, args.base.split(",")))), "B": variant(args.settings)}
    res = {(v, b): [] for v in opts for b in LODS}
    for e in entries:
        path = corpus / e["path"]
        src = trimesh.load(path, process=False)
        seg = np.loadtxt(corpus / sorted(e["human_segmentations"])[0], dtype=np.int64)
        ref = qm.reference(src.vertices, src.faces, seg if len(seg) == len(src.faces) else None)
        line = []
        for v, o in opts.items():
            r = convert(path, lods=LODS, options=o)
            for b in LODS:
                m = qm.evaluate(ref, *thumbnail_mesh(r.geometry, b))
                m["bytes"] = len(
                    glb_bytes(None, r.geometry, {}, [b], quantize=o.geometry.quantize)
                )  # the --split file
                m["all"] = r.size
                res[(v, b)].append(m)
                line.append(f"{v}{b} {m['iou']:.3f}")
        print(f"{path.stem:>4} " + " ".join(line), flush=True)
    for b in LODS:
        a, bb = res[("A", b)], res[("B", b)]

        def mean(rs, k):
            return np.nanmean([r[k] for r in rs])

        wins = np.mean([y["iou"] > x["iou"] for x, y in zip(a, bb)])
        print(
            f"LOD {b:>2}: IoU {mean(a, 'iou'):.3f} -> {mean(bb, 'iou'):.3f} (B better on {wins:.0%}), "
            f"Chamfer {mean(a, 'chamfer'):.4f} -> {mean(bb, 'chamfer'):.4f}, "
            f"worst {mean(a, 'worst_part'):.4f} -> {mean(bb, 'worst_part'):.4f}, "
            f"parts kept {mean(a, 'parts_kept'):.2f} -> {mean(bb, 'parts_kept'):.2f}, "
            f"KB {mean(a, 'bytes') / 1024:.1f} -> {mean(bb, 'bytes') / 1024:.1f}"
        )
    print(
        f"whole glb median KB: {np.median([r['all'] for r in res[('A', LODS[0])]]) / 1024:.1f} -> "
        f"{np.median([r['all'] for r in res[('B', LODS[0])]]) / 1024:.1f}"
    )


if __name__ == "__main__":
    main()
