"""Region merging passes of the decomposition, over the patch graph.

``merge_patches``: first pass, greedy merging of patches across their
cheapest boundary (concavity and thickness), with a Felzenszwalb-Huttenlocher
adaptive stop; it over-segments on purpose. ``merge_parts``: second pass over
whole regions, a logistic score of the boundary's shape (neck, concavity,
share) decides which pairs humans would call one part. ``merge_tubes``: third
pass, joins the runs of one limb cut across (no crease, the thickness goes
on). Each returns (p,) region of each patch. See docs/decisions/decompose.md.
"""

from __future__ import annotations

import dataclasses
import heapq
from itertools import repeat

import numpy as np

from ...options import DecomposeOptions
from .hull import hull_depth
from .patches import PatchGraph


class _Greedy:
    """State of the first pass: per region, its area, area x mean log
    thickness and the mean itself, neighbours {region: [boundary length,
    length x concavity]} (one list shared by both ends), version (stale heap
    entries), the dearest merge inside it, and its own heap of the pairs it
    pushed at its last merge (cost, lo, hi, version lo, version hi). The
    pass's heap holds one entry per region, the top of its own heap: a
    merge heapifies its region's pairs and pushes one entry, not one per
    neighbour (a pair is valid while neither end has changed, so it has one
    valid entry at most and the order of the valid ones is that of one heap
    of all pairs). Plain Python lists and dicts: about 1300 patches and 1200
    merges, where NumPy scalar indexing would cost more than the work.
    """

    def __init__(self, pg: PatchGraph, thick: np.ndarray, total_area: float, o: DecomposeOptions):
        n = len(pg.area)
        self.area = pg.area.astype(float).tolist()
        self.tw = (pg.area * np.log(np.maximum(thick, 1e-300))).tolist()
        self.mt = (np.asarray(self.tw) / np.asarray(self.area)).tolist()
        self.nbr = [dict() for _ in range(n)]
        for a, b, L, k in zip(
            pg.ea.tolist(), pg.eb.tolist(), pg.length.tolist(), (pg.length * pg.kappa).tolist()
        ):
            e = [L, k]
            self.nbr[a][b] = e
            self.nbr[b][a] = e
        self.parent = list(range(n))
        self.ver = [0] * n
        self.inner = [0.0] * n
        self.own = [[] for _ in range(n)]  # pairs pushed by each region, a heap
        self.small = o.small_region * total_area
        self.w_thick, self.power = o.w_thick, o.small_power  # for ``_first_costs``
        # (the cost's constants; x ** 1.0 is x)
        self.consts = self.small, o.w_thick, o.small_power, o.merge_cost, o.small_power == 1.0

    def merge(self, a: int, b: int, c: float, heap: list) -> None:
        """Merge region b into a (a merge of cost c); a's new pairs at most
        ``merge_cost`` (a dearer one would end the pass when popped, after
        every cheaper one) become its own heap. Written out, not in a method
        per pair: this loop is most of the first pass's time."""
        nbr, ver, area, tw, mt, inner = self.nbr, self.ver, self.area, self.tw, self.mt, self.inner
        ia, ib = inner[a], inner[b]
        if ib > ia:
            ia = ib
        inner[a] = c if c > ia else ia
        self.parent[b] = a
        aa = area[a] + area[b]
        area[a] = aa
        tw[a] += tw[b]
        ma = tw[a] / aa
        mt[a] = ma
        na = nbr[a]
        del na[b]
        for s_, e in nbr[b].items():
            if s_ == a:
                continue
            ea = na.get(s_)
            if ea is None:
                na[s_] = e
            else:
                ea[0] += e[0]
                ea[1] += e[1]
                e = ea
            ns = nbr[s_]
            del ns[b]
            ns[a] = e
        nbr[b] = {}
        va = ver[a] + 1
        ver[a] = va
        ver[b] += 1
        small, w_thick, power, stop, linear = self.consts
        own = []
        add = own.append
        for s_, (L, K) in na.items():
            # the same arithmetic as ``_first_costs`` (|x - y|, min symmetric;
            # m < small exactly where m / small < 1)
            cc = K / L if L > 0 else 0.0
            d = ma - mt[s_]
            cc += w_thick * (d if d >= 0 else -d)
            a_s = area[s_]
            m = aa if aa < a_s else a_s
            if m < small:
                cc *= m / small if linear else (m / small) ** power
            if cc > stop:
                continue
            if a < s_:
                add((cc, a, s_, va, ver[s_]))
            else:
                add((cc, s_, a, ver[s_], va))
        self.own[b] = []
        self.own[a] = own
        if own:
            heapq.heapify(own)
            heapq.heappush(heap, own[0] + (a,))

    def refresh(self, r: int, heap: list) -> None:
        """Drop the top pair of region r's own heap (taken, refused or
        stale) and the stale ones under it; push r's next pair."""
        own, ver = self.own[r], self.ver
        pop = heapq.heappop
        pop(own)
        while own:
            _, lo, hi, vlo, vhi = own[0]
            if ver[lo] == vlo and ver[hi] == vhi:
                heapq.heappush(heap, own[0] + (r,))
                return
            pop(own)


def merge_patches(pg: PatchGraph, thick: np.ndarray, total_area: float, o: DecomposeOptions):
    """First pass: greedy merging of patches, cheapest boundary first.

    cost(A, B) = mean concavity along the shared boundary
                 + w_thick * |mean log thickness A - B|,
    scaled down for regions smaller than ``small_region``. A merge is taken
    when its cost is below ``merge_cost`` and, Felzenszwalb-Huttenlocher
    style, below the dearest merge inside either region plus
    ``adaptive / area share``: a boundary is kept when it is clearly
    stronger than the variation inside both regions.
    thick : (p,) thickness per patch. Returns (p,) region (a representative
    patch) of each patch.
    """
    st = _Greedy(pg, thick, total_area, o)
    nbr, ver, inner, area = st.nbr, st.ver, st.inner, st.area
    adapt = o.adaptive * total_area
    c0 = _first_costs(pg, st)
    x = c0 <= o.merge_cost  # the pairs dearer than that are never taken
    for e in zip(c0[x].tolist(), pg.ea[x].tolist(), pg.eb[x].tolist(), repeat(0), repeat(0)):
        st.own[e[1]].append(e)
    heap = []
    for r, own in enumerate(st.own):
        if own:
            heapq.heapify(own)
            heap.append(own[0] + (r,))
    heapq.heapify(heap)
    pop, merge, refresh = heapq.heappop, st.merge, st.refresh
    while heap:
        c, a, b, va, vb, r = pop(heap)
        if ver[r] != (va if r == a else vb):
            continue  # r changed: it has pushed a newer pair, or is merged
        if ver[a] != va or ver[b] != vb:
            refresh(r, heap)
            continue
        if adapt > 0 and (c > inner[a] + adapt / area[a] or c > inner[b] + adapt / area[b]):
            refresh(r, heap)
            continue
        if len(nbr[a]) < len(nbr[b]):
            a, b = b, a
        merge(a, b, c, heap)
    root = np.asarray(st.parent)
    while True:
        nxt = root[root]
        if (nxt == root).all():
            return root
        root = nxt


def _first_costs(pg: PatchGraph, st: _Greedy) -> np.ndarray:
    """(q,) first-pass cost of every adjacent patch pair (``merge_patches``),
    at once; ``_Greedy.merge`` computes the same in Python floats."""
    L, K = pg.length, pg.length * pg.kappa
    area, mt = np.asarray(st.area), np.asarray(st.mt)
    c = np.where(L > 0, K / np.where(L > 0, L, 1.0), 0.0)
    c = c + st.w_thick * np.abs(mt[pg.ea] - mt[pg.eb])
    s = np.minimum(area[pg.ea], area[pg.eb]) / st.small
    return np.where(s < 1, c * s**st.power, c)


def unique_inverse(key: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` for keys in 0..n-1, the same
    arrays; by a table instead of a sort when n is small."""
    if n > 1 << 16:
        uk, inv = np.unique(key, return_inverse=True)
        return uk, inv.ravel()
    have = np.zeros(n, bool)
    have[key] = True
    return np.flatnonzero(have), (np.cumsum(have) - 1)[key]


def _join(reg: np.ndarray, i: int, j: int) -> np.ndarray:
    """Region j merged into i < j, regions numbered 0..R-1 again: what
    ``np.unique(..., return_inverse=True)`` makes of it, without the sort."""
    reg[reg == j] = i
    reg -= reg > j
    return reg


def pair_stats(pg: PatchGraph, reg: np.ndarray):
    """Adjacent region pairs (i < j) with boundary length and concavity sums."""
    R = int(reg.max()) + 1
    a, b = reg[pg.ea], reg[pg.eb]
    x = a != b
    L = pg.length[x]
    perim = np.bincount(a[x], weights=L, minlength=R) + np.bincount(b[x], weights=L, minlength=R)
    key = np.minimum(a[x], b[x]) * R + np.maximum(a[x], b[x])
    uk, inv = unique_inverse(key, R * R)
    Lp = np.bincount(inv, weights=L)
    Kp = np.bincount(inv, weights=(pg.length * pg.second_kappa)[x])
    return uk // R, uk % R, Lp, Kp, perim


def pair_features(
    pg: PatchGraph,
    reg: np.ndarray,
    lt: np.ndarray | None = None,
    depth: bool = False,
    cache: dict | None = None,
):
    """Adjacent region pairs of ``reg`` (p,) (regions numbered 0..R-1): (i,
    j (n,) with i < j, X (n, 6) with the columns 1, log neck, conc, share,
    dthick, size of ``merge_parts``; with ``depth`` (n, 7), the seventh the
    log hull depth, ``hull_depth``, with its ``cache``). ``lt`` (p,): area x
    log thickness per patch (dthick is 0 without it)."""
    R = int(reg.max()) + 1
    area = np.bincount(reg, weights=pg.area, minlength=R)
    i, j, L, K, perim = pair_stats(pg, reg)
    small = np.where(area[i] < area[j], i, j)
    X = np.zeros((len(i), 7 if depth else 6))
    if depth:
        X[:, 6] = hull_depth(pg, reg, i, j, L, area[small], cache)
    X[:, 0] = 1.0
    X[:, 1] = np.log(np.maximum(L / np.sqrt(np.maximum(area[small], 1e-300)), 1e-12))
    X[:, 2] = K / np.maximum(L, 1e-300)
    X[:, 3] = L / np.maximum(perim[small], 1e-300)
    if lt is not None:
        mlt = np.bincount(reg, weights=lt, minlength=R) / np.maximum(area, 1e-300)
        X[:, 4] = np.abs(mlt[i] - mlt[j])
    X[:, 5] = np.log(np.maximum(area[small] / float(pg.area.sum()), 1e-12))
    return i, j, X


def roughness(pg: PatchGraph) -> float:
    """The model's roughness: the boundary-length weighted mean concavity of
    all adjacent patch pairs (drapery or curls: 0.02-0.04; smooth, 0.005)."""
    return float(np.average(pg.kappa, weights=pg.length)) if pg.length.sum() > 0 else 0.0


def second_pass_graph(pg: PatchGraph, o: DecomposeOptions) -> PatchGraph:
    """The patch graph the second pass scores: with ``rough_alpha`` on, its
    concavity (``kappa2``, or ``kappa``) over (roughness / ``rough_ref``) **
    ``rough_alpha``, so that a crease counts against the model's own
    surface: a fold of drapery weighs less than the same bend on a smooth
    body."""
    if o.rough_alpha <= 0:
        return pg
    f = (max(roughness(pg), 1e-12) / o.rough_ref) ** o.rough_alpha
    return dataclasses.replace(pg, kappa2=pg.second_kappa / f)


def merge_parts(
    pg: PatchGraph, reg: np.ndarray, o: DecomposeOptions, thick: np.ndarray | None = None
) -> np.ndarray:
    """Second pass over whole regions: merge a pair while a logistic score
    says the humans would call it one part.

    Features of a pair (P the smaller region, B the larger):
      neck  = boundary length / sqrt(area of P): small for a limb, whose
              boundary is one short loop, large for a split flat face;
      conc  = mean concavity along the boundary (minima rule; at the
              scale of parts where ``conc_scale`` is on: ``pg.kappa2``;
              over the model's roughness: ``second_pass_graph``);
      share = the fraction of P's perimeter that borders B;
      dthick = |mean log thickness of P - of B| (needs ``thick``);
      size  = log of P's share of the total area;
    depth = log hull depth (``hull_depth``; computed only where b6 != 0).
    score = b0 + b1 log(neck) + b2 conc + b3 share + b4 dthick + b5 size
    + b6 depth, with (b0..b6) = ``o.part_logit`` (missing weights are 0),
    fitted by bench/fit_decompose.py. The best-scoring pair is merged first,
    then the features are computed again.
    """
    reg = np.unique(reg, return_inverse=True)[1].ravel()
    pg = second_pass_graph(pg, o)
    depth = len(o.part_logit) > 6 and o.part_logit[6] != 0
    n = 7 if depth else 6
    b = np.array(tuple(o.part_logit) + (0.0,) * (n - len(o.part_logit)))[:n]
    lt = np.log(np.maximum(thick, 1e-300)) * pg.area if thick is not None else None
    return greedy_merge(pg, reg, lt, depth, best_score(b), {})


def greedy_merge(pg: PatchGraph, reg: np.ndarray, lt, depth: bool, choose, cache=None):
    """Merge adjacent regions of ``reg`` (p,) (0..R-1) one pair at a time:
    at each state ``choose(reg, i, j, X)`` gets the pairs (``pair_features``
    with ``lt``, ``depth``, ``cache``) and returns the one to merge, or None
    to stop. Returns the last state (``reg`` is changed in place)."""
    while int(reg.max()) > 0:
        i, j, X = pair_features(pg, reg, lt, depth, cache)
        if i.size == 0:
            break
        k = choose(reg, i, j, X)
        if k is None:
            break
        reg = _join(reg, int(i[k]), int(j[k]))
    return reg


def best_score(b: np.ndarray):
    """The second pass's rule for ``greedy_merge``: the pair of the highest
    score X @ ``b``, while that is above 0."""

    def choose(reg, i, j, X):
        score = X @ b
        k = int(np.argmax(score))
        return k if score[k] > 0 else None

    return choose


def merge_tubes(
    pg: PatchGraph, reg: np.ndarray, thick: np.ndarray, o: DecomposeOptions
) -> np.ndarray:
    """Third pass: join the runs of one limb cut across (a tentacle's tip and
    its base, end to end), which the second pass keeps apart because a cut
    across a tube is a short loop, as a limb's attachment is.

    A pair of regions, neither of them the main body (largest area x
    thickness), is merged when its boundary has no concave crease and the
    limb goes on through it at about the same thickness:
      conc  = mean concavity along the boundary < ``tube_conc``;
      |log(tP / tB)| < log ``tube_thick``, tP and tB the boundary-length
              weighted mean thickness of the patches along it on each side.
    (A bound on the normals' bend across the boundary, convex or concave,
    was measured and dropped: adjacent patches on a thin tube wrap around
    it, so their normals differ by 0.15-0.4 (1 - cos) inside a tentacle as
    at a limb's attachment; 1 - cos < 0.1 blocked nearly every merge.)
    The pair with the least concavity goes first; after each merge the
    statistics are recomputed (a handful of merges per model). A union that
    bends strongly is cut again by the bent-part split, which runs next.
    Returns (p,) region of each patch.
    """
    reg = np.unique(reg, return_inverse=True)[1].ravel()
    ea, eb, L, area_p = pg.ea, pg.eb, pg.length, pg.area
    lt = np.log(np.maximum(thick, 1e-300))
    lim = np.log(o.tube_thick)
    while True:
        R = int(reg.max()) + 1
        if R <= 2:
            return reg
        vol = np.bincount(reg, weights=area_p * thick, minlength=R)
        body = int(np.argmax(vol))
        a, b = reg[ea], reg[eb]
        x = (a != b) & (a != body) & (b != body)
        if not x.any():
            return reg
        lo, hi = np.minimum(a[x], b[x]), np.maximum(a[x], b[x])
        # thickness on the lo side and on the hi side of each boundary edge
        t_lo = np.where(a[x] == lo, lt[ea[x]], lt[eb[x]])
        t_hi = np.where(a[x] == lo, lt[eb[x]], lt[ea[x]])
        uk, inv = unique_inverse(lo * R + hi, R * R)
        w = L[x]
        Lp = np.bincount(inv, weights=w)
        conc = np.bincount(inv, weights=(w * pg.kappa[x])) / np.maximum(Lp, 1e-300)
        dt = np.abs(np.bincount(inv, weights=w * t_lo) - np.bincount(inv, weights=w * t_hi))
        dt = dt / np.maximum(Lp, 1e-300)
        ok = (conc < o.tube_conc) & (dt < lim)
        if not ok.any():
            return reg
        k = int(np.flatnonzero(ok)[np.argmin(conc[ok])])
        i, j = int(uk[k] // R), int(uk[k] % R)
        reg = _join(reg, i, j)
