"""Stage 3, the parts descriptor: a frame, surface samples and slices per part.

Public entry point: ``describe(mesh, decomposition, options) -> PartsDescriptor``.

Per part: surface samples by area (``default_rng(seed + part)``: the same
input, the same samples) and a frame: PCA axes, sign-fixed and right-handed,
the slicing axis the one whose slices are closest to ellipses (a cup's axis
of symmetry), of the three principal axes and the axis the faces' normals
are square to (``tube_frame``: a short tube's, where PCA's axes tie and
spin); a man-made part (most of its area square to its minimum-volume
box, ``flat_frame``) takes the box's axes, which do not spin when PCA's tie.
The part's extent along the axis is cut into equal slabs. Per slice the
skeleton point and radii RW, RH are the axis-aligned ellipse fitted by
least squares to ``A y^2 + B z^2 + C y + D z = 1`` (exact for any elliptic
cross-section; the slice mean and RMS radii when the fit is wild), or the
ellipse inscribed in the slice's box where the samples stray from the fit;
empty slices are interpolated and a robust median pass along the axis puts
back in line slices that jump (a leg's stub left in a table top). Man-made
parts take box radii and per slice the superellipse exponent n that fits
the outline (``fit_exponents``): their rings are rectangles.

Measurements and rejected variants: docs/decisions/describe.md.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..options import DescribeOptions
from ..types import Decomposition, Mesh, Part, PartsDescriptor
from .frames import pca_frame, tube_frame, unit_normals
from .man_made import fit_exponents, flat_frame

RADII_RULES = ("fit", "extent", "auto")
AXIS_SCORES = ("outline", "all")
AXES = ("best", "principal", "pca")
AXIS_SECTORS = 16  # angular sectors of a slice's outline in the best-axis score


def describe(
    mesh: Mesh, decomposition: Decomposition, options: DescribeOptions = DescribeOptions()
) -> PartsDescriptor:
    """Measure every part of ``mesh`` as labelled by ``decomposition``."""
    tri = mesh.vertices[mesh.faces]  # (m, 3, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # 2 x area along the normal
    face_area = 0.5 * np.linalg.norm(cross, axis=1)
    _check_choice("describe.radii", "rule", options.radii, RADII_RULES)
    _check_choice("describe.axis_score", "score", options.axis_score, AXIS_SCORES)
    _check_choice("describe.axis", "axis", options.axis, AXES)
    labels = decomposition.face_labels
    part_area = np.bincount(labels, weights=face_area, minlength=decomposition.n_parts)
    total_area = max(part_area.sum(), 1e-300)

    n_samples = np.maximum(
        options.min_samples_per_part, np.round(options.n_samples * part_area / total_area)
    ).astype(int)
    frames, extents, samples, part_verts, man_made = [], [], [], [], []
    for p in range(decomposition.n_parts):
        faces = np.flatnonzero(labels == p)
        pts = sample_surface(tri[faces], face_area[faces], n_samples[p], options.seed + p)
        verts = mesh.vertices[np.unique(mesh.faces[faces])]
        rotation, center, flat = _frame(pts, cross[faces], face_area[faces], verts, options)
        man_made.append(flat)
        xs = (verts - center) @ rotation[:, 0]
        frames.append((rotation, center))
        extents.append((float(xs.min()), float(xs.max())))
        samples.append(pts)
        part_verts.append(verts)

    lengths = np.array([hi - lo for lo, hi in extents])
    n_slices = _slice_counts(lengths, n_samples, options)
    parts = []
    for p in range(decomposition.n_parts):
        rotation, center = frames[p]
        lo, hi = extents[p]
        local = (samples[p] - center) @ rotation  # PCA frame
        outline = (part_verts[p] - center) @ rotation  # PCA frame
        centers, radii, filled, exponents = _slices(local, outline, lo, hi, n_slices[p],
                                                    man_made[p], options)  # fmt: skip
        parts.append(
            Part(
                rotation=rotation,
                translation=center,
                x0=lo,
                dx=(hi - lo) / n_slices[p],
                centers=centers,
                radii=radii,
                filled=filled,
                area=float(part_area[p]),
                n_samples=int(n_samples[p]),
                exponents=exponents,
            )
        )
    return PartsDescriptor(
        parts=tuple(parts), bounds=mesh.bounds, seed=options.seed, samples=tuple(samples)
    )


def _check_choice(name: str, what: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise InputError(name, f"unknown {what} {value!r} (choose from {', '.join(choices)})")


def _frame(points, cross, areas, vertices, options: DescribeOptions):
    """(rotation, centre, man-made?) of one part: its box's axes if man-made, else PCA's.
    ``cross``: its faces' edge cross products, ``areas`` their areas."""
    rotation, center = pca_frame(points)
    normals, areas = unit_normals(cross, areas)
    flat = flat_frame(normals, areas, vertices, options)
    if flat is not None:
        return flat, center, True
    if options.axis in ("best", "principal"):
        tube = tube_frame(points, center, normals, areas) if options.axis == "best" else None
        rotation = best_axis(points, rotation, center, options, tube)
    return rotation, center, False


def _slices(local, outline, lo: float, hi: float, n: int, man_made: bool, options: DescribeOptions):
    """centers, radii, filled and exponents (None: ellipses) of one part's ``n`` slices."""
    if not man_made:
        outline = outline if options.radii != "fit" else None
        return (*measure_slices(local, lo, hi, n, options, outline), None)
    box = replace(options, radii="extent")
    centers, radii, filled = measure_slices(local, lo, hi, n, box, outline)
    return (
        centers,
        radii,
        filled,
        fit_exponents(np.vstack([local, outline]), lo, hi, centers, radii),
    )


def best_axis(
    points: np.ndarray,
    rotation: np.ndarray,
    center: np.ndarray,
    options: DescribeOptions,
    tube: np.ndarray | None = None,
) -> np.ndarray:
    """The PCA frame cycled so its axis 0 is the slicing axis that fits best,
    or the ``tube`` frame (``tube_frame``) where that fits best.

    Each of the three principal axes (cyclic column orders, so the frame stays
    right-handed), and the tube frame when given, slices the part into
    ``options.axis_slices`` slabs; the score (``axis_score="all"``) is every
    sample's mean distance to its slice's ellipse, approximated by
    ``|sqrt((dy/RW)^2 + (dz/RH)^2) - 1| * sqrt(RW * RH)``; ``"outline"``
    (opt-in) is the mean distance of the slices' outlines to their ellipses
    (``_outline_distance``): a d-cylinder is solid, so a hollow part's inner
    wall (a mug's, sliced along its axis) is no error
    there, while "all" lets it turn a mug into a sideways barrel. The first principal
    axis is kept unless another scores below ``options.axis_gain`` times its
    score: a squat part (a cup, a head) is sliced across its axis of symmetry
    rather than along its widest extent, where slices are not ellipses.
    """
    scores = []
    unsmoothed = replace(options, median_slices=0)  # the score: slices as they are
    frames = [rotation[:, [0, 1, 2]], rotation[:, [1, 2, 0]], rotation[:, [2, 0, 1]]]
    if tube is not None:
        frames.append(tube)
    for frame in frames:
        local = (points - center) @ frame
        lo, hi = float(local[:, 0].min()), float(local[:, 0].max())
        n = options.axis_slices
        c, r, _ = measure_slices(local, lo, hi, n, unsmoothed)
        k = np.clip(((local[:, 0] - lo) / max(hi - lo, 1e-300) * n).astype(int), 0, n - 1)
        e = (local[:, 1:] - c[k]) / r[k]
        if options.axis_score == "outline":
            dist = _outline_distance(e, k, r)
        else:
            dist = np.abs(np.sqrt((e * e).sum(axis=1)) - 1) * np.sqrt(r[k].prod(axis=1))
        scores.append(float(dist.mean()))
    best = int(np.argmin(scores))
    return frames[best] if scores[best] < options.axis_gain * scores[0] else frames[0]


def _outline_distance(e: np.ndarray, k: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Distance of each slice's outline to its ellipse, in model units: per
    slice ``k`` and each of AXIS_SECTORS angular sectors, the sample farthest
    out (``e``: offsets over the radii ``r``) against the nearest of 64
    points of the slice's ellipse (exact where the ellipse is thin, which the
    ``sqrt(RW * RH)`` scaling is not: a slab's cross-sections)."""
    rho = np.sqrt((e * e).sum(axis=1))
    sector = (np.arctan2(e[:, 1], e[:, 0]) + np.pi) * (AXIS_SECTORS / (2 * np.pi))
    cell = k * AXIS_SECTORS + np.minimum(sector.astype(int), AXIS_SECTORS - 1)
    order = np.lexsort((-rho, cell))  # each cell's farthest sample first
    first = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t)], axis=1)
    radii = r[k[first]]
    pts = e[first] * radii  # back to model units
    ellipse = ring[None, :, :] * radii[:, None, :]  # (cells, 64, 2)
    return np.sqrt(((pts[:, None, :] - ellipse) ** 2).sum(axis=2)).min(axis=1)


def sample_surface(triangles: np.ndarray, areas: np.ndarray, count: int, seed: int) -> np.ndarray:
    """(count, 3) points uniform by area on ``triangles`` (k, 3, 3)."""
    rng = np.random.default_rng(seed)
    cdf = np.cumsum(areas)
    if cdf[-1] <= 0:  # all faces degenerate: use their vertices
        return triangles.reshape(-1, 3)[rng.integers(0, triangles.size // 3, count)]
    pick = np.searchsorted(cdf, rng.random(count) * cdf[-1], side="right")
    pick = np.minimum(pick, len(cdf) - 1)
    r1 = np.sqrt(rng.random(count))[:, None]
    r2 = rng.random(count)[:, None]
    t = triangles[pick]
    return (1 - r1) * t[:, 0] + r1 * (1 - r2) * t[:, 1] + r1 * r2 * t[:, 2]


def _slice_counts(
    lengths: np.ndarray, n_samples: np.ndarray, options: DescribeOptions
) -> np.ndarray:
    share = lengths / max(lengths.sum(), 1e-300)
    counts = np.round(options.n_slices * share)
    by_samples = n_samples // max(options.min_samples_per_slice, 1)
    counts = np.minimum(counts, by_samples)
    return np.clip(counts, options.min_slices, options.max_slices).astype(int)


def measure_slices(
    local: np.ndarray,
    lo: float,
    hi: float,
    n: int,
    options: DescribeOptions = DescribeOptions(),
    outline: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Skeleton point and radii of ``n`` slices of points ``local`` (s, 3), PCA frame.

    ``outline`` (v, 3), PCA frame: more points of the part (its vertices)
    that count for the slices' extents only (``options.radii`` "extent" and
    "auto"). Returns centers (n, 2), radii (n, 2) and filled (n,) bool.
    """
    span = max(hi - lo, 1e-300)
    k = np.clip(((local[:, 0] - lo) / span * n).astype(int), 0, n - 1)
    count = np.bincount(k, minlength=n)
    yz = local[:, 1:]
    centers, radii = _fit_ellipses(yz, k, n, count, options)

    if options.radii != "fit":
        centers, radii = _extent_radii(local, k, n, centers, radii, options, outline, lo, span)

    filled = count < max(2, options.min_samples_per_slice // 2)
    if filled.all():  # hopeless part: one ellipse from all points
        c = yz.mean(axis=0)
        r = np.sqrt(2.0 * ((yz - c) ** 2).mean(axis=0))
        return np.tile(c, (n, 1)), np.tile(r, (n, 1)), filled
    if filled.any():
        idx = np.flatnonzero(~filled)
        at = np.arange(n)
        for arr in (centers, radii):
            for j in range(2):
                arr[:, j] = np.interp(at, idx, arr[idx, j])
    if options.median_slices > 1:
        centers, radii = _robust_along(centers, radii, options)
    floor = 1e-4 * span
    radii = np.maximum(radii, floor)
    return centers, radii, filled


def _fit_ellipses(yz, k, n, count, options):
    """Per slice the least-squares ellipse of points ``yz`` (s, 2) in slabs ``k`` (s,).

    Returns centres (n, 2) and radii (n, 2); a wild fit falls back to the
    slice mean and the RMS radii (see the module header).
    """
    centers = (
        np.stack([np.bincount(k, yz[:, j], n) for j in range(2)], 1) / np.maximum(count, 1)[:, None]
    )
    d = yz - centers[k]  # about the slice mean, for conditioning
    # per slice least squares of  A dy^2 + B dz^2 + C dy + D dz = 1
    feats = np.stack([d[:, 0] ** 2, d[:, 1] ** 2, d[:, 0], d[:, 1]], 1)
    gram = np.empty((n, 4, 4))
    for i in range(4):
        for j in range(i, 4):
            gram[:, i, j] = gram[:, j, i] = np.bincount(k, feats[:, i] * feats[:, j], n)
    rhs = np.stack([np.bincount(k, feats[:, i], n) for i in range(4)], 1)
    scale = np.maximum(np.abs(gram).max(axis=(1, 2)), 1e-300)
    ok = (count >= max(options.min_samples_per_slice, 5)) & (
        np.abs(np.linalg.det(gram / scale[:, None, None])) > 1e-14
    )
    sol = np.zeros((n, 4))
    if ok.any():
        sol[ok] = np.linalg.solve(gram[ok], rhs[ok][..., None])[..., 0]
    a_, b_, c_, d_ = sol.T
    good = ok & (a_ > 0) & (b_ > 0)
    a_s, b_s = np.where(good, a_, 1.0), np.where(good, b_, 1.0)
    off = np.stack([-c_ / (2 * a_s), -d_ / (2 * b_s)], 1)  # centre offset from the mean
    rhs_c = 1 + a_s * off[:, 0] ** 2 + b_s * off[:, 1] ** 2
    fit = np.sqrt(np.stack([rhs_c / a_s, rhs_c / b_s], 1))
    rms = np.sqrt(
        2.0
        * np.stack([np.bincount(k, d[:, j] ** 2, n) for j in range(2)], 1)
        / np.maximum(count, 1)[:, None]
    )
    # a wild fit (a partial arc, a cross-section far from an ellipse) falls
    # back to the slice mean and the RMS radii, exact for a circle
    wild = ~good | (fit > 3 * rms + 1e-12).any(axis=1) | (np.abs(off) > rms).any(axis=1)
    radii = np.where(wild[:, None], rms, fit)
    centers = centers + np.where(wild[:, None], 0.0, off)
    if options.clamp_radii:
        # no radius past the slice's farthest sample from the centre: a flat
        # cross-section (a table top) otherwise fits ellipses far too wide
        reach = np.zeros((n, 2))
        np.maximum.at(reach, k, np.abs(yz - centers[k]))
        radii = np.where(count[:, None] > 0, np.minimum(radii, np.maximum(reach, 1e-300)), radii)
    return centers, radii


def _robust_along(centers, radii, options):
    """Slices that jump away from their neighbours along the axis, back in line.

    Per slice the median of the centres and of the radii of the
    ``options.median_slices`` slices around it (the window shrinks towards
    the part's ends so it stays centred: the end slices keep theirs). With
    ``options.median_tol`` > 0 only the slices where an edge of the
    ellipse's box (centre -/+ radius, along y or z) is off the median's by
    more than ``median_tol`` x the median's radius along that axis take the
    median; 0: every slice does. A run of up to ``median_slices // 2``
    perturbed slices (a leg's stub under a table top) is replaced by its
    neighbours'; a monotone run of slices (a cone, a taper) is its own median.
    """
    n = len(radii)
    half = options.median_slices // 2
    vals = np.concatenate([centers, radii], axis=1)
    med = vals.copy()
    for i in range(n):
        h = min(half, i, n - 1 - i)
        if h > 0:
            med[i] = np.median(vals[i - h : i + h + 1], axis=0)
    if options.median_tol > 0:
        box = np.concatenate([vals[:, :2] - vals[:, 2:], vals[:, :2] + vals[:, 2:]], 1)
        mbox = np.concatenate([med[:, :2] - med[:, 2:], med[:, :2] + med[:, 2:]], 1)
        # per axis: a table top's thickness is its own scale, not its width
        out = (np.abs(box - mbox) > options.median_tol * np.tile(med[:, 2:], 2)).any(axis=1)
        med = np.where(out[:, None], med, vals)
    return med[:, :2].copy(), med[:, 2:].copy()


def _extent_radii(local, k, n, centers, radii, options, outline, lo, span):
    """Slices' centres and radii from their extents along y and z (see header).

    ``"extent"``: every slice is the ellipse inscribed in its bounding box
    (samples and ``outline`` points in the slab). ``"auto"``: only the slices
    whose samples stray from their fitted ellipse by more than
    ``options.radii_tol`` (mean |d/r - 1|), where the fit is no ellipse.
    """
    yz = local[:, 1:]
    pts, kk = yz, k
    if outline is not None and len(outline):
        at = (outline[:, 0] - lo) / span * n
        ko = np.clip(np.floor(at).astype(int), 0, n - 1)  # the tips' vertices: the end slabs
        # a vertex on a boundary between two slabs belongs to both
        on = (np.abs(at - np.round(at)) < 1e-9) & (np.round(at) > 0) & (np.round(at) < n)
        pts = np.vstack([yz, outline[:, 1:], outline[on, 1:]])
        kk = np.concatenate([k, ko, np.round(at[on]).astype(int) - 1])
    hi_ = np.full((n, 2), -np.inf)
    lo_ = np.full((n, 2), np.inf)
    np.maximum.at(hi_, kk, pts)
    np.minimum.at(lo_, kk, pts)
    have = np.isfinite(hi_).all(axis=1) & (np.bincount(k, minlength=n) >= 2)
    hi_[~have], lo_[~have] = 0.0, 0.0  # empty slabs: keep the fit (and no inf - inf)
    box_c = np.where(have[:, None], (hi_ + lo_) / 2, centers)
    box_r = np.where(have[:, None], (hi_ - lo_) / 2, radii)
    if options.radii == "extent":
        use = have
    else:
        e = (yz - centers[k]) / np.maximum(radii[k], 1e-300)
        stray = np.abs(np.sqrt((e * e).sum(axis=1)) - 1)
        resid = np.bincount(k, stray, n) / np.maximum(np.bincount(k, minlength=n), 1)
        use = have & (resid > options.radii_tol)
    return np.where(use[:, None], box_c, centers), np.where(use[:, None], box_r, radii)
