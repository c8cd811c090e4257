"""Thumbnail fidelity against the alternatives (issue 6): tables and plots.

    python bench/bench_quality.py --corpus ../shared/corpus [--models 1,81] [--coacd 1,81,121]
                                  [--no-real | --only-real]

For every Princeton model of the corpus (it has human segmentations) and each
LOD budget, in the source frame, distances over the source's diagonal (the
metrics are in bench/_quality_metrics.py):
silhouette IoU (14 orthographic views), Chamfer distance, worst human
segment and the share of segments under 0.02 ("parts kept"), and the bytes
of the LOD's own glb (``--split``). The same for: the paper preset, QEM and
gltfpack at our triangle count and at our byte size (and at the bytes of
the instanced --split file, ``ours-instanced``), CoACD (a subset: about
13 s a run), one box and one cylinder per part; and ``ceiling``, the finest
assembly the parts descriptor allows (the approximation run until no
d-cylinder can be cut, ``CEILING`` d-cylinders at most), whose IoU bounds what any budget of
d-cylinders of this descriptor can reach: the column "ceiling beats" of a
competitor's row is the share of models where even it is better, the most
the "we beat" column could become. Alternatives' runs are cached
under bench/_out/quality/cache (gltfpack, CoACD); delete it to rerun them.

Writes bench/_out/quality/{table.md, results.json, fidelity_vs_bytes.png,
worst.png} and prints the table. First, when corpus/real exists, the real/
section (bench/_quality_real.py: IoU against QEM and gltfpack at equal bytes,
colour dE, issue 13's targets, pictures in bench/_out/quality/real/).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _quality_alts as qa  # noqa: E402
import _quality_metrics as qm  # noqa: E402

from gltf_thumbs.gltf.glb import glb_bytes  # noqa: E402
from gltf_thumbs.gltf.instanced import instanced_glb_bytes  # noqa: E402
from gltf_thumbs.options import Options, with_preset  # noqa: E402
from gltf_thumbs.pipeline import convert  # noqa: E402
from gltf_thumbs.renderer import load_model  # noqa: E402
from gltf_thumbs.stages.approximate import approximate  # noqa: E402
from gltf_thumbs.stages.geometry import build_geometry, strip_to_triangles  # noqa: E402

OUT = Path(__file__).resolve().parent / "_out" / "quality"
LODS = (7, 20, 50)
CEILING = 1000  # d-cylinders: more than min_slices lets any model be cut into
ALTS = [
    "ours-instanced",
    "qem@inst-bytes",
    "gltfpack@inst-bytes",
    "ours-f32",
    "paper",
    "qem@tris",
    "qem@bytes",
    "gltfpack@tris",
    "gltfpack@bytes",
    "coacd",
    "boxes",
    "cylinders",
    "ceiling",
]
METHODS = ["ours"] + ALTS
SWEEP = (30, 60, 120, 250, 500, 1000, 2000)  # QEM triangle counts drawn as a curve


def thumbnail_mesh(geometry, budget):
    vs, fs, off = [], [], 0
    for _, pos, _, strip in geometry.lod(budget):
        vs.append(pos.astype(np.float64))
        fs.append(strip_to_triangles(strip).astype(np.int64) + off)
        off += len(pos)
    return np.vstack(vs), np.vstack(fs)


def file_mesh(data: bytes):
    """(vertices, faces) of the one LOD of glb ``data`` as our renderer reads it."""
    import tempfile

    from gltf_thumbs.renderer.model import load_model

    with tempfile.NamedTemporaryFile(suffix=".glb") as fh:
        fh.write(data)
        fh.flush()
        lod = load_model(fh.name).lod()
    vs, fs, off = [], [], 0
    for part in lod.parts:
        vs.append(part.positions.astype(np.float64))
        fs.append(part.faces.astype(np.int64) + off)
        off += len(part.positions)
    return np.vstack(vs), np.vstack(fs)


def strip_to_triangles_all(geometry, budget):
    return np.vstack([strip_to_triangles(strip) for _, _, _, strip in geometry.lod(budget)])


def instanced_lod(r, budget: int):
    """(vertices, faces, bytes) of the instanced --split file of ``budget``, as our reader expands it."""
    import tempfile

    opts = replace(Options().instanced, enabled=True)
    data = instanced_glb_bytes(r.descriptor, r.geometry.thumbnails, {}, opts, [budget],
                               store_descriptor=False)  # fmt: skip
    with tempfile.NamedTemporaryFile(suffix=".glb") as fh:
        fh.write(data)
        fh.flush()
        parts = load_model(fh.name).lod(budget).parts
    offsets = np.cumsum([0] + [len(p.positions) for p in parts[:-1]])
    v = np.vstack([p.positions.astype(np.float64) for p in parts])
    f = np.vstack([p.faces.astype(np.int64) + o for p, o in zip(parts, offsets)])
    return v, f, len(data)


def run_model(path: Path, seg_path: Path, coacd: bool, keep_masks: bool):
    src = trimesh.load(path, process=False)
    v, f = np.asarray(src.vertices), np.asarray(src.faces)
    seg = np.loadtxt(seg_path, dtype=np.int64)
    ref = qm.reference(v, f, seg if len(seg) == len(f) else None)
    key = qa.file_key(path)
    rows, masks = [], {}
    ours = {}
    for preset in ("default", "paper"):
        r = convert(path, lods=LODS, options=with_preset(Options(), preset))
        ours[preset] = r
    gp = qa.Gltfpack(v, f, OUT / "cache", key)

    def add(method, budget, vt, ft, nbytes, extra=None):
        got = []
        m = qm.evaluate(ref, vt, ft, masks_out=got)
        m.update(model=path.stem, method=method, lod=budget, bytes=int(nbytes), **(extra or {}))
        rows.append(m)
        if keep_masks:
            masks[(method, budget)] = got[0] if got else np.zeros_like(ref.masks)

    targets = {}
    for budget in LODS:
        r = ours["default"]
        # the size of the --split file convert writes (quantized by default)
        targets[budget] = (len(strip_to_triangles_all(r.geometry, budget)),
                           len(glb_bytes(None, r.geometry, {}, [budget], quantize=True)))  # fmt: skip
    inst = {b: instanced_lod(ours["default"], b) for b in LODS}
    # gltfpack runs are node processes: search the three LODs' sizes at once
    with ThreadPoolExecutor(3) as pool:
        gp_tris = {b: pool.submit(gp.run, targets[b][0]) for b in LODS}
        gp_bytes = {b: pool.submit(qa.at_bytes, gp.run, targets[b][1], targets[b][0], hi=len(f), steps=2)
                    for b in LODS}  # fmt: skip
        gp_inst = {b: pool.submit(qa.at_bytes, gp.run, inst[b][2], targets[b][0], hi=len(f), steps=2)
                   for b in LODS}  # fmt: skip
        for budget in LODS:
            for preset, method in (("default", "ours"), ("paper", "paper")):
                r = ours[preset]
                # the --split file as convert writes it, measured as read back from
                # its bytes (int8 positions per part: a vertex moves by up to half a
                # step of its part's box / 254); r.size is the whole glb convert wrote
                quantize = with_preset(Options(), preset).geometry.quantize
                data = glb_bytes(None, r.geometry, {}, [budget], quantize=quantize)
                vt, ft = file_mesh(data)
                nbytes = len(data)
                add(method, budget, vt, ft, nbytes, {"glb_all": r.size})
                if method == "ours":
                    # the same file with --no-quantize (float32 positions and normals)
                    q = dict(rows[-1], method="ours-f32", bytes=len(glb_bytes(None, r.geometry, {}, [budget])),
                             glb_all=len(glb_bytes(r.descriptor, r.geometry, {})))  # fmt: skip
                    rows.append(q)
                    if keep_masks:
                        masks[("ours-f32", budget)] = masks[("ours", budget)]
            target_tris, target_bytes = targets[budget]
            add("qem@tris", budget, *qa.qem(v, f, target_tris))
            add(
                "qem@bytes",
                budget,
                *qa.at_bytes(lambda n: qa.qem(v, f, n), target_bytes, target_tris, hi=len(f)),
            )
            add("gltfpack@tris", budget, *gp_tris[budget].result())
            add("gltfpack@bytes", budget, *gp_bytes[budget].result())
            # the instanced --split file, and the others at its bytes
            whole = instanced_glb_bytes(ours["default"].descriptor, ours["default"].geometry.thumbnails,
                                        {}, replace(Options().instanced, enabled=True), settings={})  # fmt: skip
            add("ours-instanced", budget, *inst[budget], {"glb_all": len(whole)})
            add("qem@inst-bytes", budget,
                *qa.at_bytes(lambda n: qa.qem(v, f, n), inst[budget][2], target_tris, hi=len(f)))  # fmt: skip
            add("gltfpack@inst-bytes", budget, *gp_inst[budget].result())
    for budget in LODS:
        if coacd:
            add("coacd", budget, *qa.coacd_hulls(v, f, budget, OUT / "cache", key))
        t = next(t for t in ours["default"].geometry.thumbnails if t.budget == budget)
        d = ours["default"].descriptor
        add("boxes", budget, *qa.primitives(d, d.samples, t.parts_kept, "boxes"))
        add("cylinders", budget, *qa.primitives(d, d.samples, t.parts_kept, "cylinders"))
    # the finest d-cylinders of this descriptor, the same row at every LOD
    # (unquantized, as drawn; bytes: its --split file)
    o, d = Options(), ours["default"].descriptor
    last = approximate(d, CEILING, replace(o.approximate, min_error=0.0))  # to min_slices
    fine = build_geometry(d, [last], o.geometry)
    vc, fc = thumbnail_mesh(fine, CEILING)
    cbytes = len(glb_bytes(None, fine, {}, [CEILING], quantize=True))
    m = qm.evaluate(ref, vc, fc)
    for budget in LODS:
        rows.append(dict(m, model=path.stem, method="ceiling", lod=budget, bytes=cbytes,
                         cylinders=len(fine.thumbnails[0].cylinders)))  # fmt: skip
    for n in SWEEP:  # QEM's whole curve, for the plot
        add("qem sweep", 0, *qa.qem(v, f, n), {"n": n})
    if keep_masks:
        masks["source"] = ref.masks
    return rows, masks


def table(rows: list[dict]) -> str:
    out = []
    for budget in LODS:
        at = [r for r in rows if r["lod"] == budget]
        ours = {r["model"]: r for r in at if r["method"] == "ours"}
        inst = {r["model"]: r for r in at if r["method"] == "ours-instanced"}
        ceil = {r["model"]: r for r in at if r["method"] == "ceiling"}
        out.append(f"\n### LOD {budget}\n")
        out.append(
            "| method | models | silhouette IoU | Chamfer | worst part | parts kept | KB | triangles "
            "| we beat: IoU | worst part | both | ceiling beats: IoU |"
        )
        out.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
        for method in METHODS:
            rs = [r for r in at if r["method"] == method]
            if not rs:
                continue
            mean = {k: float(np.nanmean([r[k] for r in rs])) for k in
                    ("iou", "chamfer", "worst_part", "parts_kept", "bytes", "triangles")}  # fmt: skip
            if method in ("ours", "ours-f32", "ours-instanced", "ceiling"):
                beat = "| - | - | - | - |"
            else:  # the @inst-bytes rows against the instanced file, the others against ours
                me = inst if method.endswith("@inst-bytes") else ours
                b_iou = [me[r["model"]]["iou"] > r["iou"] for r in rs]
                b_wp = [me[r["model"]]["worst_part"] < r["worst_part"] for r in rs]
                both = [a and b for a, b in zip(b_iou, b_wp)]
                c_iou = [ceil[r["model"]]["iou"] > r["iou"] for r in rs]
                beat = (f"| {np.mean(b_iou):.0%} | {np.mean(b_wp):.0%} | {np.mean(both):.0%} "
                        f"| {np.mean(c_iou):.0%} |")  # fmt: skip
            out.append(
                f"| {method} | {len(rs)} | {mean['iou']:.3f} | {mean['chamfer']:.4f} | {mean['worst_part']:.4f} "
                f"| {mean['parts_kept']:.2f} | {mean['bytes'] / 1024:.1f} | {mean['triangles']:.0f} {beat}"
            )

    def whole(method):
        return (
            np.median(
                list({r["model"]: r["glb_all"] for r in rows if r["method"] == method}.values())
            )
            / 1024
        )

    out.append(f"\nWhole glb (3 LODs + both descriptors, as convert writes it), median: ours {whole('ours'):.1f} KB, "
               f"--no-quantize {whole('ours-f32'):.1f} KB, paper preset {whole('paper'):.1f} KB, "
               f"instanced (--instanced's OUT.instanced.glb) {whole('ours-instanced'):.1f} KB.")  # fmt: skip
    return "\n".join(out)


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, metric, label in zip(axes, ("iou", "chamfer", "worst_part"),
                                 ("silhouette IoU", "Chamfer / diagonal", "worst part / diagonal")):  # fmt: skip
        for method in METHODS:
            pts = []
            for budget in LODS:
                rs = [r for r in rows if r["method"] == method and r["lod"] == budget]
                if rs:
                    pts.append(
                        (
                            np.mean([r["bytes"] for r in rs]) / 1024,
                            np.nanmean([r[metric] for r in rs]),
                        )
                    )
            if pts:
                x, y = zip(*pts)
                style = "s-" if method == "ours-instanced" else "o-"  # the colour cycle repeats
                ax.plot(x, y, style, label=method, lw=2.5 if method.startswith("ours") else 1.2)
        sweep = [[r for r in rows if r["method"] == "qem sweep" and r.get("n") == n] for n in SWEEP]
        sweep = [
            (np.mean([r["bytes"] for r in rs]) / 1024, np.nanmean([r[metric] for r in rs]))
            for rs in sweep
            if rs
        ]
        if sweep:
            x, y = zip(*sweep)
            ax.plot(x, y, "k:", label=f"QEM at {SWEEP[0]}..{SWEEP[-1]} triangles", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel("KB of the LOD's glb (LOD 7, 20, 50)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if metric != "iou":
            ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle("Thumbnail fidelity against bytes, mean over models")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def picture_sheet(worst: list[str], masks: dict, rows: list[dict], path: Path) -> None:
    """Silhouettes of the worst models: grey both, red source only, blue thumbnail only."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = [("ours", b) for b in LODS] + [("qem@bytes", 20), ("paper", 20)]
    views = (0, 1, 3)
    fig, axes = plt.subplots(
        len(worst), len(cols), figsize=(2.6 * len(cols), 2.5 * len(worst)), squeeze=False
    )
    for i, model in enumerate(worst):
        src = masks[model]["source"]
        for j, (method, budget) in enumerate(cols):
            th = masks[model][(method, budget)]
            tiles = []
            for v in views:
                img = np.ones(src[v].shape + (3,))
                img[src[v] & th[v]] = (0.55, 0.55, 0.55)
                img[src[v] & ~th[v]] = (0.85, 0.2, 0.2)
                img[~src[v] & th[v]] = (0.25, 0.45, 0.9)
                tiles.append(img)
            ax = axes[i, j]
            ax.imshow(np.concatenate(tiles, axis=1))
            ax.set_xticks([])
            ax.set_yticks([])
            iou = next(
                r["iou"]
                for r in rows
                if r["model"] == model and r["method"] == method and r["lod"] == budget
            )
            ax.set_title(f"{model} {method} LOD{budget} IoU {iou:.2f}", fontsize=7)
    fig.suptitle("Worst five models (ours, mean IoU over LODs): grey both, red source only, blue thumbnail only",
                 fontsize=9)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def psb_entries(corpus: Path, models: str = "", train: bool = False) -> list[dict]:
    """The corpus index's psb/ models with human segmentations (``train``: the
    psb-train/ ones, from their own index); ``models``: comma-separated ids
    to keep (all when empty)."""
    sub = "psb-train" if train else "psb"
    index = json.loads((corpus / (sub if train else "") / "index.json").read_text())
    entries = [e for e in index if e["path"].startswith(sub + "/") and e.get("human_segmentations")]
    if models:
        wanted = set(models.split(","))
        entries = [e for e in entries if Path(e["path"]).stem in wanted]
    return entries


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--models", default="", help="comma-separated Princeton ids (default: all)")
    ap.add_argument("--coacd", default="1,81,121", help="models to run CoACD on ('' for none)")
    ap.add_argument("--real", action=argparse.BooleanOptionalAction, default=True,
                    help="the real/ section (bench/_quality_real.py), when corpus/real exists")  # fmt: skip
    ap.add_argument("--only-real", action="store_true", help="the real/ section alone")
    args = ap.parse_args()
    corpus = Path(args.corpus)
    if args.real or args.only_real:
        import _quality_real

        _quality_real.run(corpus, OUT)
    if args.only_real:
        return
    entries = psb_entries(corpus, args.models)
    coacd_set = set(filter(None, args.coacd.split(",")))
    OUT.mkdir(parents=True, exist_ok=True)
    rows, all_masks = [], {}
    t0 = time.perf_counter()
    for e in entries:
        path = corpus / e["path"]
        seg = (
            corpus
            / sorted(e["human_segmentations"], key=lambda s: int(Path(s).stem.split("_")[1]))[0]
        )
        t = time.perf_counter()
        r, masks = run_model(path, seg, path.stem in coacd_set, keep_masks=True)
        rows += r
        all_masks[path.stem] = {k: np.packbits(m, axis=-1) for k, m in masks.items()}
        print(f"{path.stem:>4}: {time.perf_counter() - t:5.1f} s  " + "  ".join(
            f"LOD{x['lod']} {x['iou']:.2f}" for x in r if x["method"] == "ours"), flush=True)  # fmt: skip
    (OUT / "results.json").write_text(json.dumps(rows, indent=0))
    text = table(rows)
    (OUT / "table.md").write_text(
        f"# Thumbnail fidelity ({len(entries)} Princeton models; CoACD on {sorted(coacd_set & {Path(e['path']).stem for e in entries})})\n"
        f"\n`python bench/bench_quality.py --corpus {args.corpus}`\n{text}\n"
    )
    print(text)
    plot(rows, OUT / "fidelity_vs_bytes.png")
    by_model = {}
    for r in rows:
        if r["method"] == "ours":
            by_model.setdefault(r["model"], []).append(r["iou"])
    worst = sorted(by_model, key=lambda m: np.mean(by_model[m]))[:5]
    unpacked = {
        m: {k: np.unpackbits(x, axis=-1).astype(bool) for k, x in all_masks[m].items()}
        for m in worst
    }
    picture_sheet(worst, unpacked, rows, OUT / "worst.png")
    print(f"\nwrote {OUT}/table.md, results.json, fidelity_vs_bytes.png, worst.png "
          f"in {time.perf_counter() - t0:.0f} s")  # fmt: skip


if __name__ == "__main__":
    main()
