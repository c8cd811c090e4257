"""CPU time of ``decompose()``: this tree against another, on the PSB models.

Times the psb/ models of 10-30k faces (issue 14's target: at most 0.15 s
each on one core) with this tree's code and with another source tree's
(``--base``, e.g. a worktree of main), in separate processes that
alternate (base, this, base, this, ...), so both see the same load. Per
model, the minimum of ``--reps`` runs in each process, then the minimum
over the ``--rounds`` processes; prints one row per model (base s, this s,
ratio) and the medians and maxima. ``--labels`` also decomposes every model
of psb/ and psb-train/ with both trees and reports the models whose labels
are not ``np.array_equal`` (a speed-up that must not change any label).
``--set KEY=VALUE,...`` gives this tree's runs other options (an opt-in
variant's cost), as bench_decompose.py's ``--joint`` variants.

    .venv/bin/python bench/time_decompose.py --corpus ../shared/corpus \\
        --base ../wt/speedbase --labels

CPU time is ``time.process_time``; run it under ``nice -n 10`` on a shared
machine. Numbers of past runs: docs/decisions/decompose.md ("Time").
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent


def _models(corpus: Path, sets: tuple[str, ...]) -> list[Path]:
    return [f for s in sets for f in sorted((corpus / s / "off").glob("*.off"))]


def worker(corpus: Path, out: Path, reps: int, labels: bool, opts: str = "") -> None:
    """In the tree on sys.path: per-model minimum times (json) and labels,
    with the options ``opts`` ('key=value,...'; '' the defaults)."""
    from functools import partial

    from gltf_thumbs.stages.decompose.core import decompose
    from gltf_thumbs.stages.load import load_mesh

    if opts:
        from _decompose_joint import parse_variant

        from gltf_thumbs.options import DecomposeOptions

        decompose = partial(decompose, options=DecomposeOptions(**parse_variant(opts)[1]))

    times = {}
    for f in sorted(_models(corpus, ("psb",)), key=lambda p: int(p.stem)):
        mesh = load_mesh(f)
        if not 10_000 <= len(mesh.faces) <= 30_000:
            continue
        decompose(mesh)  # warm caches, not timed
        best = float("inf")
        for _ in range(reps):
            t0 = time.process_time()
            decompose(mesh)
            best = min(best, time.process_time() - t0)
        times[f.stem] = best
    (out / "times.json").write_text(json.dumps(times))
    if labels:
        lab = {
            f"{f.parent.parent.name}/{f.stem}": decompose(load_mesh(f)).face_labels
            for f in _models(corpus, ("psb", "psb-train"))
        }
        np.savez(out / "labels.npz", **{k.replace("/", "_"): v for k, v in lab.items()})


def _run(tree: Path, corpus: Path, out: Path, reps: int, labels: bool, opts: str = "") -> dict:
    out.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, __file__, "--worker", str(out), "--corpus", str(corpus)]
    cmd += ["--reps", str(reps)] + (["--labels"] if labels else []) + ["--set", opts]
    subprocess.run(cmd, env=env, check=True)
    return json.loads((out / "times.json").read_text())


def _label_check(a: Path, b: Path) -> None:
    la, lb = np.load(a / "labels.npz"), np.load(b / "labels.npz")
    differ = [
        k for k in la.files if not (la[k].dtype == lb[k].dtype and np.array_equal(la[k], lb[k]))
    ]
    print(f"labels: {len(la.files)} models, {len(differ)} not identical {differ}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--corpus", type=Path, default=HERE.parent / "shared" / "corpus")
    ap.add_argument("--base", type=Path, help="the other source tree (its gltf_thumbs/)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--labels", action="store_true")
    ap.add_argument("--set", default="", help="this tree's options, e.g. part_logit=a;b;c")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        return worker(a.corpus, a.worker, a.reps, a.labels, a.set)
    if a.base is None or not (a.corpus / "psb" / "off").is_dir():
        sys.exit("error: --base TREE and a --corpus with psb/off are needed")
    tmp = Path(tempfile.mkdtemp(prefix="time_decompose_"))
    base, new = [], []
    for i in range(a.rounds):
        first = a.labels and i == 0
        base.append(_run(a.base.resolve(), a.corpus, tmp / f"base{i}", a.reps, first))
        new.append(_run(HERE, a.corpus, tmp / f"new{i}", a.reps, first, a.set))
    mb = {k: min(r[k] for r in base) for k in base[0]}
    mn = {k: min(r[k] for r in new) for k in base[0]}
    ratio = {k: mn[k] / mb[k] for k in mb}
    print(f"{'model':>6} {'base_s':>7} {'this_s':>7} {'ratio':>6}")
    for k in mb:
        print(f"{k:>6} {mb[k]:7.3f} {mn[k]:7.3f} {ratio[k]:6.3f}")
    print(
        f"{len(mb)} models of 10-30k faces: median {statistics.median(mb.values()):.3f} -> "
        f"{statistics.median(mn.values()):.3f} s, max {max(mb.values()):.3f} "
        f"({max(mb, key=mb.get)}) -> {max(mn.values()):.3f} s ({max(mn, key=mn.get)}); "
        f"ratio median {statistics.median(ratio.values()):.3f} "
        f"({min(ratio.values()):.3f}-{max(ratio.values()):.3f}); load {os.getloadavg()[0]:.1f}"
    )
    if a.labels:
        _label_check(tmp / "base0", tmp / "new0")


if __name__ == "__main__":
    main()
