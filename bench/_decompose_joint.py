"""The thumbnails' side of the decomposition bench (bench_decompose.py):
parts rendered per model (``--render``), thumbnail fidelity per bent-part
setting (``--thumbs``) and the joint objective, RI error and silhouette IoU
per option set in one run (``--joint``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
from bench_decompose import load_mesh, rand_index_error, read_seg

from gltf_thumbs.options import DecomposeOptions
from gltf_thumbs.types import Mesh


def render_parts(mesh: Mesh, labels: np.ndarray, out: Path, size: int = 320, colors=None) -> None:
    """Two views of the mesh, one colour per part: along its least and its
    middle principal axis, so flat and long models show their parts."""

    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    import pyrender
    import trimesh
    from PIL import Image

    if colors is None:
        rng = np.random.default_rng(1)
        pal = rng.uniform(0.15, 1.0, (int(labels.max()) + 1, 3))
        pal[0] = (0.8, 0.8, 0.8)
        colors = pal[labels]
    v = mesh.vertices - mesh.vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(v[:: max(1, len(v) // 5000)], full_matrices=False)
    f = mesh.faces
    imgs = []
    r = pyrender.OffscreenRenderer(size, size)
    for view in (vt, vt[[0, 2, 1]]):
        w = v @ view.T
        w = w / np.abs(w).max()
        tm = trimesh.Trimesh(
            w[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3), process=False
        )
        tm.visual.face_colors = (np.c_[colors, np.ones(len(f))] * 255).astype(np.uint8)
        scene = pyrender.Scene(ambient_light=(0.5, 0.5, 0.5), bg_color=(1.0, 1.0, 1.0, 1.0))
        scene.add(pyrender.Mesh.from_trimesh(tm, smooth=False))
        cam = np.eye(4)
        cam[2, 3] = 3.0
        scene.add(pyrender.PerspectiveCamera(yfov=0.75), pose=cam)
        scene.add(pyrender.DirectionalLight(intensity=2.5), pose=cam)
        imgs.append(r.render(scene)[0])
    r.delete()
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(imgs, axis=1)).save(out)


def thumbs_table(entries, corpus: Path, variants: list[tuple[str, DecomposeOptions]]) -> None:
    """Thumbnail fidelity of the whole pipeline per decomposition variant:
    silhouette IoU and Chamfer distance (bench/_quality_metrics.py), mean
    over the LODs 7, 20, 50."""
    import dataclasses

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _quality_metrics as qm

    from gltf_thumbs.options import Options
    from gltf_thumbs.pipeline import convert
    from gltf_thumbs.stages.geometry import strip_to_triangles

    lods = (7, 20, 50)
    print(
        f"{'model':>6} {'category':<10} "
        + " ".join(f"{n + ' iou':>14} {'chamf':>6} {'parts':>5}" for n, _ in variants)
    )
    acc = {n: [] for n, _ in variants}
    for e in entries:
        path = corpus / e["path"]
        mesh = load_mesh(path)
        ref = qm.reference(mesh.vertices, mesh.faces)
        cells = []
        for name, dopt in variants:
            r = convert(path, lods=lods, options=dataclasses.replace(Options(), decompose=dopt))
            ious, chs = [], []
            for budget in lods:
                vs, fs, off = [], [], 0
                for _, pos, _, strip in r.geometry.lod(budget):
                    vs.append(pos.astype(np.float64))
                    fs.append(strip_to_triangles(strip).astype(np.int64) + off)
                    off += len(pos)
                m = qm.evaluate(ref, np.vstack(vs), np.vstack(fs))
                ious.append(m["iou"])
                chs.append(m["chamfer"])
            n_parts = len(r.descriptor.parts)
            acc[name].append((np.mean(ious), np.mean(chs)))
            cells.append(f"{np.mean(ious):14.3f} {np.mean(chs):6.4f} {n_parts:5d}")
        print(f"{Path(e['path']).stem:>6} {e['category']:<10} " + " ".join(cells), flush=True)
    print(
        f"{'MEAN':>6} {'':<10} "
        + " ".join(
            f"{np.mean([a for a, _ in acc[n]]):14.3f} {np.mean([c for _, c in acc[n]]):6.4f} {'':5}"
            for n, _ in variants
        )
    )


def parse_variant(text: str) -> tuple[str, dict]:
    """'name:key=value,key=value' (or 'key=value,...', named by itself) ->
    (name, DecomposeOptions overrides)."""
    name, _, body = text.rpartition(":") if ":" in text else (text, "", text)
    kw = {}
    for item in filter(None, body.split(",")):
        k, v = item.split("=", 1)
        default = getattr(DecomposeOptions(), k)
        if isinstance(default, bool):
            kw[k] = v.lower() in ("1", "true")
        elif isinstance(default, tuple):
            kw[k] = tuple(float(x) for x in filter(None, v.strip("()").split(";")))
        else:
            kw[k] = type(default)(v)
    return name or "defaults", kw


def joint_table(entries, corpus: Path, base: dict, variants: list[tuple[str, dict]]) -> None:
    """The joint objective of issue 6, per decomposition variant, in one run:
    Rand Index error against the humans (as the main table) and the
    thumbnails' silhouette IoU at LODs 7, 20, 50 (bench/_quality_metrics.py,
    references as bench/_quality_ab.py builds them: the source as trimesh
    loads it, the first human segmentation), with the same decomposition.
    Variants override ``base``; the first row is ``base`` itself."""
    import dataclasses

    import trimesh

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _quality_metrics as qm
    from bench_quality import thumbnail_mesh

    from gltf_thumbs.options import Options
    from gltf_thumbs.pipeline import convert

    lods = (7, 20, 50)
    variants = [("A (base)", {})] + variants
    rows = {n: [] for n, _ in variants}
    for e in entries:
        path = corpus / e["path"]
        segs = [read_seg(corpus / s) for s in e["human_segmentations"]]
        src = trimesh.load(path, process=False)
        seg0 = np.loadtxt(corpus / sorted(e["human_segmentations"])[0], dtype=np.int64)
        ref = qm.reference(src.vertices, src.faces, seg0 if len(seg0) == len(src.faces) else None)
        cells = []
        for name, kw in variants:
            dopt = DecomposeOptions(**{**base, **kw})
            r = convert(path, lods=lods, options=dataclasses.replace(Options(), decompose=dopt))
            lab = r.decomposition.face_labels
            ri = float(np.mean([rand_index_error(lab, s) for s in segs if s.size == lab.size]))
            ious = [qm.evaluate(ref, *thumbnail_mesh(r.geometry, b))["iou"] for b in lods]
            rows[name].append(
                dict(category=e["category"], ri=ri, iou=ious, parts=r.decomposition.n_parts)
            )
            cells.append(
                f"{ri:5.3f} {ious[0]:5.3f} {ious[1]:5.3f} {ious[2]:5.3f} {r.decomposition.n_parts:3d}"
            )
        print(f"{Path(e['path']).stem:>5} " + " | ".join(cells), flush=True)
    print()
    print(
        f"{'variant':<40} {'RI':>6} {'worst category':>20} {'IoU7':>6} {'IoU20':>6} {'IoU50':>6} {'parts':>6}"
    )
    for name, _ in variants:
        rs = rows[name]
        cats = sorted({r["category"] for r in rs})
        cat = {c: np.mean([r["ri"] for r in rs if r["category"] == c]) for c in cats}
        w = max(cat, key=cat.get)
        iou = np.mean([r["iou"] for r in rs], axis=0)
        label = (
            name
            if name != "A (base)"
            else "A (base"
            + (": " + ",".join(f"{k}={v}" for k, v in base.items()) if base else "")
            + ")"
        )
        print(
            f"{label:<40} {np.mean([r['ri'] for r in rs]):6.3f} {w + f' {cat[w]:.3f}':>20} "
            f"{iou[0]:6.3f} {iou[1]:6.3f} {iou[2]:6.3f} {np.mean([r['parts'] for r in rs]):6.1f}"
        )
