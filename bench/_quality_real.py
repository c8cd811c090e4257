"""The real/ section of bench_quality.py: real-library assets (issue 13).

For every model of ``corpus/real`` that converts (the others are listed with
their reason): silhouette IoU (14 views, bench/_quality_metrics.py) of the
``--split`` file of LOD 7 / 20 / 50 as read back, and of QEM and gltfpack at
the same bytes (``_quality_alts.at_bytes``, as for the Princeton rows); the
mean CIE76 dE at LOD 20 of the coloured models (bench_colors.py); the shape
and colour targets of issue 13, printed as met / missed. Writes, per model,
bench/_out/quality/real/<name>/compare.png (the source beside each LOD, one
view) and contact.png (every view), by ``renderer.write_fallbacks``, and
bench/_out/quality/real/table.md. Measured tables and what the pictures
show: docs/decisions/real-assets.md.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import _quality_alts as qa
import _quality_metrics as qm
import numpy as np
from bench_colors import source_samples, thumbnail_delta_e
from bench_shapes import REAL as SHAPES

from gltf_thumbs.gltf.glb import glb_bytes
from gltf_thumbs.pipeline import convert
from gltf_thumbs.stages.load import FORMATS, load_mesh

LODS = (7, 20, 50)
METHODS = ("ours", "qem@bytes", "gltfpack@bytes")
CAD = [n for n in SHAPES if n.lower().endswith(".stl")]  # the cube, the module, the machined blocks


def run_model(path: Path, out: Path, cache: Path, samples: int) -> dict:
    """IoU per (method, LOD), bytes, dE at LOD 20 (None: no colour) and the pictures of one model."""
    from bench_quality import file_mesh

    from gltf_thumbs.renderer import write_fallbacks

    mesh = load_mesh(path)
    v, f = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    ref = qm.reference(v, f)
    with tempfile.TemporaryDirectory() as tmp:
        glb = Path(tmp) / f"{path.stem}.glb"
        r = convert(path, glb, lods=LODS)
        write_fallbacks(glb, out / path.stem, compare=path, frames=6)
    gp = qa.Gltfpack(v, f, cache, qa.file_key(path))
    row = {"model": path.name, "faces": len(f), "iou": {}, "bytes": {}}
    for b in LODS:
        data = glb_bytes(None, r.geometry, {}, [b], quantize=True)  # the --split file of LOD b
        vt, ft = file_mesh(data)
        tris = len(ft)
        runs = {
            "ours": (vt, ft, len(data)),
            "qem@bytes": qa.at_bytes(lambda n: qa.qem(v, f, n), len(data), tris, hi=len(f)),
            "gltfpack@bytes": qa.at_bytes(gp.run, len(data), tris, hi=len(f), steps=2),
        }
        for method, (mv, mf, nbytes) in runs.items():
            row["iou"][(method, b)] = qm.silhouette_iou(ref, mv, mf)[0] if len(mf) else 0.0
            row["bytes"][(method, b)] = nbytes
    colored = source_samples(path, samples)
    row["dE20"] = None if colored is None else thumbnail_delta_e(r, 20, *colored)
    return row


def targets(rows: list[dict]) -> list[tuple[str, float, bool]]:
    """(target, measured, met) for the shape and colour targets of issue 13."""
    by = {r["model"]: r for r in rows}
    out = []
    if "BoxTextured.glb" in by:
        worst = min(by["BoxTextured.glb"]["iou"][("ours", b)] for b in LODS)
        out.append(("BoxTextured.glb IoU >= 0.97 at every LOD (worst LOD)", worst, worst >= 0.97))
    cad = [by[n]["iou"][("ours", 20)] for n in CAD if n in by]
    if cad:
        name = f"CAD STL ({len(cad)}/{len(CAD)}) mean IoU >= 0.92 at LOD 20"
        out.append((name, float(np.mean(cad)), float(np.mean(cad)) >= 0.92))
    de = [r["dE20"] for r in rows if r["dE20"] is not None]
    if de:
        med = statistics.median(de)
        out.append((f"median dE <= 15 at LOD 20 ({len(de)} coloured models)", med, med <= 15))
    return out


def table(rows: list[dict], failed: dict[str, str]) -> str:
    head = " | ".join(f"{m.split('@')[0]} {b}" for b in LODS for m in METHODS)
    lines = [f"| model | faces | {head} | KB 7/20/50 | dE 20 |",
             "|---" * (4 + len(LODS) * len(METHODS)) + "|"]  # fmt: skip
    for r in rows:
        cells = " | ".join(f"{r['iou'][(m, b)]:.3f}" for b in LODS for m in METHODS)
        kb = "/".join(f"{r['bytes'][('ours', b)] / 1024:.1f}" for b in LODS)
        de = "-" if r["dE20"] is None else f"{r['dE20']:.1f}"
        lines.append(f"| {r['model']} | {r['faces']} | {cells} | {kb} | {de} |")
    if rows:
        mean = " | ".join(
            f"{np.mean([r['iou'][(m, b)] for r in rows]):.3f}" for b in LODS for m in METHODS
        )
        lines.append(f"| mean ({len(rows)}) | | {mean} | | |")
    lines.append(
        "\nIoU: silhouette IoU over 14 views; qem / gltfpack at the bytes of our LOD's --split file."
    )
    for name, reason in failed.items():
        lines.append(f"- not converted: {name}: {reason}")
    lines.append("\nTargets (issue 13):")
    for name, value, met in targets(rows):
        lines.append(f"- {name}: {value:.3f} {'met' if met else 'MISSED'}")
    return "\n".join(lines)


def run(corpus: Path, out: Path, samples: int = 5000) -> str | None:
    """The real/ section: prints and writes its table; None (with a printed reason) without real/."""
    folder = corpus / "real"
    if not folder.is_dir():
        print(f"real/ section skipped: no folder {folder}")
        return None
    models = sorted(p for p in folder.iterdir() if p.suffix.lower() in FORMATS)
    rows, failed = [], {}
    for path in models:
        t = time.perf_counter()
        try:
            rows.append(run_model(path, out / "real", out / "cache", samples))
        except Exception as exc:  # a model that does not convert is listed with its reason
            failed[path.name] = f"{type(exc).__name__}: {exc}"
            print(f"{path.name:>24}: not converted: {failed[path.name]}", flush=True)
            continue
        ious = "  ".join(f"LOD{b} {rows[-1]['iou'][('ours', b)]:.3f}" for b in LODS)
        print(f"{path.name:>24}: {time.perf_counter() - t:5.1f} s  {ious}", flush=True)
    text = table(rows, failed)
    (out / "real").mkdir(parents=True, exist_ok=True)
    (out / "real" / "table.md").write_text(
        f"# Thumbnail fidelity, real/ ({len(rows)} models)\n\n{text}\n"
    )
    print(f"\n## real/\n\n{text}\n\nwrote {out}/real/table.md and <model>/compare.png, contact.png")
    return text
