"""The instanced glb's encodings: silhouette IoU and bytes per LOD (docs/decisions/instanced.md).

    python bench/bench_instanced.py --corpus ../shared/corpus [--models 1,81] [--variants all]

Every Princeton model of the corpus is converted once (default options);
then each variant of ``InstancedOptions`` writes its ``--split`` instanced
LOD files, our renderer's reader expands them to triangles (the file as a
viewer sees it), and the silhouette IoU over 14 views against the source
(bench/_quality_metrics.py) and the bytes are measured, beside the baked
``--split`` files of the same run. Prints medians per LOD and the median
per-model difference to the baked file (and to the default variant), then
each variant's silhouette IoU against the baked file's own silhouettes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _quality_metrics as qm  # noqa: E402
from bench_quality import psb_entries  # noqa: E402

from gltf_thumbs.gltf.glb import glb_bytes  # noqa: E402
from gltf_thumbs.gltf.instanced import instanced_glb_bytes  # noqa: E402
from gltf_thumbs.options import InstancedOptions, Options  # noqa: E402
from gltf_thumbs.pipeline import convert  # noqa: E402
from gltf_thumbs.renderer import load_model  # noqa: E402

LODS = (7, 20, 50)
D = InstancedOptions()
GRID = tuple(round(1 - 0.05 * i, 2) for i in range(17))  # 1.0 .. 0.2 in steps of 0.05
VARIANTS = {
    "default": D,
    "family of 4 (before)": dataclasses.replace(
        D, tapers=(1.0, 0.75, 0.5, 0.25), per_class=12, max_classes=4, class_gain=0.0
    ),  # fmt: skip
    "1 class a LOD": dataclasses.replace(D, max_classes=1),
    "at most 3 classes": dataclasses.replace(D, max_classes=3),
    "no gain rule": dataclasses.replace(D, class_gain=0.0),
    "at most 1 class in 10": dataclasses.replace(D, per_class=10),
    "up to 4 gain 0.2": dataclasses.replace(D, max_classes=4, class_gain=0.2),
    "no taper": dataclasses.replace(D, tapers=(1.0,)),
    "17 tapers 4 classes": dataclasses.replace(D, tapers=GRID, max_classes=4),
    "short rotations": dataclasses.replace(D, rotation_bits=16),
    "nseg 8": dataclasses.replace(D, nseg=8),
    "no area growth": dataclasses.replace(D, area_rings=False),
    "fit to slices": dataclasses.replace(D, fit="slices"),
}


def triangles_of(data: bytes, budget: int):
    with tempfile.NamedTemporaryFile(suffix=".glb") as fh:
        fh.write(data)
        fh.flush()
        lod = load_model(fh.name).lod(budget)
    off, vs, fs = 0, [], []
    for p in lod.parts:
        vs.append(p.positions.astype(np.float64))
        fs.append(p.faces.astype(np.int64) + off)
        off += len(p.positions)
    return np.vstack(vs), np.vstack(fs)


def run_model(path: Path, variants: dict) -> list[dict]:
    src = trimesh.load(path, process=False)
    ref = qm.reference(np.asarray(src.vertices), np.asarray(src.faces))
    r = convert(path, lods=LODS, options=Options())
    rows = []
    for budget in LODS:
        baked = glb_bytes(None, r.geometry, {}, [budget], quantize=True)
        files = {"baked": baked}
        files.update({name: instanced_glb_bytes(r.descriptor, r.geometry.thumbnails, {}, opts,
                                                [budget], store_descriptor=False)
                      for name, opts in variants.items()})  # fmt: skip
        ref_baked = qm.reference(*triangles_of(baked, budget))  # the baked file's own silhouettes
        for name, data in files.items():
            tris = triangles_of(data, budget)
            iou, _ = qm.silhouette_iou(ref, *tris)
            rows.append({"model": path.stem, "lod": budget, "variant": name, "iou": iou,
                         "iou_baked": qm.silhouette_iou(ref_baked, *tris)[0], "bytes": len(data)})  # fmt: skip
    whole = instanced_glb_bytes(r.descriptor, r.geometry.thumbnails, {}, D, settings={})
    rows.append({"model": path.stem, "lod": 0, "variant": "whole", "bytes": len(whole),
                 "baked_whole": len(r.glb)})  # fmt: skip
    return rows


def table(rows: list[dict], variants: list[str]) -> str:
    out = ["| variant | " + " | ".join(f"LOD {b} IoU (vs baked, vs default) | bytes" for b in LODS) + " |",
           "|---|" + "---|---|" * len(LODS)]  # fmt: skip
    for v in ["baked", *variants]:
        cells = []
        for b in LODS:
            at = {r["model"]: r for r in rows if r["lod"] == b}
            mine = [r for r in rows if r["lod"] == b and r["variant"] == v]
            base = {r["model"]: r for r in rows if r["lod"] == b and r["variant"] == "baked"}
            dflt = {r["model"]: r for r in rows if r["lod"] == b and r["variant"] == "default"}
            d_b = np.median([r["iou"] - base[r["model"]]["iou"] for r in mine])
            d_d = np.median([r["iou"] - dflt[r["model"]]["iou"] for r in mine]) if dflt else 0
            worst = min(r["iou"] - base[r["model"]]["iou"] for r in mine)
            cells.append(f"{np.median([r['iou'] for r in mine]):.3f} ({d_b:+.3f}, {d_d:+.3f}; "
                         f"worst {worst:+.3f}) | {np.median([r['bytes'] for r in mine]):.0f}")  # fmt: skip
            del at
        out.append(f"| {v} | " + " | ".join(cells) + " |")
    out += ["\nSilhouette IoU against the baked file of the same LOD (14 views), median (worst):\n",
            "| variant | " + " | ".join(f"LOD {b}" for b in LODS) + " |", "|---|" + "---|" * len(LODS)]  # fmt: skip
    for v in variants:
        got = [[r["iou_baked"] for r in rows if r["lod"] == b and r["variant"] == v] for b in LODS]
        out.append(
            f"| {v} | " + " | ".join(f"{np.median(g):.3f} ({min(g):.3f})" for g in got) + " |"
        )
    whole = [r for r in rows if r["variant"] == "whole"]
    out.append(f"\nWhole 3-LOD file with the parts descriptor, median: instanced "
               f"{np.median([r['bytes'] for r in whole]):.0f} B, baked "
               f"{np.median([r['baked_whole'] for r in whole]):.0f} B.")  # fmt: skip
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--models", default="", help="comma-separated Princeton ids (default: all)")
    ap.add_argument("--variants", default="all", help="comma-separated names, or all")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "_out" / "instanced"))
    args = ap.parse_args()
    corpus = Path(args.corpus)
    entries = psb_entries(corpus, args.models)
    names = list(VARIANTS) if args.variants == "all" else args.variants.split(",")
    variants = {n: VARIANTS[n] for n in names}
    rows, t0 = [], time.perf_counter()
    for e in entries:
        t = time.perf_counter()
        rows += run_model(corpus / e["path"], variants)
        print(f"{Path(e['path']).stem:>4}: {time.perf_counter() - t:5.1f} s", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(rows, indent=0))
    text = table(rows, names)
    print(f"\n{len(entries)} models, {time.perf_counter() - t0:.0f} s\n{text}")
    (out / "table.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
