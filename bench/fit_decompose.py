"""Fit the decomposition's parameters on psb-train, never on the models it is scored on.

The 76 models of ``<corpus>/psb-train`` (four per category, their own
index.json) are the fitting data; the 38 of ``<corpus>/psb`` are only scored
(bench_decompose.py). The fit, in order:

1. the second pass's logistic weights (``part_logit``): weighted logistic
   regression of "the humans put these two regions in one part" (the
   majority of a model's human segmentations agree that both regions' faces
   mostly fall in one human segment) on the features of ``merge_parts``
   (1, log neck, concavity, share), over every adjacent pair of first-pass
   regions, each pair weighted by the smaller region's share of its model's
   area; refitted whenever a first-pass parameter changes;
2. one round of coordinate descent over the swept parameters (GRID, in
   that order), each value kept when it lowers the mean Rand Index error
   over the fitting models by MARGIN (1e-4). ``b0_shift`` moves the fitted intercept
   and ``bk_scale`` scales a fitted weight: the regression scores one merge
   of first-pass regions, the pass merges greedily until no pair scores
   above 0, and a wrong merge of a part into the body costs far more Rand
   Index than a missed one (the fitted intercept alone gives 0.37).

Leave-one-category-out: for each category, the same fit (the logistic
regression, then the sweep of LOCO_GRID, the intercept's shift, from the
full fit's values; the other parameters stay the full fit's, for time) on the fitting models
of the other categories. Everything goes to
``bench/fit_decompose.json``, which bench_decompose.py reads; the defaults
in options.py are its "train" values.

    .venv/bin/python bench/fit_decompose.py --corpus ../shared/corpus
    .venv/bin/python bench/fit_decompose.py --loco-only   # keep "train", redo the folds

Variants (measured, not taken; docs/decisions/decompose.md, "A trajectory-aware
fit"): ``--trajectory N`` refits the regression N rounds on the pairs of every
state the second pass visits with the weights so far (DAgger); ``--ri-labels``
labels and weights a pair by what merging it does to the Rand Index error;
``--depth`` adds the hull depth (a seventh weight), ``--cols`` any columns of
``pair_features``; ``--grid logit`` sweeps only the shift and scales;
``--rough-alphas A,B,..`` first picks the ``rough_alpha`` whose own logistic
fit (``_choose_alpha``) scores best (``merge.second_pass_graph``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _decompose_joint import parse_variant  # noqa: E402
from _decompose_pairs import majority, policy, ri_change, walk  # noqa: E402
from bench_decompose import rand_index_error, read_seg  # noqa: E402

from gltf_thumbs.options import DecomposeOptions  # noqa: E402
from gltf_thumbs.stages.decompose.core import face_labels, merge_regions, surface  # noqa: E402
from gltf_thumbs.stages.decompose.merge import (  # noqa: E402
    merge_patches,
    pair_features,
    second_pass_graph,
)
from gltf_thumbs.stages.load import load_mesh  # noqa: E402

OUT = Path(__file__).resolve().parent / "fit_decompose.json"
# options the patch stage depends on, then those the first pass adds
SURFACE_KEYS = (
    "n_patches",
    "split_tau",
    "split_frac",
    "split_bend",
    "refine_edge",
    "refine_share",
    "refine_max_faces",
    "max_radius",
    "ball_iters",
    "dilate_steps",
    "smooth_steps",
    "convex_weight",
    "conc_scale",
    "conc_scale_first",
)
FIRST_KEYS = SURFACE_KEYS + ("w_thick", "small_region", "small_power", "merge_cost", "adaptive")
REFIT_KEYS = FIRST_KEYS + ("rough_alpha", "rough_ref")  # the regression is fitted again
SHIFTS = [-2.0, -1.5, -1.0, -0.75, -0.5, -0.25, 0.0, 0.25]
SCALES = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0]
# the logistic fit's adjustments: b0 + b0_shift, bk x bk_scale (k = 1, 2, 3)
ADJUST = {"b0_shift": 0.0, "b1_scale": 1.0, "b2_scale": 1.0, "b3_scale": 1.0}


def _adjusts(key: str) -> bool:
    """An adjustment of the logistic fit (b0_shift, bk_scale for any column k)."""
    return key == "b0_shift" or (key[0] == "b" and key.endswith("_scale") and key[1:-6].isdigit())


# the logistic fit: its columns of pair_features, DAgger rounds (--trajectory)
# and its labels: "majority" or "ri" (_decompose_pairs.majority, ri_change)
LOGIT = {"cols": (0, 1, 2, 3), "trajectory": 0, "labels": "majority"}
GRID = [
    ("b0_shift", SHIFTS),
    ("n_patches", [500, 700, 1000]),
    ("split_tau", [0.0, 0.08]),
    ("adaptive", [0.0004, 0.0007, 0.0012]),
    ("w_thick", [0.02, 0.05, 0.1]),
    ("b0_shift", SHIFTS),
    ("b1_scale", SCALES),
    ("b2_scale", SCALES),
    ("b3_scale", SCALES),
    ("b0_shift", SHIFTS),
    ("tube_thick", [2.0, 3.0, 4.0, 6.0]),
    ("tube_conc", [0.0, 0.01, 0.02, 0.04]),
    ("min_part_area", [0.005, 0.0075, 0.01, 0.015]),
    ("boundary_rings", [0, 1, 2]),
]
LOCO_GRID = [("b0_shift", [-1.0, -0.75, -0.5])]
MARGIN = 1e-4
# the joint objective (docs/decisions/decompose.md): after the RI fit, values
# the thumbnails need. tube_thick 2 fitted 0.0026 better than 4 on psb-train
# (0.1076 / 0.1102), within one model's flip, and cuts the generated mug's
# ring handle in two (tests/test_decompose.py); 4 keeps it one part; tube_conc
# 0.02 each generated tentacle (a rough_alpha fit turns the third pass off).
# boundary_rings 2 fitted 0.0012 better than 1, within one model's flip, the
# thumbnails tied; its wider band lets the cut take a shorter loop off the
# crease (the generated limbs, tests/test_decompose.py; decompose.md).
THUMBNAILS = {"tube_thick": 4.0, "tube_conc": 0.02, "boundary_rings": 1}
FITTED = ("part_logit", "rough_alpha")
FITTED += tuple(dict.fromkeys(k for k, _ in GRID if k not in ADJUST))
# --grid logit: only the logistic fit's shift and scales (the other values
# stay the start's); with more columns (--cols, --depth) their scales too
LOGIT_GRID = [(k, v) for k, v in GRID if k in ADJUST]


class Model:
    """One fitting model: mesh, human segmentations, cached stages."""

    def __init__(self, corpus: Path, entry: dict):
        self.name = Path(entry["path"]).stem
        self.category = entry["category"]
        self.mesh = load_mesh(corpus / entry["path"])
        segs = [read_seg(corpus / s) for s in entry["human_segmentations"]]
        self.segs = [s for s in segs if s.size == len(self.mesh.faces)]
        self._surf: dict = {}
        self._first: dict = {}

    def surface(self, o: DecomposeOptions):
        key = tuple(getattr(o, k) for k in SURFACE_KEYS)
        if key not in self._surf:
            if len(self._surf) >= 2:
                self._surf.pop(next(iter(self._surf)))
            self._surf[key] = surface(self.mesh, o)
        return self._surf[key]

    def first(self, o: DecomposeOptions) -> np.ndarray:
        key = tuple(getattr(o, k) for k in FIRST_KEYS)
        if key not in self._first:
            if len(self._first) >= 8:
                self._first.pop(next(iter(self._first)))
            s = self.surface(o)
            self._first[key] = merge_patches(s.pg, s.thick, s.g.total_area, o)
        return self._first[key]

    def score(self, o: DecomposeOptions) -> float:
        s = self.surface(o)
        reg, _ = merge_regions(s, self.first(o), o)
        lab = face_labels(self.mesh, s, reg, o.boundary_rings, o.min_part_area)
        return float(np.mean([rand_index_error(lab, h) for h in self.segs]))

    def pairs(self, o: DecomposeOptions, depth: bool = False, ri: bool = False):
        """(X (n, 6), y (n,) humans say one part, w (n,)) over the adjacent
        first-pass region pairs (X (n, 7) with ``depth``; y and w by
        ``ri_change`` with ``ri``, else ``majority``)."""
        s, reg, lt = self._start(o)
        return self._label(s, ri)(reg, *pair_features(s.pg, reg, lt, depth))

    def visited(self, o: DecomposeOptions, depth: bool = False, ri: bool = False):
        """The pairs (X, y, w as ``pairs``) at every state the second pass
        visits with ``o.part_logit``: the first-pass regions, then after
        each merge (``merge.merge_parts``'s loop), to the state it stops at."""
        s, reg, lt = self._start(o)
        choose = policy(o.part_logit, 7 if depth else 6)
        out, _ = walk(s, reg, lt, depth, self._label(s, ri), choose)
        return tuple(np.concatenate([d[c] for d in out]) for c in range(3)) if out else None

    def _start(self, o: DecomposeOptions):
        """The surface as the second pass sees it, first-pass regions, lt."""
        s = self.surface(o)
        reg = np.unique(self.first(o), return_inverse=True)[1].ravel()
        lt = np.log(np.maximum(s.thick, 1e-300)) * s.pg.area
        return dataclasses.replace(s, pg=second_pass_graph(s.pg, o)), reg, lt

    def _label(self, s, ri: bool):
        f = ri_change if ri else majority
        return lambda reg, i, j, X: f(self.segs, s, reg, i, j, X)


def fit_logit(models: list[Model], o: DecomposeOptions, logit=None, adj=None):
    """Weighted logistic regression of the pairs of ``models``: over their
    first-pass region pairs, then (``logit["trajectory"]`` rounds, DAgger
    style) over those and every pair at every state the second pass visits
    with the weights fitted so far (adjusted by ``adj``), each pair once per
    model. Columns ``logit["cols"]`` of ``pair_features`` (6: the depth)."""
    lg = {**LOGIT, **(logit or {})}
    cols, depth = lg["cols"], 6 in lg["cols"]
    ri = lg["labels"] == "ri"
    data = [m.pairs(o, depth, ri) for m in models]
    beta = _newton(data, cols)
    for r in range(lg["trajectory"]):
        pol = with_logit(models, o, adj or ADJUST, beta, lg)
        for k, m in enumerate(models):
            v = m.visited(pol, depth, ri)
            if v is not None:
                both = [np.concatenate([data[k][c], v[c]]) for c in range(3)]
                u = np.unique(both[0], axis=0, return_index=True)[1]
                data[k] = tuple(x[u] for x in both)
        beta = _newton(data, cols)
        n = sum(len(d[1]) for d in data)
        print(f"    trajectory round {r + 1}: {n} pairs, logistic fit {beta}", flush=True)
    return beta


def _newton(data, cols, ridge=1e-3):
    """Weighted logistic regression (Newton) of the pairs (X, y, w) in ``data``."""
    X = np.vstack([d[0] for d in data])[:, list(cols)]
    y = np.concatenate([d[1] for d in data]).astype(float)
    w = np.concatenate([d[2] for d in data])
    w = w / w.mean()
    beta = np.zeros(X.shape[1])
    for _ in range(50):
        p = 1 / (1 + np.exp(-np.clip(X @ beta, -30, 30)))
        H = X.T @ ((w * p * (1 - p))[:, None] * X) + ridge * np.eye(len(beta))
        step = np.linalg.solve(H, X.T @ (w * (y - p)) - ridge * beta)
        beta = beta + step
        if np.abs(step).max() < 1e-9:
            break
    return tuple(round(float(b), 3) for b in beta)


def evaluate(models: list[Model], o: DecomposeOptions) -> float:
    return float(np.mean([m.score(o) for m in models]))


def with_logit(models, o: DecomposeOptions, adj: dict, base=None, logit=None):
    """``o`` with the logistic weights fitted on ``models`` (or ``base``, over
    the columns ``logit["cols"]``), then adjusted by ``adj`` (ADJUST's keys;
    a scale it lacks is 1); the columns not fitted get weight 0."""
    cols = {**LOGIT, **(logit or {})}["cols"]
    b = base or fit_logit(models, o, logit, adj)
    part = [0.0] * (max(cols) + 1)
    for c, x in zip(cols, b):
        part[c] = x + adj["b0_shift"] if c == 0 else x * adj.get(f"b{c}_scale", 1.0)
    return dataclasses.replace(o, part_logit=tuple(round(float(x), 3) for x in part))


def fit(models: list[Model], start: DecomposeOptions, grid, adj=None, log=print, logit=None):
    """Coordinate descent over ``grid`` from ``start``; the logistic weights
    (``fit_logit`` with ``logit``) are fitted first and again whenever a
    first-pass parameter moves. Returns (options, adjustments of the
    logistic fit, mean RI error)."""
    adj = dict(adj or ADJUST)
    base = fit_logit(models, start, logit, adj)
    o = with_logit(models, start, adj, base, logit)
    best = evaluate(models, o)
    log(f"  start {best:.4f} logistic fit {base}, part_logit={o.part_logit}")
    for key, values in grid:
        for v in values:
            if v == (adj.get(key, 1.0) if _adjusts(key) else getattr(o, key)):
                continue
            t0 = time.perf_counter()
            if _adjusts(key):
                a2, b2 = {**adj, key: v}, base
                cand = with_logit(models, o, a2, base, logit)
            else:
                a2, cand = adj, dataclasses.replace(o, **{key: v})
                b2 = fit_logit(models, cand, logit, a2) if key in REFIT_KEYS else base
                cand = with_logit(models, cand, a2, b2, logit)
            e = evaluate(models, cand)
            log(f"  {key}={v}: {e:.4f} ({time.perf_counter() - t0:.0f} s)")
            if e < best - MARGIN:
                best, o, adj, base = e, cand, a2, b2
        log(f"  -> {key}={adj.get(key, 1.0) if _adjusts(key) else getattr(o, key)} ({best:.4f})")
    return o, adj, best


def fitted(o: DecomposeOptions) -> dict:
    return {k: getattr(o, k) for k in FITTED}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--loco-only", action="store_true", help="keep the file's train fit")
    ap.add_argument("--only", default="", help="comma-separated categories (a quick look)")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="start from these options instead of the defaults, e.g. --set conc_scale=0.75"
        " (a variant's fit: write it elsewhere with --out)",
    )
    ap.add_argument(
        "--trajectory",
        type=int,
        default=0,
        help="refit the regression N rounds on the pairs the second pass visits (DAgger)",
    )
    ap.add_argument("--depth", action="store_true", help="fit the hull depth's weight too")
    ap.add_argument(
        "--cols", default="0,1,2,3", help="the columns of pair_features to fit (--depth adds 6)"
    )
    ap.add_argument(
        "--ri-labels", action="store_true", help="label and weight pairs by their RI change"
    )
    ap.add_argument(
        "--grid", choices=("all", "logit"), default="all", help="logit: only shift and scales"
    )
    ap.add_argument("--no-loco", action="store_true", help="the train fit only")
    ap.add_argument("--rough-alphas", default="", help="pick rough_alpha first, e.g. 0,0.75,1")
    return ap


def _logit_grid(args) -> tuple[dict, list]:
    """The logistic fit's settings (LOGIT's keys) and the grid of ``args``."""
    cols = tuple(int(c) for c in args.cols.split(","))
    logit = dict(
        cols=cols + (6,) if args.depth and 6 not in cols else cols,
        trajectory=args.trajectory,
        labels="ri" if args.ri_labels else "majority",
    )
    grid = GRID if args.grid == "all" else LOGIT_GRID
    k = max(n for n, (key, _) in enumerate(grid) if key == "b3_scale") + 1
    more = [(f"b{c}_scale", SCALES) for c in logit["cols"] if c > 3]
    if more:  # their scales after the others
        grid = grid[:k] + more + grid[k:]
    return logit, grid


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    corpus = Path(args.corpus)
    index = json.loads((corpus / "psb-train" / "index.json").read_text())
    entries = [e for e in index if e.get("human_segmentations")]
    if args.only:
        entries = [e for e in entries if e["category"] in args.only.split(",")]
    models = [Model(corpus, e) for e in entries]
    print(f"{len(models)} fitting models from {corpus / 'psb-train'}", flush=True)

    def log(msg):
        print(msg, flush=True)

    start = DecomposeOptions(**parse_variant(",".join(args.set))[1])
    logit, grid = _logit_grid(args)
    out = Path(args.out)
    if args.rough_alphas and not args.loco_only:
        alphas = [float(a) for a in args.rough_alphas.split(",")]
        start = _choose_alpha(models, start, alphas, log, logit, grid)
    if args.loco_only:
        res = json.loads(out.read_text())
        o = dataclasses.replace(start, **_tuples(res["train"]))
        adj = res["adjust"]
    else:
        log("train (all fitting models):")
        o, adj, err = fit(models, start, grid, log=log, logit=logit)
        o = dataclasses.replace(o, **THUMBNAILS)
        e2 = evaluate(models, o)
        log(f"with {THUMBNAILS} for the thumbnails: {e2:.4f}")
        res = dict(train=fitted(o), adjust=adj, train_ri_fit=round(err, 4), train_ri=round(e2, 4))
        if logit != LOGIT or grid is not GRID:
            res["logit"] = dict(logit, grid=args.grid)
        out.write_text(json.dumps(res, indent=1) + "\n")
    if args.no_loco:
        return 0
    res["loco"] = {}
    for cat in sorted({m.category for m in models}):
        log(f"without {cat}:")
        rest = [m for m in models if m.category != cat]
        oc, _, err = fit(rest, o, LOCO_GRID, adj=adj, log=log, logit=logit)
        res["loco"][cat] = dict(fitted(oc), fold_ri=round(err, 4))
        out.write_text(json.dumps(res, indent=1) + "\n")
    log(f"wrote {out}")
    return 0


def _choose_alpha(models, start: DecomposeOptions, alphas, log, logit, grid):
    """``start`` with the ``rough_alpha`` whose own logistic fit (shift, scales) scores best."""
    opt = {a: dataclasses.replace(start, rough_alpha=a) for a in alphas}
    adjusts = [(k, v) for k, v in grid if _adjusts(k)]
    scores = {a: fit(models, opt[a], adjusts, log=log, logit=logit)[2] for a in alphas}
    best = min(alphas, key=lambda a: (scores[a], a))
    log("rough_alpha " + ", ".join(f"{a}: {e:.4f}" for a, e in scores.items()) + f" -> {best}")
    return dataclasses.replace(start, rough_alpha=best)


def _tuples(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in FITTED}


if __name__ == "__main__":
    raise SystemExit(main())
