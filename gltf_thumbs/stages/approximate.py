"""Stage 4, approximate: d-cylinders per budget, coarse to fine.

Public entry point: ``approximate(descriptor, budget, options) -> Thumbnail``.

A d-cylinder spans slices ``first..last`` of one part. Its model of the part
is the linear interpolation, along axis 0, between the skeleton points and
radii of its two end slices (an elliptic frustum). Consecutive d-cylinders of
a part share their end slice, so a part of c d-cylinders is cut at c-1 slices.

Error (the paper's Eq. 1-4): E = w1*psi1 + w2*psi2 + w3*psi3, summed over the
slices k of the d-cylinder, each slice weighted by its thickness dx/D:
  surface  psi1: |P_k - P^_k| / D                  (ellipse perimeters)
  location psi2: 2*pi*|c_k - c^_k| / D             (skeleton point offset)
  volume   psi3: |A_k - A^_k| / (D * sqrt(a_k b_k)) (ellipse areas)
with D the model's bounding-box diagonal. The three terms are scaled so an
error of delta in a radius, in the skeleton position, or in the mean radius
counts about the same (2*pi*delta/D), and E is dimensionless, so the errors
of different parts compare in one priority queue. Perimeters use Ramanujan's
approximation.

Split rule (``split="worst"``, the paper): repeatedly take the d-cylinder of
largest E and cut it at its interior slice of largest per-slice error, until
the budget is met, no d-cylinder has E > ``min_error``, or none can be cut
(each d-cylinder spans at least ``min_slices`` slice intervals).
``split="gain"`` (the default) looks one cut ahead: every d-cylinder knows
its best cut (least E(first, c) + E(c, last), all cuts at once in
``split_errors``) and the one whose E falls most is cut there; ``"best"``
cuts the d-cylinder of largest E at its best cut. Deterministic: ties go to
the lower part and slice index. Greedy and deterministic, so the cuts of a
smaller budget are a prefix of the cuts of a larger one (for the same kept
parts): LODs nest, and their rings can share vertices (see geometry.py).

Rejected, measured on 18 Princeton models (bench/_quality_ab.py): measuring E
and the cut against each d-cylinder's least-squares line (what geometry.py
draws) instead of its end slices: silhouette IoU at LOD 20 0.899 -> 0.862;
letting a part come in only when its missing error (its whole perimeter and
area) beats the best split: LOD 7 0.778 -> 0.741, parts kept 0.85 -> 0.49;
keeping parts by that size instead of by volume: no change (0.778 -> 0.779).

Budgets smaller than the number of parts: a LOD never holds more d-cylinders
than its budget, so it keeps some parts (the main body always) and lists the
others in ``parts_dropped``. ``keep="volume"`` (the paper preset) keeps the
largest; ``keep="silhouette"`` (the default) keeps, greedily, the part that
adds the most pixels to the kept parts' silhouette (64 px masks of the
slices' ellipses from the 3 axes and the 4 cube diagonals), and no part
adding under ``keep_min`` = 3% of it: that budget splits the kept parts
instead (a leg segment hidden behind the body, the octopus' twentieth arm
piece). Merging dropped parts into a neighbour was rejected: a merged
cylinder would span the gap between two parts, drawing material where the
model has none.

Measured (mean over the 38 Princeton models, silhouette IoU at LOD 7 / 20 /
50, with describe's radii="auto"; my cached-decomposition runs, then
bench/_quality_ab.py with the decompose of the day, A and B in one run):

  ============================================= ====== ====== ======
  approximate                                    7      20     50
  ============================================= ====== ====== ======
  volume, worst (before; radii auto)             0.792  0.898  0.918
  silhouette, worst                              0.7955 0.8982 0.9182
  silhouette, best                               0.7964 0.8994 0.9189
  silhouette, gain                               0.7984 0.8991 0.9195
  silhouette + keep_min 0.01 / 0.02, gain        0.7987 / 0.8049 at 7
  silhouette + keep_min 0.03, gain (kept)        0.8083 0.8991 0.9195
  silhouette + keep_min 0.04 / 0.05 / 0.08, gain 0.8073 / 0.8036 / 0.7827 at 7
  gain, radii fit (split alone, vs 0.778 ...)    0.7797 0.8932 0.9129
  kept, weights (0.2, 0.6, 0.2)                  0.8051 0.8999 0.9196
  kept, weights (0.5, 0.25, 0.25)                0.8080 0.8993 0.9197
  kept, weights (0.25, 0.25, 0.5)                0.8069 0.8997 0.9197
  kept, weights (0.1, 0.8, 0.1)                  0.8012 0.8977 0.9187
  kept, min_error 0 (the budgets are used anyway) 0.8083 0.8991 0.9196
  ============================================= ====== ====== ======
Greedy knot insertion on the drawn tube instead (each cut where it lowers
most the E of geometry's least-squares tube through all the part's cuts):
Princeton 1, 2, 21, 121, 141, 322: 0.8230 / 0.8842 / 0.9057 against 0.8226 /
0.8844 / 0.9059, 5x slower; not kept. The paper's equal weights stay. Files written before ``keep`` and ``split``
existed regenerate with volume / worst (options.apply_settings).

Whole change against the previous defaults, in one run of
``bench/_quality_ab.py --base describe.radii=fit,approximate.keep=volume,
approximate.split=worst`` with decompose at 048d781: IoU 0.795 -> 0.823 /
0.891 -> 0.903 / 0.908 -> 0.921 (B better on 89 / 87 / 68% of the models),
Chamfer 0.0135 -> 0.0117 / 0.0081 -> 0.0074 / 0.0078 -> 0.0067, worst part
0.0364 -> 0.0365 / 0.0081 -> 0.0089 / 0.0070 -> 0.0077, parts kept 0.84 ->
0.83 / 0.97 -> 0.96 / 0.97 -> 0.96. Against one plain cylinder per kept
part (bench_quality's "cylinders", same kept parts), worst-part distance is
beaten at LOD 7 on 79% -> 84% of the models (89% on the decompose before
55b8755: near ties, single models flip), on all at 20 and 50; IoU on 97% /
100% / 100%.
Slower (timeit, best of 5, Princeton 1 / 121 / 21 with 14 / 20 / 2 parts):
LOD 7 1.2 / 1.3 / 2.1 ms -> 51 / 34 / 11 ms (the masks, built only when the
parts outnumber the budget), LOD 50 12 / 11 / 14 ms -> 29 / 28 / 32 ms (all
cuts): under 0.1 s a model, against seconds of decomposition.
"""

from __future__ import annotations

import heapq

import numpy as np

from ..errors import InputError
from ..options import ApproximateOptions
from ..types import DCylinder, Part, PartsDescriptor, Thumbnail


def approximate(
    descriptor: PartsDescriptor, budget: int, options: ApproximateOptions = ApproximateOptions()
) -> Thumbnail:
    """The thumbnail descriptor of at most ``budget`` d-cylinders."""
    if not isinstance(budget, (int, np.integer)) or budget < 1:
        raise InputError("--lods", f"a budget must be a positive integer, got {budget!r}")
    for name, value, allowed in (
        ("keep", options.keep, KEEP_RULES),
        ("split", options.split, SPLIT_RULES),
    ):
        if value not in allowed:  # settings read back from a glb can hold anything
            raise InputError(
                f"approximate.{name}", f"unknown rule {value!r} (choose from {', '.join(allowed)})"
            )
    parts = descriptor.parts
    diag = max(descriptor.diagonal, 1e-300)
    weights = np.asarray(options.weights, dtype=np.float64)
    if options.keep == "silhouette" and len(parts) > budget:
        kept = _keep_by_silhouette(descriptor, budget, options.keep_res, options.keep_min)
    else:
        kept = _keep_parts(np.array([part_volume(p) for p in parts]), budget)
    dropped = tuple(i for i in range(len(parts)) if i not in kept)

    heap: list[tuple[float, int, int, int]] = []  # (-priority, part, first, last)
    done: list[DCylinder] = []
    error_of: dict[tuple[int, int, int], float] = {}
    cut_of: dict[tuple[int, int, int], int] = {}
    min_span = max(options.min_slices, 1)

    def push(p: int, first: int, last: int) -> None:
        err, per_slice = slice_errors(parts[p], first, last, diag, weights)
        e = float(err.sum())
        key = (p, first, last)
        error_of[key] = e
        priority = e
        if last - first >= 2 * min_span:
            lo = first + min_span
            if options.split == "worst":
                cut_of[key] = lo + int(np.argmax(per_slice[min_span : last - first - min_span + 1]))
            else:
                pair = split_errors(parts[p], first, last, min_span, diag, weights)
                cut_of[key] = lo + int(np.argmin(pair))
                if options.split == "gain":
                    priority = e - float(pair.min())
        heapq.heappush(heap, (-priority, p, first, last))

    for p in kept:
        push(p, 0, parts[p].n_slices - 1)
    count = len(kept)
    while count < budget and heap:
        neg, p, first, last = heapq.heappop(heap)
        key = (p, first, last)
        if error_of[key] <= options.min_error:
            if options.split != "gain":  # nothing left is worse: stop
                heapq.heappush(heap, (neg, p, first, last))
                break
            done.append(DCylinder(p, first, last, error_of[key]))
            continue
        if key not in cut_of:
            done.append(DCylinder(p, first, last, error_of[key]))
            continue
        cut = cut_of[key]
        push(p, first, cut)
        push(p, cut, last)
        count += 1
    done.extend(DCylinder(p, f, la, error_of[p, f, la]) for _, p, f, la in heap)
    cylinders = tuple(sorted(done, key=lambda c: (c.part, c.first)))
    return Thumbnail(
        budget=int(budget),
        cylinders=cylinders,
        parts_kept=tuple(sorted(kept)),
        parts_dropped=dropped,
        error=float(sum(c.error for c in cylinders)),
    )


def _keep_parts(volumes: np.ndarray, budget: int) -> list[int]:
    if len(volumes) <= budget:
        return list(range(len(volumes)))
    order = [0] + [int(i) for i in np.argsort(-volumes[1:], kind="stable") + 1]
    return sorted(order[:budget])


# view directions of the silhouettes that choose the parts to keep: the 3 axes
# and the 4 cube diagonals (a view and its opposite have mirrored masks)
VIEWS = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]], float
)
VIEWS /= np.linalg.norm(VIEWS, axis=1, keepdims=True)


KEEP_RULES = ("volume", "silhouette")
SPLIT_RULES = ("worst", "best", "gain")


def _keep_by_silhouette(
    descriptor: PartsDescriptor, budget: int, res: int, keep_min: float = 0.0
) -> list[int]:
    """The main body, then greedily the part that adds the most silhouette.

    Each part's footprint is the union of its slices' ellipses projected
    into ``res`` x ``res`` orthographic masks of the model from the 7 VIEWS;
    a part adds the pixels no part kept so far covers, summed over the
    views. A part hidden in the body's silhouette adds nothing however big
    it is. Ties go to the lower part index.
    """
    masks = part_masks(descriptor, max(int(res), 8))
    covered = masks[0].copy()
    kept = [0]
    left = list(range(1, len(masks)))
    while len(kept) < budget and left:
        gains = [int((masks[p] & ~covered).sum()) for p in left]
        if max(gains) < keep_min * covered.sum():
            break
        best = left[int(np.argmax(gains))]
        kept.append(best)
        left.remove(best)
        covered |= masks[best]
    return sorted(kept)


def part_masks(descriptor: PartsDescriptor, res: int) -> np.ndarray:
    """(parts, 7, res * res) bool: each part's slices seen from the 7 VIEWS."""
    lo, hi = descriptor.bounds
    center = (lo + hi) / 2
    half = 0.55 * max(descriptor.diagonal, 1e-300)
    step = 2 * half / res / 2  # points half a pixel apart fill every pixel
    frames = []
    for v in VIEWS:
        u = np.cross(v, [0.0, 0.0, 1.0] if abs(v[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        frames.append((u, np.cross(v, u)))
    basis = np.stack([np.stack(f, 1) for f in frames])  # (7, 3, 2)
    out = np.zeros((len(descriptor.parts), len(VIEWS), res * res), bool)
    for i, part in enumerate(descriptor.parts):
        pts = _solid_points(part, step) - center
        for j in range(len(VIEWS)):
            px = np.floor((pts @ basis[j] / half + 1) * (res / 2)).astype(np.int64)
            ok = ((px >= 0) & (px < res)).all(axis=1)
            out[i, j, px[ok, 1] * res + px[ok, 0]] = True
    return out


def _solid_points(part: Part, step: float) -> np.ndarray:
    """(q, 3) source-frame points filling the part's slices at most ``step`` apart."""
    n = part.n_slices
    sub = max(1, int(np.ceil(part.dx / step)))
    t = (np.arange(n * sub) + 0.5) / sub - 0.5  # slice coordinate of each sub-slice
    x = part.x0 + (t + 0.5) * part.dx
    c = np.stack([np.interp(t, np.arange(n), part.centers[:, j]) for j in range(2)], 1)
    r = np.stack([np.interp(t, np.arange(n), part.radii[:, j]) for j in range(2)], 1)
    m = max(1, int(np.ceil(2 * r.max() / step)))
    g = (np.arange(m) + 0.5) / m * 2 - 1
    gy, gz = np.meshgrid(g, g)
    disk = np.stack([gy.ravel(), gz.ravel()], 1)
    disk = np.vstack([disk[(disk**2).sum(axis=1) <= 1], [[0.0, 0.0]]])
    yz = c[:, None, :] + r[:, None, :] * disk[None]  # (slices, d, 2)
    xs = np.broadcast_to(x[:, None, None], yz.shape[:2] + (1,))
    local = np.concatenate([xs, yz], axis=2).reshape(-1, 3)
    return local @ part.rotation.T + part.translation


def part_volume(part: Part) -> float:
    """Volume of the part's slices as elliptic slabs, source units cubed."""
    return float(np.pi * np.prod(part.radii, axis=1).sum() * part.dx)


def ellipse_perimeter(radii: np.ndarray) -> np.ndarray:
    """Ramanujan's perimeter of ellipses with semi-axes ``radii`` (..., 2)."""
    a, b = radii[..., 0], radii[..., 1]
    h = ((a - b) / np.maximum(a + b, 1e-300)) ** 2
    return np.pi * (a + b) * (1 + 3 * h / (10 + np.sqrt(4 - 3 * h)))


def interpolate(part: Part, first: int, last: int) -> tuple[np.ndarray, np.ndarray]:
    """The d-cylinder's centres and radii at slices first..last, (k, 2) each."""
    k = last - first
    t = (np.arange(k + 1) / max(k, 1))[:, None]
    c = (1 - t) * part.centers[first] + t * part.centers[last]
    r = (1 - t) * part.radii[first] + t * part.radii[last]
    return c, r


def split_errors(
    part: Part, first: int, last: int, min_span: int, diag: float, weights: np.ndarray
) -> np.ndarray:
    """E(first, c) + E(c, last) for every cut c in first+min_span..last-min_span, (m,)."""
    k = last - first
    j = np.arange(min_span, k - min_span + 1)[:, None]  # (m, 1) cut, relative
    i = np.arange(k + 1)[None, :]  # (1, k+1) slice, relative
    left = i <= j
    a = np.where(left, 0, j)  # each slice's d-cylinder ends, relative
    b = np.where(left, j, k)
    t = ((i - a) / (b - a))[..., None]
    c0, c1 = part.centers[first + a], part.centers[first + b]
    r0, r1 = part.radii[first + a], part.radii[first + b]
    per_slice = _errors(part.centers[first : last + 1], part.radii[first : last + 1],
                        (1 - t) * c0 + t * c1, (1 - t) * r0 + t * r1, diag, weights)  # fmt: skip
    return per_slice.sum(axis=1) * (part.dx / diag)


def slice_errors(
    part: Part, first: int, last: int, diag: float, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted error per slice of d-cylinder first..last.

    Returns (contribution (k,), per-slice error (k,)): the contribution is
    the per-slice error times the slice's thickness dx/D; E is its sum.
    """
    c_hat, r_hat = interpolate(part, first, last)
    per_slice = _errors(
        part.centers[first : last + 1], part.radii[first : last + 1], c_hat, r_hat, diag, weights
    )
    return per_slice * (part.dx / diag), per_slice


def _errors(c, r, c_hat, r_hat, diag: float, weights: np.ndarray) -> np.ndarray:
    """Per-slice weighted error of centres/radii ``c_hat``, ``r_hat`` (..., k, 2) against (k, 2)."""
    psi1 = np.abs(ellipse_perimeter(r) - ellipse_perimeter(r_hat)) / diag
    psi2 = 2 * np.pi * np.linalg.norm(c - c_hat, axis=-1) / diag
    mean_r = np.sqrt(np.maximum(np.prod(r, axis=-1), 1e-300))
    psi3 = np.pi * np.abs(np.prod(r, axis=-1) - np.prod(r_hat, axis=-1)) / (diag * mean_r)
    return weights[0] * psi1 + weights[1] * psi2 + weights[2] * psi3
