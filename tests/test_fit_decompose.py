"""bench/fit_decompose.py's pairs on one psb-train model: the states the
second pass visits (``--trajectory``) start at the first pass's pairs and
follow ``merge_parts``; the RI labels (``--ri-labels``) are what a merge
does to the Rand Index error; the oracle pass (bench/oracle_decompose.py)
lowers it at every merge; with ``rough_alpha`` the pairs carry the concavity
the second pass scores.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _decompose_pairs import oracle, ri_change, walk
from bench_decompose import rand_index_error  # bench/ is on pytest's pythonpath
from fit_decompose import Model
from helpers import CORPUS

from gltf_thumbs.options import DecomposeOptions
from gltf_thumbs.stages.decompose.merge import _join, merge_parts, pair_features, roughness

pytestmark = pytest.mark.skipif(
    not (CORPUS / "psb-train" / "index.json").is_file(),
    reason=f"corpus not found at {CORPUS} (set GLTF_THUMBS_CORPUS)",
)


@pytest.fixture(scope="module")
def cup():
    index = json.loads((CORPUS / "psb-train" / "index.json").read_text())
    entry = next(e for e in index if e["path"].endswith("/23.off"))
    return Model(CORPUS, entry)


def test_visited_states_follow_the_second_pass(cup):
    o = DecomposeOptions()
    X0, y0, w0 = cup.pairs(o)
    X, y, w = cup.visited(o)
    np.testing.assert_array_equal(X[: len(X0)], X0)  # the first state: the first pass's pairs
    np.testing.assert_array_equal(y[: len(y0)], y0)
    np.testing.assert_array_equal(w[: len(w0)], w0)
    s = cup.surface(o)
    first = np.unique(cup.first(o), return_inverse=True)[1].ravel()
    merged = len(np.unique(first)) - len(np.unique(merge_parts(s.pg, first, o, s.thick)))
    assert merged >= 1
    # one state per merge, and the one it stops at: the pairs of each are new rows
    assert len(np.unique(X, axis=0)) > len(X0)
    assert len(X) >= len(X0) + merged  # a merge leaves at least one pair to score


def test_ri_labels_are_the_rand_index_change(cup):
    o = DecomposeOptions()
    s = cup.surface(o)
    assert s.parent is None and len(s.g0.keep) == len(cup.mesh.faces)  # faces = input faces
    reg = np.unique(cup.first(o), return_inverse=True)[1].ravel()
    i, j, X = pair_features(s.pg, reg)
    _, y, w = ri_change(cup.segs, s, reg, i, j, X)
    lab = np.empty(len(cup.mesh.faces), np.int64)

    def err(r):
        lab[s.g0.keep] = r[s.patch]
        return np.mean([rand_index_error(lab, h) for h in cup.segs])

    e0 = err(reg)
    for k in range(min(len(i), 6)):
        d = err(_join(reg.copy(), int(i[k]), int(j[k]))) - e0
        assert d == pytest.approx(-w[k] if y[k] else w[k], abs=1e-9)


def test_oracle_lowers_the_error_at_every_merge(cup):
    o = DecomposeOptions()
    s = cup.surface(o)
    reg = np.unique(cup.first(o), return_inverse=True)[1].ravel()
    lab = np.empty(len(cup.mesh.faces), np.int64)

    def err(r):
        lab[s.g0.keep] = r[s.patch]
        return np.mean([rand_index_error(lab, h) for h in cup.segs])

    states, last = walk(s, reg, None, False, lambda r, i, j, X: err(r), oracle(cup.segs, s))
    assert len(states) >= 2 and all(b < a for a, b in zip(states, states[1:]))
    assert err(last) == pytest.approx(states[-1])


def test_the_fit_sees_the_concavity_the_second_pass_scores(cup):
    """With ``rough_alpha`` on, the fit's pairs carry the concavity over the
    model's roughness (``merge.second_pass_graph``), the other columns as off."""
    off = DecomposeOptions(rough_alpha=0.0)
    on = dataclasses.replace(off, rough_alpha=0.75)
    X0, y0, _ = cup.pairs(off)
    X1, y1, _ = cup.pairs(on)
    f = (roughness(cup.surface(off).pg) / off.rough_ref) ** 0.75
    np.testing.assert_allclose(X1[:, 2], X0[:, 2] / f, rtol=1e-9)
    np.testing.assert_array_equal(np.delete(X1, 2, axis=1), np.delete(X0, 2, axis=1))
    np.testing.assert_array_equal(y1, y0)
