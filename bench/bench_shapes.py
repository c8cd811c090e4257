"""Silhouette IoU of man-made shapes, superellipse cross-sections off (A) and on (B).

    python bench/bench_shapes.py [--corpus ../shared/corpus] [--models NAME,...] [--princeton]

For the CAD and box models of ``corpus/real`` (or, with ``--princeton``, every
Princeton model of the corpus), the mean silhouette IoU over the 14 views of
bench/_quality_metrics.py at LOD 7 / 20 / 50, with ``describe.flat_share`` off
(every part an ellipse stack, as before) and at its default, in one run; the
models whose IoU changes by more than 0.001 are listed. The measured tables
are in docs/decisions/describe.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _quality_metrics as qm  # noqa: E402
from bench_quality import LODS, thumbnail_mesh  # noqa: E402

from gltf_thumbs.options import Options  # noqa: E402
from gltf_thumbs.pipeline import convert  # noqa: E402
from gltf_thumbs.stages.load import load_mesh  # noqa: E402

REAL = [
    "BoxTextured.glb",
    "20mm-xyz-cube.stl",
    "ADIS16480.STL",
    "featuretype.STL",
    "angle_block.STL",
]


def ious(path: Path, options: Options, ref) -> list[float]:
    r = convert(path, lods=LODS, options=options)
    return [qm.silhouette_iou(ref, *thumbnail_mesh(r.geometry, b))[0] for b in LODS]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--models", default="")
    ap.add_argument("--princeton", action="store_true")
    args = ap.parse_args()
    corpus = Path(args.corpus)
    if args.princeton:
        index = json.loads((corpus / "index.json").read_text())
        paths = [corpus / e["path"] for e in index if e["path"].startswith("psb/")]
    else:
        paths = [corpus / "real" / n for n in REAL]
    if args.models:
        keep = set(args.models.split(","))
        paths = [p for p in paths if p.name in keep or p.stem in keep]
    base = Options()
    off = replace(base, describe=replace(base.describe, flat_share=2.0))
    rows = []
    for path in paths:
        mesh = load_mesh(path)
        ref = qm.reference(mesh.vertices, mesh.faces)
        a, b = ious(path, off, ref), ious(path, base, ref)
        rows.append((path.name, a, b))
        print(
            f"{path.name:28s} " + "  ".join(f"{x:.3f}->{y:.3f}" for x, y in zip(a, b)), flush=True
        )
    a = np.array([r[1] for r in rows])
    b = np.array([r[2] for r in rows])
    print("\n| LOD | models | IoU off | IoU on | B better | worst change |")
    print("| --- | --- | --- | --- | --- | --- |")
    for j, lod in enumerate(LODS):
        d = b[:, j] - a[:, j]
        worst = rows[int(np.argmin(d))][0]
        print(f"| {lod} | {len(rows)} | {a[:, j].mean():.4f} | {b[:, j].mean():.4f} | "
              f"{(d > 1e-3).mean():.0%} | {d.min():+.4f} ({worst}) |")  # fmt: skip
    changed = [r[0] for r in rows if np.abs(np.subtract(r[2], r[1])).max() > 1e-3]
    print("changed by more than 0.001:", ", ".join(changed) or "none")


if __name__ == "__main__":
    main()
