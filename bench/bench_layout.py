"""Bytes and silhouette IoU of the baked glb's layout over the Princeton models (a table).

    .venv/bin/python bench/bench_layout.py --corpus ../shared/corpus [--models 1,21,101]
                                           [--geometry sagitta_px=1.0,nseg=10] [--json out.json]

Converts each Princeton model of the corpus index once (LODs 7, 20, 50, the
default options, or ``--geometry`` overrides of GeometryOptions), then
writes convert's whole glb and each ``--split`` LOD file and measures each
split file's silhouette IoU (14 views, bench/_quality_metrics.py) as our
renderer reads it back from its bytes: what a layout change costs in
precision, without bench_quality's alternatives (QEM, gltfpack) around it.
Prints per model (with ``--models``) and the medians of the bytes (whole
file, its JSON chunk, and each split file) and the means of the IoU; run it
on two trees for an A/B (docs/decisions/gltf.md has the tables).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _quality_metrics as qm  # noqa: E402
from bench_quality import file_mesh, psb_entries  # noqa: E402

from gltf_thumbs.gltf.container import unpack_glb  # noqa: E402
from gltf_thumbs.gltf.glb import glb_bytes  # noqa: E402
from gltf_thumbs.options import GeometryOptions, Options  # noqa: E402
from gltf_thumbs.pipeline import convert  # noqa: E402

LODS = (7, 20, 50)


def overrides(text: str) -> dict:
    """``k=v,k=v`` -> GeometryOptions fields, each value parsed as its default's type."""
    out = {}
    for item in filter(None, text.split(",")):
        key, value = item.split("=", 1)
        kind = type(getattr(GeometryOptions(), key))
        out[key] = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
    return out


def run_model(path: Path, options: Options) -> dict:
    src = trimesh.load(path, process=False)
    ref = qm.reference(np.asarray(src.vertices), np.asarray(src.faces), None)
    r = convert(path, lods=LODS, options=options)
    quantize = options.geometry.quantize
    gltf, _ = unpack_glb(r.glb)
    row = {
        "model": path.stem,
        "whole": r.size,
        "json": len(json.dumps(gltf, separators=(",", ":"))),
    }
    for lod in LODS:
        data = glb_bytes(None, r.geometry, {}, [lod], quantize=quantize, colors=r.descriptor.colors)
        row[f"split{lod}"] = len(data)
        row[f"iou{lod}"] = qm.silhouette_iou(ref, *file_mesh(data))[0]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--models", default="", help="comma-separated Princeton ids (default: all)")
    ap.add_argument("--geometry", default="", help="GeometryOptions overrides, k=v,k=v")
    ap.add_argument("--json", default="", help="also write the rows here")
    args = ap.parse_args()
    corpus = Path(args.corpus)
    entries = psb_entries(corpus, args.models)
    options = Options()
    options = replace(options, geometry=replace(options.geometry, **overrides(args.geometry)))
    rows = [run_model(corpus / e["path"], options) for e in entries]
    keys = [k for k in rows[0] if k != "model"]
    print("| model | " + " | ".join(keys) + " |\n|" + "---|" * (len(keys) + 1))
    if args.models:
        for r in rows:
            print(f"| {r['model']} | " + " | ".join(f"{r[k]:.4g}" for k in keys) + " |")
    print(f"| median ({len(rows)}) | " + " | ".join(
        f"{np.mean([r[k] for r in rows]):.4f}" if k.startswith("iou")
        else f"{np.median([r[k] for r in rows]):.0f}" for k in keys) + " |")  # fmt: skip
    print("(bytes: medians; iou: means)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=0))


if __name__ == "__main__":
    main()
