"""Score ``decompose()`` against the human segmentations of the PSB corpus.

Prints one row per model (Rand Index error against every human segmentation
of that model, averaged, and the decomposition time), then one row per
category and the mean, with two anchors in the same table: each human
against the other humans of the same model, and the trivial one-part answer.

Rand Index error (Chen, Golovinskiy, Funkhouser 2009): 1 - RI over all
unordered pairs of faces, unweighted, computed from the contingency table of
the two labelings (never over the O(m^2) pairs).

    .venv/bin/python bench/bench_decompose.py --corpus ../shared/corpus
    make bench-decompose

The joint objective of issue 6 (``--joint``, ``make bench-decompose-joint``):
per model and variant, the RI error and the silhouette IoU of the thumbnails
the whole pipeline makes from that decomposition at LODs 7 / 20 / 50, then
one summary row per variant; variants are compared in one run, model by
model, because the other stages change too:

    .venv/bin/python bench/bench_decompose.py --joint 'thick3:tube_thick=3' \
        --joint 'area1:min_part_area=0.01'
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gltf_thumbs.options import DecomposeOptions  # noqa: E402
from gltf_thumbs.stages.decompose.core import decompose  # noqa: E402
from gltf_thumbs.types import Mesh  # noqa: E402


def rand_index_error(a: np.ndarray, b: np.ndarray) -> float:
    """1 - Rand Index of two labelings (m,) of the same faces, unweighted pairs."""
    a = np.unique(np.asarray(a), return_inverse=True)[1].ravel()
    b = np.unique(np.asarray(b), return_inverse=True)[1].ravel()
    n = a.size
    if n < 2:
        return 0.0
    cell = np.unique(a.astype(np.int64) * (b.max() + 1) + b, return_counts=True)[1]
    ra = np.bincount(a).astype(np.float64)
    rb = np.bincount(b).astype(np.float64)

    def pairs(x):
        x = np.asarray(x, dtype=np.float64)
        return float((x * (x - 1) / 2).sum())

    total = n * (n - 1) / 2
    # pairs together in one labeling but apart in the other
    disagree = pairs(ra) + pairs(rb) - 2 * pairs(cell)
    return disagree / total


def load_mesh(path: Path) -> Mesh:
    try:
        from gltf_thumbs.stages.load import load_mesh as project_load  # type: ignore

        return project_load(path)
    except ImportError:
        import trimesh

        tm = trimesh.load(str(path), force="mesh", process=False)
        return Mesh(
            np.asarray(tm.vertices, dtype=np.float64),
            np.asarray(tm.faces, dtype=np.int64),
            str(path),
        )


def read_seg(path: Path) -> np.ndarray:
    return np.loadtxt(path, dtype=np.int64).reshape(-1)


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--only", default="", help="comma-separated model ids or categories")
    ap.add_argument("--json", default="", help="also write the per-model rows here")
    ap.add_argument("--quiet", action="store_true", help="only the category and mean rows")
    ap.add_argument(
        "--thumbs",
        default="",
        help="instead: thumbnail fidelity with bent-part splitting off and at these"
        " bend_tol values (comma-separated), e.g. --thumbs 0.2,0.3",
    )
    ap.add_argument("--render", default="", help="write a PNG per model coloured by part here")
    ap.add_argument(
        "--joint",
        action="append",
        default=None,
        help="instead: Rand Index error AND thumbnail silhouette IoU (LODs 7/20/50) of the"
        " --set options (A) and of each variant NAME:KEY=VALUE,KEY=VALUE (B, C, ...) in one"
        " run; tuples as part_logit=a;b;c;d. --joint '' compares A alone",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="override a DecomposeOptions field, e.g. --set merge_cost=0.3",
    )
    args = ap.parse_args(argv)
    corpus = Path(args.corpus)
    index = json.loads((corpus / "index.json").read_text())
    entries = [e for e in index if e.get("human_segmentations")]
    if args.only:
        want = set(args.only.split(","))
        entries = [e for e in entries if e["category"] in want or Path(e["path"]).stem in want]
    kw = {}
    for s in args.set:
        k, v = s.split("=", 1)
        default = getattr(DecomposeOptions(), k)
        kw[k] = type(default)(v) if not isinstance(default, bool) else v.lower() in ("1", "true")
    opts = DecomposeOptions(**kw)
    if args.joint is not None:
        joint_table(entries, corpus, kw, [parse_variant(v) for v in args.joint if v])
        return 0
    if args.thumbs:
        import dataclasses

        variants = [("off", dataclasses.replace(opts, bend_tol=0.0))] + [
            (f"tol={t}", dataclasses.replace(opts, bend_tol=float(t)))
            for t in args.thumbs.split(",")
        ]
        thumbs_table(entries, corpus, variants)
        return 0

    rows = []
    head = f"{'model':>6} {'category':<10} {'faces':>6} {'parts':>5} {'ours':>6} {'human':>6} {'1part':>6} {'time_s':>7}"
    if not args.quiet:
        print(head)
    for e in entries:
        mesh = load_mesh(corpus / e["path"])
        segs = [read_seg(corpus / s) for s in e["human_segmentations"]]
        segs = [s for s in segs if s.size == len(mesh.faces)]
        decompose(mesh, opts)  # warm caches (imports), not timed
        t0, w0 = time.process_time(), time.perf_counter()
        dec = decompose(mesh, opts)
        dt, wall = time.process_time() - t0, time.perf_counter() - w0
        ours = float(np.mean([rand_index_error(dec.face_labels, s) for s in segs]))
        one = float(np.mean([rand_index_error(np.zeros(s.size, int), s) for s in segs]))
        hh = [
            rand_index_error(segs[i], segs[j])
            for i in range(len(segs))
            for j in range(len(segs))
            if i != j
        ]
        human = float(np.mean(hh)) if hh else float("nan")
        row = dict(
            model=Path(e["path"]).stem,
            category=e["category"],
            faces=len(mesh.faces),
            parts=dec.n_parts,
            ours=ours,
            human=human,
            one=one,
            time=dt,
            wall=wall,
        )
        rows.append(row)
        if args.render:
            render_parts(mesh, dec.face_labels, Path(args.render) / f"{row['model']}.png")
        if not args.quiet:
            print(
                f"{row['model']:>6} {row['category']:<10} {row['faces']:>6} {row['parts']:>5} "
                f"{ours:6.3f} {human:6.3f} {one:6.3f} {dt:7.3f}",
                flush=True,
            )

    print()
    print(f"{'category':<10} {'models':>6} {'ours':>6} {'human':>6} {'1part':>6} {'time_s':>7}")
    cats = sorted({r["category"] for r in rows})
    for c in cats:
        rs = [r for r in rows if r["category"] == c]
        print(
            f"{c:<10} {len(rs):>6} {np.mean([r['ours'] for r in rs]):6.3f} "
            f"{np.mean([r['human'] for r in rs]):6.3f} {np.mean([r['one'] for r in rs]):6.3f} "
            f"{np.mean([r['time'] for r in rs]):7.3f}"
        )
    times = [r["time"] for r in rows]
    mid = [r["time"] for r in rows if 10_000 <= r["faces"] <= 30_000]
    print(
        f"{'MEAN':<10} {len(rows):>6} {np.mean([r['ours'] for r in rows]):6.3f} "
        f"{np.mean([r['human'] for r in rows]):6.3f} {np.mean([r['one'] for r in rows]):6.3f} "
        f"{np.mean(times):7.3f}"
    )
    worst = max(cats, key=lambda c: np.mean([r["ours"] for r in rows if r["category"] == c]))
    print(
        f"worst category: {worst}; time per model: median {statistics.median(times):.3f} s, "
        f"max {max(times):.3f} s; 10-30k faces: median "
        f"{statistics.median(mid) if mid else float('nan'):.3f} s, "
        f"max {max(mid) if mid else float('nan'):.3f} s (CPU time, one core; wall-clock median "
        f"{statistics.median([r['wall'] for r in rows]):.3f} s on this host, load "
        f"{os.getloadavg()[0]:.1f})"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
