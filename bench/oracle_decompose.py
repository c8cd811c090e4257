"""What a second pass that knew the humans' answer would score: the headroom of the merge rule.

Per model of psb/ and psb-train/: the first pass as the defaults run it,
then the second pass replaced by the oracle of bench/_decompose_pairs.py
(merge the adjacent pair whose merge lowers the mean Rand Index error
against the human segmentations most, while one does; greedy, so a bound
from below on what a rule could not reach, not the best possible), then the
later passes as usual (third pass, bent parts, clean-up). One row per
category: the oracle, the defaults, no second pass at all. A category whose
oracle is far below the defaults is lost in the merge rule; one whose
oracle is near them is lost before (the first pass's regions) or after.
Numbers: docs/decisions/decompose.md, "A trajectory-aware fit of the second
pass".

    .venv/bin/python bench/oracle_decompose.py --corpus ../shared/corpus
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _decompose_pairs import oracle, walk  # noqa: E402
from bench_decompose import rand_index_error  # noqa: E402
from fit_decompose import Model  # noqa: E402

from gltf_thumbs.options import DecomposeOptions  # noqa: E402
from gltf_thumbs.stages.decompose.core import face_labels, merge_regions  # noqa: E402


def scores(m: Model, o: DecomposeOptions) -> tuple[float, float, float]:
    """RI error of the oracle second pass, of the defaults, of none."""
    s = m.surface(o)
    first = np.unique(m.first(o), return_inverse=True)[1].ravel()
    _, best = walk(s, first.copy(), None, False, None, oracle(m.segs, s))
    off = dataclasses.replace(o, part_logit=())

    def ri(reg, oo):
        lab = face_labels(m.mesh, s, merge_regions(s, reg, oo)[0])
        return float(np.mean([rand_index_error(lab, h) for h in m.segs]))

    return ri(best, off), ri(first, o), ri(first, off)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default="../shared/corpus")
    corpus = Path(ap.parse_args(argv).corpus)
    o = DecomposeOptions()
    for name, index in (("psb/ (held out)", "index.json"), ("psb-train/", "psb-train/index.json")):
        entries = [
            e for e in json.loads((corpus / index).read_text()) if e.get("human_segmentations")
        ]
        rows = [(e["category"], scores(Model(corpus, e), o)) for e in entries]
        print(f"\n{name}\n{'category':<10} {'oracle':>7} {'default':>7} {'none':>7}")
        for c in sorted({c for c, _ in rows}) + ["MEAN"]:
            v = np.mean([r for k, r in rows if c in (k, "MEAN")], axis=0)
            print(f"{c:<10} " + " ".join(f"{x:7.3f}" for x in v), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
