"""The second pass's region pairs with the humans' answer, for
bench/fit_decompose.py (the logistic fit's data) and bench/oracle_decompose.py.

A state is a labelling ``reg`` (p,) of the patches by regions 0..R-1; its
pairs are ``merge.pair_features``'s. ``majority`` labels a pair as the fit
always has (the majority of the human segmentations put both regions mostly
in one segment; weight: the smaller region's share of the area),
``ri_change`` by what merging it does to the Rand Index error. ``walk``
follows greedy merges from a state (``merge.greedy_merge``, the loop of
``merge.merge_parts``), with a rule that picks the pair to merge: ``policy``
(the logistic score, the pass itself) or ``oracle`` (the merge that lowers
the RI error most).
See docs/decisions/decompose.md, "A trajectory-aware fit of the second pass".
"""

from __future__ import annotations

import numpy as np

from gltf_thumbs.stages.decompose.merge import best_score, greedy_merge


def _human(s, h):
    """(k,) human segment of each face of ``s.g`` (0..H-1) and H."""
    src = s.g0.keep[s.parent] if s.parent is not None else s.g0.keep
    hl = np.unique(h, return_inverse=True)[1].ravel()[src]
    return hl, int(hl.max()) + 1


def majority(segs, s, reg, i, j, X):
    """(X, y, w): y = the majority of ``segs`` put both regions of each pair
    (i, j) mostly in one segment, w = the smaller region's share of the area."""
    R = int(reg.max()) + 1
    fr = reg[s.patch]
    votes = np.zeros(len(i))
    for h in segs:
        hl, H = _human(s, h)
        ov = np.bincount(fr * H + hl, weights=s.g.area, minlength=R * H).reshape(R, H)
        maj = ov.argmax(axis=1)
        votes += maj[i] == maj[j]
    area = np.bincount(reg, weights=s.pg.area, minlength=R) / s.pg.area.sum()
    return X, votes * 2 >= len(segs), np.minimum(area[i], area[j])


def ri_change(segs, s, reg, i, j, X):
    """(X, y, w): what merging each pair (i, j) does to the Rand Index error
    (mean over ``segs``): y = merging lowers it (the humans put at least half
    of the face pairs across the boundary in one segment), w = by how much
    (|pairs across - 2 x those joined| over all pairs)."""
    R = int(reg.max()) + 1
    fr = reg[s.patch]
    n = np.bincount(fr, minlength=R).astype(float)
    joined = np.zeros(len(i))
    for h in segs:
        hl, H = _human(s, h)
        c = np.bincount(fr * H + hl, minlength=R * H).reshape(R, H).astype(float)
        joined += (c[i] * c[j]).sum(axis=1) / len(segs)
    gain = 2 * joined - n[i] * n[j]
    return X, gain >= 0, np.abs(gain) / (len(fr) * (len(fr) - 1) / 2)


def walk(s, reg, lt, depth, label, choose):
    """Greedy merges from ``reg``: at each state the pairs, ``label(reg, i,
    j, X)`` of them recorded (label None: nothing), then ``choose(reg, i, j,
    X)`` -> the pair to merge, or None to stop. Returns (records, last state)."""
    out = []

    def step(reg, i, j, X):
        if label is not None:
            out.append(label(reg, i, j, X))
        return choose(reg, i, j, X)

    return out, greedy_merge(s.pg, reg, lt, depth, step)


def policy(part_logit, n: int):
    """``merge_parts``'s rule (``merge.best_score``) for weights ``part_logit``
    over the first ``n`` columns."""
    return best_score(np.array(tuple(part_logit) + (0.0,) * n)[:n])


def oracle(segs, s):
    """The merge that lowers the Rand Index error most, while one does."""

    def choose(reg, i, j, X):
        _, y, w = ri_change(segs, s, reg, i, j, X)
        g = np.where(y, w, -w)
        k = int(np.argmax(g))
        return k if g[k] > 0 else None

    return choose
