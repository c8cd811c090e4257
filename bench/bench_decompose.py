"""Score ``decompose()`` against the human segmentations of the PSB corpus.

The options are fitted on ``psb-train/`` (bench/fit_decompose.py), so the
38 models of ``psb/`` scored here were never used for fitting. One row per
model: Rand Index error against every human segmentation of that model,
averaged, with the options in use ("ours") and with the options fitted
without the model's category ("loco": leave-one-category-out, from
bench/fit_decompose.json); the RI between the labels and those of the model
with its faces and vertices shuffled ("shuf"); two anchors, each human
against the other humans and the one-part answer; CPU time. Then one row
per category and the mean (``--train`` adds the same table of the fitting
models).

Rand Index error (Chen, Golovinskiy, Funkhouser 2009): 1 - RI over all
unordered pairs of faces, unweighted, computed from the contingency table of
the two labelings (never over the O(m^2) pairs).

    .venv/bin/python bench/bench_decompose.py --corpus ../shared/corpus
    make bench-decompose

The joint objective (``--joint``, ``make bench-decompose-joint``):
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


def main(argv=None) -> int:
    from _decompose_joint import joint_table, parse_variant, thumbs_table

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--only", default="", help="comma-separated model ids or categories")
    ap.add_argument("--json", default="", help="also write the per-model rows here")
    ap.add_argument("--quiet", action="store_true", help="only the category and mean rows")
    ap.add_argument(
        "--fit",
        default=str(Path(__file__).resolve().parent / "fit_decompose.json"),
        help="the fit of bench/fit_decompose.py (leave-one-category-out options)",
    )
    ap.add_argument(
        "--train",
        action="store_true",
        help="also score the fitting models (psb-train/); with --joint: them instead",
    )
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
    kw = parse_variant(",".join(args.set))[1]  # tuples as a;b;c
    opts = DecomposeOptions(**kw)
    train = []
    if args.train:
        index = json.loads((corpus / "psb-train" / "index.json").read_text())
        train = [e for e in index if e.get("human_segmentations")]
    if args.joint is not None:  # with --train: on the fitting models instead
        joint_table(train or entries, corpus, kw, [parse_variant(v) for v in args.joint if v])
        return 0
    if args.thumbs:
        import dataclasses

        variants = [("off", dataclasses.replace(opts, bend_tol=0.0))] + [
            (f"tol={t}", dataclasses.replace(opts, bend_tol=float(t)))
            for t in args.thumbs.split(",")
        ]
        thumbs_table(entries, corpus, variants)
        return 0

    fit = json.loads(Path(args.fit).read_text()) if Path(args.fit).is_file() else {}
    print(_fit_note(fit, opts, args.fit))
    if not args.quiet:
        print(
            f"{'model':>6} {'category':<10} {'faces':>6} {'parts':>5} {'ours':>6} {'loco':>6}"
            f" {'shuf':>6} {'human':>6} {'1part':>6} {'time_s':>7}"
        )
    rows = [score_model(corpus, e, opts, fit.get("loco", {}), args) for e in entries]
    print_table(rows, "held out (psb/: never used for fitting)")
    if len({r["category"] for r in rows}) > 1:
        print_targets(rows)
    if args.train:
        args.quiet = True
        trows = [score_model(corpus, e, opts, {}, args) for e in train]
        print_table(trows, "fitting data (psb-train/: the defaults were fitted on these)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


def _fit_note(fit: dict, opts: DecomposeOptions, path: str) -> str:
    """Which models the options were fitted on, and whether they still are."""
    if not fit:
        return f"no fit file at {path}: no leave-one-category-out column"
    off = [
        k
        for k, v in fit["train"].items()
        if (tuple(v) if isinstance(v, list) else v) != getattr(opts, k)
    ]
    return f"options fitted on psb-train/ by bench/fit_decompose.py ({path}); " + (
        "they match the options in use" if not off else f"differ here: {', '.join(off)}"
    )


def shuffled(mesh: Mesh, seed: int = 0) -> tuple[Mesh, np.ndarray]:
    """``mesh`` with faces and vertices in a random order, and (m,) the
    input face of each shuffled face."""
    rng = np.random.default_rng(seed)
    pf = rng.permutation(len(mesh.faces))
    pv = rng.permutation(len(mesh.vertices))
    new_index = np.empty_like(pv)
    new_index[pv] = np.arange(len(pv))
    return Mesh(mesh.vertices[pv], new_index[mesh.faces[pf]], mesh.source), pf


def score_model(corpus: Path, e: dict, opts: DecomposeOptions, loco: dict, args) -> dict:
    """One row: RI error of the options and of the category's
    leave-one-category-out fit, the shuffle's RI, the anchors, CPU time."""
    import dataclasses

    mesh = load_mesh(corpus / e["path"])
    segs = [read_seg(corpus / s) for s in e["human_segmentations"]]
    segs = [s for s in segs if s.size == len(mesh.faces)]
    decompose(mesh, opts)  # warm caches (imports), not timed
    t0, w0 = time.process_time(), time.perf_counter()
    dec = decompose(mesh, opts)
    dt, wall = time.process_time() - t0, time.perf_counter() - w0

    def ri(lab):
        return float(np.mean([rand_index_error(lab, s) for s in segs]))

    cat = e["category"]
    lo = float("nan")
    if cat in loco:
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in loco[cat].items()}
        kw.pop("fold_ri", None)
        lo = ri(decompose(mesh, dataclasses.replace(opts, **kw)).face_labels)
    m2, pf = shuffled(mesh)
    shuf = rand_index_error(dec.face_labels[pf], decompose(m2, opts).face_labels)
    hh = [rand_index_error(a, b) for i, a in enumerate(segs) for j, b in enumerate(segs) if i != j]
    row = dict(
        model=Path(e["path"]).stem,
        category=cat,
        faces=len(mesh.faces),
        parts=dec.n_parts,
        ours=ri(dec.face_labels),
        loco=lo,
        shuffle=shuf,
        human=float(np.mean(hh)) if hh else float("nan"),
        one=ri(np.zeros(len(mesh.faces), int)),
        time=dt,
        wall=wall,
    )
    if args.render:
        from _decompose_joint import render_parts

        render_parts(mesh, dec.face_labels, Path(args.render) / f"{row['model']}.png")
    if not args.quiet:
        print(
            f"{row['model']:>6} {cat:<10} {row['faces']:>6} {row['parts']:>5} "
            + " ".join(f"{row[k]:6.3f}" for k in ("ours", "loco", "shuffle", "human", "one"))
            + f" {dt:7.3f}",
            flush=True,
        )
    return row


def print_table(rows: list[dict], title: str) -> None:
    """Per category and overall: mean RI error (options, leave-one-category-
    out), the largest shuffle RI, the anchors, CPU time."""
    keys = ("ours", "loco", "shuffle", "human", "one")
    print(f"\n{title}")
    print(
        f"{'category':<10} {'models':>6} {'ours':>6} {'loco':>6} {'shufmx':>6} {'human':>6}"
        f" {'1part':>6} {'time_s':>7}"
    )
    cats = sorted({r["category"] for r in rows})

    def line(name, rs):
        v = [np.mean([r[k] for r in rs]) if k != "shuffle" else max(r[k] for r in rs) for k in keys]
        t = np.mean([r["time"] for r in rs])
        return f"{name:<10} {len(rs):>6} " + " ".join(f"{x:6.3f}" for x in v) + f" {t:7.3f}"

    for c in cats:
        print(line(c, [r for r in rows if r["category"] == c]))
    print(line("MEAN", rows))
    cat = {c: np.mean([r["ours"] for r in rows if r["category"] == c]) for c in cats}
    worst = max(cats, key=cat.get)
    times = [r["time"] for r in rows]
    mid = [r["time"] for r in rows if 10_000 <= r["faces"] <= 30_000]
    print(
        f"worst category: {worst} {cat[worst]:.3f}; time per model: median "
        f"{statistics.median(times):.3f} s, max {max(times):.3f} s; 10-30k faces: median "
        f"{statistics.median(mid) if mid else float('nan'):.3f} s, "
        f"max {max(mid) if mid else float('nan'):.3f} s (CPU time, one core; wall-clock median "
        f"{statistics.median([r['wall'] for r in rows]):.3f} s on this host, load "
        f"{os.getloadavg()[0]:.1f})"
    )


def print_targets(rows: list[dict]) -> None:
    """Issue 14's targets on the held-out rows, each as met / missed, to four
    decimals (a category at 0.2204 prints as 0.220 in the table)."""
    cats = sorted({r["category"] for r in rows})

    def by_cat(key):
        return {c: float(np.mean([r[key] for r in rows if r["category"] == c])) for c in cats}

    ours, loco = by_cat("ours"), by_cat("loco")
    worst, worst_loco = max(cats, key=ours.get), max(cats, key=loco.get)
    mean = float(np.mean([r["ours"] for r in rows]))
    mean_loco = float(np.mean([r["loco"] for r in rows]))
    shuffle = max(r["shuffle"] for r in rows)
    mid = [r["time"] for r in rows if 10_000 <= r["faces"] <= 30_000]
    targets = [
        ("mean RI error <= 0.12", f"{mean:.4f}", mean <= 0.12),
        ("no category above 0.22", f"{worst} {ours[worst]:.4f}", ours[worst] <= 0.22),
        ("leave-one-category-out mean within 0.02 of the mean",
         f"{mean_loco:.4f} ({mean_loco - mean:+.4f})", mean_loco - mean <= 0.02),
        ("leave-one-category-out: no category above 0.22 + 0.02",
         f"{worst_loco} {loco[worst_loco]:.4f}", loco[worst_loco] <= 0.24),
        ("shuffled faces: RI <= 0.005", f"{shuffle:.4f}", shuffle <= 0.005),
    ]  # fmt: skip
    if mid:
        t = statistics.median(mid)
        targets.append(
            ("10-30k faces: median <= 0.15 s (CPU, this host's load)", f"{t:.3f} s", t <= 0.15)
        )
    print("\nTargets (issue 14, held out):")
    for name, value, met in targets:
        print(f"- {name}: {value} {'met' if met else 'missed'}")


if __name__ == "__main__":
    raise SystemExit(main())
