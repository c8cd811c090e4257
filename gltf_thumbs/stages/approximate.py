"""Stage 4, approximate: d-cylinders per budget, coarse to fine.

Public entry point: ``approximate(descriptor, budget, options) -> Thumbnail``.

A d-cylinder spans slices ``first..last`` of one part: the linear
interpolation of its end slices' skeleton points and radii (an elliptic
frustum); consecutive d-cylinders of a part share their end slice. Its error
is the paper's E = w1*psi1 + w2*psi2 + w3*psi3 (surface from the ellipse
perimeters, location from the skeleton offset, volume from the ellipse
areas), each slice weighted by its thickness over the model's diagonal D, so
all parts compare in one priority queue. Every significant part
(``significant_parts``) starts as one d-cylinder, even past the budget,
except one that hardly shows (``hidden_parts``): it joins when its error
drawn as nothing beats the next cut's gain. Then, deterministically, the
d-cylinder whose E falls most is cut at its best slice (``split="gain"``;
"worst" and "best": the paper's rule and a variant) until
the LOD holds ``budget`` or nothing is worth cutting; a smaller budget's cuts
are a prefix of a larger one's, so LODs nest. With ``strict_budget`` the
budget is a hard limit: ``keep`` ("silhouette" or "volume") picks the parts
shown, the others are listed in ``parts_dropped``. Measurements and rejected
variants: docs/decisions/approximate.md.
"""

from __future__ import annotations

import heapq
import weakref

import numpy as np
from scipy.special import gamma

from ..errors import InputError
from ..options import ApproximateOptions
from ..types import DCylinder, Part, PartsDescriptor, Thumbnail


def approximate(
    descriptor: PartsDescriptor, budget: int, options: ApproximateOptions = ApproximateOptions()
) -> Thumbnail:
    """The thumbnail descriptor of ``budget`` d-cylinders, or of one per significant part."""
    _check(budget, options)
    parts = descriptor.parts
    kept = choose_parts(descriptor, budget, options)
    hidden = hidden_parts(descriptor, kept, options)
    kept = [p for p in kept if p not in hidden]
    done = _cut(parts, kept, budget, max(descriptor.diagonal, 1e-300), options, hidden)
    kept = sorted(kept + [p for p in hidden if any(c.part == p for c in done)])
    dropped = tuple(i for i in range(len(parts)) if i not in kept)
    cylinders = tuple(sorted(done, key=lambda c: (c.part, c.first)))
    return Thumbnail(
        budget=int(budget),
        cylinders=cylinders,
        parts_kept=tuple(sorted(kept)),
        parts_dropped=dropped,
        error=float(sum(c.error for c in cylinders)),
    )


def _check(budget, options: ApproximateOptions) -> None:
    """InputError for a budget that is no positive integer or an unknown rule."""
    if not isinstance(budget, (int, np.integer)) or budget < 1:
        raise InputError(
            "approximate.budget", f"a budget must be a positive integer, got {budget!r}"
        )
    for name, value, allowed in (
        ("keep", options.keep, KEEP_RULES),
        ("split", options.split, SPLIT_RULES),
    ):
        if value not in allowed:  # settings read back from a glb can hold anything
            raise InputError(
                f"approximate.{name}", f"unknown rule {value!r} (choose from {', '.join(allowed)})"
            )


def _cut(
    parts, kept, budget: int, diag: float, options: ApproximateOptions, optional=()
) -> list[DCylinder]:
    """The d-cylinders of the ``kept`` parts after the greedy cuts (see header);
    an ``optional`` part joins as one d-cylinder when its error drawn as
    nothing (``missing_error``) is above the next cut's gain."""
    weights = np.asarray(options.weights, dtype=np.float64)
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
    for p in optional:
        heapq.heappush(heap, (-missing_error(parts[p], diag, weights), p, -1, -1))
    count = len(kept)
    while count < budget and heap:
        neg, p, first, last = heapq.heappop(heap)
        if first < 0:  # an optional part joins
            push(p, 0, parts[p].n_slices - 1)
            count += 1
            continue
        key = (p, first, last)
        if error_of[key] <= options.min_error:
            if options.split != "gain":  # nothing left is worse: stop
                heapq.heappush(heap, (neg, p, first, last))
                break
            done.append(DCylinder(p, first, last, error_of[key]))
        elif key not in cut_of:
            done.append(DCylinder(p, first, last, error_of[key]))
        else:
            push(p, first, cut_of[key])
            push(p, cut_of[key], last)
            count += 1
    return done + [DCylinder(p, f, la, error_of[p, f, la]) for _, p, f, la in heap if f >= 0]


def missing_error(part: Part, diag: float, weights: np.ndarray) -> float:
    """E of a part drawn as nothing: every slice against a point at its centre."""
    per = _errors(part.centers, part.radii, part.centers, 0 * part.radii, diag, weights)
    return float(per.sum() * (part.dx / diag))


def hidden_parts(descriptor: PartsDescriptor, kept, options: ApproximateOptions) -> list[int]:
    """The ``kept`` parts (never the body) of which less than
    ``options.hidden_share`` of the silhouette (``part_masks`` from the 7
    VIEWS) is covered by no other part: a strip along a crease, a part
    inside another. They take a d-cylinder only when it is worth a cut."""
    if options.hidden_share <= 0 or len(kept) < 2:
        return []
    masks = part_masks(descriptor, max(int(options.keep_res), 8))
    own = masks.sum(axis=(1, 2))
    alone = (masks & (masks.sum(axis=0) == 1)).sum(axis=(1, 2))  # pixels no other part covers
    return [p for p in kept if p != 0 and own[p] and alone[p] < options.hidden_share * own[p]]


def choose_parts(
    descriptor: PartsDescriptor, budget: int, options: ApproximateOptions
) -> list[int]:
    """The parts a LOD of ``budget`` d-cylinders shows, sorted.

    All of them when the budget allows; else the significant parts
    (``significant_parts``; none with ``options.strict_budget``), then, while
    the budget lasts, others by the ``options.keep`` rule.
    """
    parts = descriptor.parts
    if len(parts) <= budget:
        return list(range(len(parts)))
    forced = [] if options.strict_budget else significant_parts(descriptor, options.min_part_area)
    if len(forced) >= budget:
        return forced
    if options.keep == "silhouette":
        return _keep_by_silhouette(descriptor, budget, options.keep_res, options.keep_min, forced)
    return _keep_parts(np.array([part_volume(p) for p in parts]), budget, forced)


def significant_parts(descriptor: PartsDescriptor, min_area: float) -> list[int]:
    """The main body and every part of at least ``min_area`` of the parts' total area."""
    area = np.array([p.area for p in descriptor.parts], dtype=np.float64)
    total = max(float(area.sum()), 1e-300)
    return [0] + [i for i in range(1, len(area)) if area[i] >= min_area * total]


def _keep_parts(volumes: np.ndarray, budget: int, forced=()) -> list[int]:
    """The main body and the ``forced`` parts, then the largest by volume."""
    first = [0] + [p for p in forced if p != 0]
    order = first + [
        int(i) + 1 for i in np.argsort(-volumes[1:], kind="stable") if i + 1 not in first
    ]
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
    descriptor: PartsDescriptor, budget: int, res: int, keep_min: float = 0.0, forced=()
) -> list[int]:
    """The main body, then greedily the part that adds the most silhouette.

    Each part's footprint is the union of its slices' ellipses projected
    into ``res`` x ``res`` orthographic masks of the model from the 7 VIEWS;
    a part adds the pixels no part kept so far covers, summed over the
    views. A part hidden in the body's silhouette adds nothing however big
    it is. Ties go to the lower part index. The ``forced`` parts are kept first.
    """
    masks = part_masks(descriptor, max(int(res), 8))
    kept = [0] + [p for p in forced if p != 0]
    covered = np.logical_or.reduce(masks[kept])
    left = [p for p in range(1, len(masks)) if p not in kept]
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
    """(parts, 7, res * res) bool: each part's slices seen from the 7 VIEWS
    (the last descriptor's, kept: every LOD of a model asks for them)."""
    ref, key, masks = _MASKS.get("last", (None, None, None))
    if ref is not None and ref() is descriptor and key == res:
        return masks
    masks = _part_masks(descriptor, res)
    masks.flags.writeable = False
    _MASKS["last"] = (weakref.ref(descriptor), res, masks)
    return masks


_MASKS: dict = {}


def _part_masks(descriptor: PartsDescriptor, res: int) -> np.ndarray:
    """Each part's sub-slices (at most half a pixel apart) as filled ellipses
    (``RING`` points around) projected and drawn per view."""
    from PIL import Image, ImageDraw

    lo, hi = descriptor.bounds
    center = (lo + hi) / 2
    half = 0.55 * max(descriptor.diagonal, 1e-300)
    step = 2 * half / res / 2  # sub-slices half a pixel apart
    frames = []
    for v in VIEWS:
        u = np.cross(v, [0.0, 0.0, 1.0] if abs(v[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        frames.append((u, np.cross(v, u)))
    basis = np.stack([np.stack(f, 1) for f in frames])  # (7, 3, 2)
    out = np.zeros((len(descriptor.parts), len(VIEWS), res * res), bool)
    for i, part in enumerate(descriptor.parts):
        rings = _rings(part, step) - center  # (sub-slices, RING, 3)
        for j in range(len(VIEWS)):
            px = (rings @ basis[j] / half + 1) * (res / 2)
            img = Image.new("1", (res, res))
            draw = ImageDraw.Draw(img)
            for ring in px:
                draw.polygon(ring.ravel().tolist(), fill=1)
            out[i, j] = np.asarray(img).ravel()
    return out


RING = 24


def _rings(part: Part, step: float) -> np.ndarray:
    """(sub-slices, RING, 3) source-frame points around the part's slices'
    ellipses, interpolated at most ``step`` apart along its axis."""
    n = part.n_slices
    sub = max(1, int(np.ceil(part.dx / step)))
    t = (np.arange(n * sub) + 0.5) / sub - 0.5  # slice coordinate of each sub-slice
    x = part.x0 + (t + 0.5) * part.dx
    c = np.stack([np.interp(t, np.arange(n), part.centers[:, j]) for j in range(2)], 1)
    r = np.stack([np.interp(t, np.arange(n), part.radii[:, j]) for j in range(2)], 1)
    a = np.linspace(0, 2 * np.pi, RING, endpoint=False)
    yz = c[:, None, :] + r[:, None, :] * np.stack([np.cos(a), np.sin(a)], 1)[None]
    xs = np.broadcast_to(x[:, None, None], yz.shape[:2] + (1,))
    return np.concatenate([xs, yz], axis=2) @ part.rotation.T + part.translation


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
    areas = None
    if part.exponents is not None:
        e0, e1 = part.exponents[first + a], part.exponents[first + b]
        areas = (
            area_factor(part.exponents[first : last + 1]),
            area_factor((1 - t[..., 0]) * e0 + t[..., 0] * e1),
        )
    per_slice = _errors(part.centers[first : last + 1], part.radii[first : last + 1],
                        (1 - t) * c0 + t * c1, (1 - t) * r0 + t * r1, diag, weights, areas)  # fmt: skip
    return per_slice.sum(axis=1) * (part.dx / diag)


def slice_errors(
    part: Part, first: int, last: int, diag: float, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted error per slice of d-cylinder first..last.

    Returns (contribution (k,), per-slice error (k,)): the contribution is
    the per-slice error times the slice's thickness dx/D; E is its sum.
    """
    c_hat, r_hat = interpolate(part, first, last)
    areas = None
    if part.exponents is not None:  # the exponent interpolated like the radii
        t = np.arange(last - first + 1) / max(last - first, 1)
        e_hat = (1 - t) * part.exponents[first] + t * part.exponents[last]
        areas = (area_factor(part.exponents[first : last + 1]), area_factor(e_hat))
    per_slice = _errors(part.centers[first : last + 1], part.radii[first : last + 1],
                        c_hat, r_hat, diag, weights, areas)  # fmt: skip
    return per_slice * (part.dx / diag), per_slice


def _errors(c, r, c_hat, r_hat, diag: float, weights: np.ndarray, areas=None) -> np.ndarray:
    """Per-slice weighted error of centres/radii ``c_hat``, ``r_hat`` (..., k, 2) against (k, 2).

    ``areas``: (factor (k,), factor_hat (..., k)) of the cross-sections' areas
    over RW * RH (``area_factor``) for superellipse slices; None: ellipses (pi).
    """
    psi1 = np.abs(ellipse_perimeter(r) - ellipse_perimeter(r_hat)) / diag
    psi2 = 2 * np.pi * np.linalg.norm(c - c_hat, axis=-1) / diag
    # a slice of no area (a gap, a flat face's edge) would divide by ~0: its
    # mean radius counts as at least 1e-4 of the diagonal, so the error stays
    # large but finite (it is stored as float32)
    mean_r = np.maximum(np.sqrt(np.maximum(np.prod(r, axis=-1), 0.0)), 1e-4 * diag)
    if areas is None:
        psi3 = np.pi * np.abs(np.prod(r, axis=-1) - np.prod(r_hat, axis=-1)) / (diag * mean_r)
    else:
        f, f_hat = areas
        psi3 = np.abs(f * np.prod(r, axis=-1) - f_hat * np.prod(r_hat, axis=-1)) / (diag * mean_r)
    return weights[0] * psi1 + weights[1] * psi2 + weights[2] * psi3


def area_factor(exponents: np.ndarray) -> np.ndarray:
    """Area of the superellipse |y/a|^n + |z/b|^n = 1 over a*b: pi at n = 2, 4 as n grows."""
    e = np.asarray(exponents, dtype=np.float64)
    return 4 * gamma(1 + 1 / e) ** 2 / gamma(1 + 2 / e)
