"""Stage 3, the parts descriptor: PCA frame, surface samples and slices per part.

Public entry point: ``describe(mesh, decomposition, options) -> PartsDescriptor``.

Per part (the paper's "parts descriptor"):
1. Uniform surface samples: triangles drawn by area, points by the square-root
   barycentric trick, from ``numpy.random.default_rng(seed + part)``, so the
   same input always gives the same samples.
2. PCA frame from the samples' covariance. Axes are ordered by decreasing
   variance; each axis' sign is fixed so the samples' third moment along it is
   positive (ties: largest component positive); axis 2 = axis 0 x axis 1 so
   the frame is right-handed. Deterministic and independent of face order.
3. Slices: the part's extent along axis 0 (from its vertices, so the tips are
   not cut short) is cut into equal slabs. The model's slice budget is spread
   over parts by length, clamped to [min_slices, max_slices], and limited so
   that a slice gets ~``min_samples_per_slice`` samples on average.
4. Per slice the skeleton point and the two body measurements RW, RH are the
   centre and semi-axes of the axis-aligned ellipse fitted by linear least
   squares to ``A y^2 + B z^2 + C y + D z = 1``. This is exact for samples on
   any elliptic cross-section, however they are spread on it; the samples'
   mean as the skeleton point was rejected as noisy (up to 0.13 r off the
   axis of a cylinder with ~200 samples a slice; the fit: 0.016 r, and radii
   within 0.1%). Rejected too:
   the literal "average distance" from the skeleton point, which gives 2/pi
   of the radius for a circle; the RMS distance sqrt(2 mean dy^2), exact for
   a circle but a few percent off on a 2:1 ellipse sampled uniformly by area
   (tests/test_describe.py). When the fit is ill-posed or wild (too few
   samples, A or B <= 0, a centre outside the samples, radii > 3x the RMS
   ones) the slice mean and the RMS radii are used instead.
   With ``clamp_radii`` no radius reaches past the slice's farthest sample
   from its centre (flat cross-sections fitted spikes up to 2.4x too wide).
   Slicing axis (``axis="best"``, ``best_axis``): the principal axis whose
   slices are closest to ellipses, the first one unless another is clearly
   better (a cup's body: its axis of symmetry, not its widest extent).
   ``axis="pca"`` always slices along the first principal axis (the paper).
   Slice radii (``radii="auto"``, the default; ``"fit"`` in the paper
   preset): where a slice's samples stray from its fitted ellipse (mean
   |d/r - 1| > ``radii_tol`` = 0.05) the cross-section is no ellipse (a
   cup cut across its axis is a U: two walls and a bottom), and the slice
   takes the ellipse inscribed in its bounding box instead, from its samples
   and the part's vertices in the slab (samples miss the extremes). The
   best-axis score uses the same radii. ``"extent"``: every slice so.
5. Slices with too few samples are filled by linear interpolation from their
   neighbours and flagged in ``filled``.
6. Robust pass along the axis (``median_slices`` = 17, ``median_tol`` = 0.5;
   off in the paper preset): a slice where an edge of its ellipse's box
   (centre -/+ radius, along y or z) is more than 0.5 x the radius along
   that axis off the median of the 17 slices around it takes that median
   (centres and radii). A leg's stub the decomposition left in a table top
   (141, 142) makes a run of 5-10 slices thick and shifted towards the leg,
   and more cylinders followed them into a wavy blob between the legs; a
   run of up to 8 such slices now takes its neighbours' slab. A monotone
   run (a cone, a taper) is its own median; the window shrinks to stay
   centred at the part's ends. The best-axis score uses the slices without
   this pass.

Measured (silhouette IoU, mean over the 38 Princeton models, LOD 7 / 20 / 50;
bench/_quality_ab.py, A and B in one run; "ceiling" = every slice a ring):

  =========================================== ===== ===== ===== =======
  slice radii                                  7     20    50    ceiling
  =========================================== ===== ===== ===== =======
  fit (before)                                 0.778 0.888 0.908 0.906
  extent from samples, best axis on fit        0.776 0.890 0.913 0.919
  extent, samples + vertices, axis on fit      0.788 0.894 0.913 0.917
  extent, samples + vertices, axis on extent   0.791 0.897 0.917 0.921
  auto (tol 0.05), axis on auto               0.792 0.898 0.918 0.922
  auto, tol 0.03 / 0.07 (with keep, gain)      0.795 / 0.806 at 7, within 0.002 at 20, 50
  =========================================== ===== ===== ===== =======

Tolerance, again after decompose's tube merging (55b8755; with keep,
gain; cached decompositions), LOD 7 / 20 / 50 and worst human segment:

  =========================================== ====== ====== ====== =============
  radii_tol                                    7      20     50     worst 20 / 50
  =========================================== ====== ====== ====== =============
  fit (no extents)                             0.8094 0.8976 0.9137
  0.04                                         0.8233 0.9024 0.9204
  0.05 (kept)                                  0.8231 0.9027 0.9206 0.0089 0.0077
  0.07                                         0.8221 0.9037 0.9218
  0.085                                        0.8222 0.9037 0.9220
  0.1                                          0.8219 0.9044 0.9223 0.0084 0.0071
  0.15                                         0.8176 0.9009 0.9190
  0.2                                          0.8167 0.8993 0.9163
  support-function fit (8 directions)          0.776 0.892 0.916 0.921
  =========================================== ===== ===== ===== =======

The fitted radii had made more cylinders worse on squat parts (cup 21: LOD 7
0.826, LOD 50 0.787; with auto 0.94 / 0.95): the "ceiling" of the fit was
below its own LOD 50. The support-function fit (ellipse whose widths match
the slice's widths in 8 directions) is ruined by thin flat slices (tables
141/142: 0.909 -> 0.847). Twice the samples (12000) or other slice counts
(200, 480): within 0.002, or worse at LOD 50 (200: 0.915). Boxy parts (321,
322: 0.84) stay the worst: an ellipse misses a box's corners either way.
At 0.05 the worst human segment's distance at LOD 20 / 50 grows (0.0081 ->
0.0089 / 0.0070 -> 0.0077 in bench/_quality_ab.py: extents inscribe boxes,
362's square plinth); 0.1 leaves boxes to the fit and keeps it (0.0081 ->
0.0084, 0.0070 -> 0.0071) for +0.002 IoU at LOD 20 / 50, but loses 0.001 at
LOD 7 and the worst-part win over one cylinder per part there (84% -> 79% of
the models), and its quadruped LOD 50 golden fails test_egl_render_passes by
one 3x3 block on a 3 px sliver of body between two legs (EGL's MSAA against
OSMesa's supersampling moves both edges of the sliver): 0.05 stays. Rounder end slices (the tip's radius extrapolated
from the next two slices, or at most the next slice's): 0.806 / 0.900 /
0.920 and 0.808 / 0.899 / 0.919 against 0.808 / 0.899 / 0.919: no change.
Rejected too, with keep="silhouette" and split="gain" (0.808 / 0.899 /
0.920): growing a strayed slice's ellipse to its points' convex-hull area
(a box's corners back): 0.805 / 0.896 / 0.915; all radii x0.95 or x1.05
(is there a bias?): 0.798 / 0.892 / 0.911 and 0.800 / 0.882 / 0.897, no.
Per slice, the fit or the box, whichever reaches nearer the points' reach in
8 directions (after 55b8755, against 0.8231 / 0.9027 / 0.9206): 0.8234 /
0.9030 / 0.9207, no gain for 8 projections a slice.
Known: a table top (141) whose part holds the legs' tops has slices made
wide and thick by the stubs; more cylinders follow them (LOD 7 0.939, LOD 50
0.909) - a decomposition matter as much as a slicing one (142: three whole
legs of its eight stay in the top, humans give each leg 1.3-1.7% of the
area; our five leg parts hold 0.8-1.5%).

The robust pass (step 6), bench/_quality_ab.py over the 38 models against
the defaults before it (A: 0.8231 / 0.9027 / 0.9206, worst human segment
0.03649 / 0.00894 / 0.00770 at LOD 7 / 20 / 50); W = median_slices, tol =
median_tol, "max" = tolerance x the median's larger radius for both axes
(a thin top's stub must then jump by a share of the top's width):

  ============================ ====== ====== ====== ========================
  W, tol                       7      20     50     worst 7 / 20 / 50
  ============================ ====== ====== ====== ========================
  9, 0 (plain running median)  0.824  0.906  0.924  0.0363 / 0.0088 / 0.0078
  15, 0                        0.822  0.908  0.925  0.0346 / 0.0086 / 0.0078
  21, 0                        0.823  0.907  0.922  0.0347 / 0.0087 / 0.0081
  15, 0.15 max                 0.8248 0.9078 0.9250 0.03579 0.00872 0.00769
  15, 0.2 max                  0.8246 0.9075 0.9249 0.03579 0.00872 0.00771
  21, 0.15 max                 0.8243 0.9070 0.9226 0.03577 0.00870 0.00787
  15, 0.2 per axis             0.8225 0.9084 0.9260 0.03438 0.00867 0.00767
  21, 0.2 per axis             0.8224 0.9081 0.9240 0.03475 0.00863 0.00782
  13, 0.5 per axis             0.8245 0.9075 0.9252 0.03622 0.00875 0.00766
  15, 0.5 per axis             0.8247 0.9076 0.9253 0.03571 0.00873 0.00767
  17, 0.4 per axis             0.8246 0.9080 0.9257 0.03569 0.00873 0.00771
  17, 0.5 per axis (default)   0.8247 0.9079 0.9255 0.03569 0.00874 0.00770
  17, 0.7 per axis             0.8248 0.9081 0.9252 0.03569 0.00875 0.00769
  19, 0.5 per axis             0.8248 0.9078 0.9253 0.03571 0.00873 0.00772
  21, 0.5 / 0.7 / 1.0 per axis 0.8247 0.9079-0.9080 0.9248-0.9251 0.0357 / 0.0087-0.0088 / 0.00769-0.00775
  25, 0.5 per axis             0.8245 0.9076 0.9245 0.03576 0.00867 0.00776
  ============================ ====== ====== ====== ========================

With the default, LOD 7 / 20 / 50: table 142 0.837 / 0.835 / 0.846 ->
0.877 / 0.920 / 0.926 (a flat elliptic top on five legs; the three legs
left in the top are gone, they were a blob), table 141 0.939 / 0.916 /
0.909 -> 0.943 / 0.948 / 0.947, chair 101 0.814 / 0.867 / 0.875 -> 0.827 /
0.916 / 0.925; the largest loss is 0.005 (glasses 41, LOD 50; 0.002 at
LOD 7 and 20), the model wins 45% / 58% / 71% of the time; split-file bytes
14.4 -> 14.4 KB at LOD 50 (8.7 -> 8.6 at 20). A plain running median (tol
0) smooths real bends and loses worst-part distance at LOD 50; a small
per-axis tolerance (0.2) does the same at LOD 7 (chair 101: 0.814 ->
0.731); a wide window (21+) with a tight tolerance flattens an octopus'
tentacle roots (122: LOD 50 0.925 -> 0.901).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..options import DescribeOptions
from ..types import Decomposition, Mesh, Part, PartsDescriptor

RADII_RULES = ("fit", "extent", "auto")


def describe(
    mesh: Mesh, decomposition: Decomposition, options: DescribeOptions = DescribeOptions()
) -> PartsDescriptor:
    """Measure every part of ``mesh`` as labelled by ``decomposition``."""
    tri = mesh.vertices[mesh.faces]  # (m, 3, 3)
    face_area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if options.radii not in RADII_RULES:
        raise InputError(
            "describe.radii",
            f"unknown rule {options.radii!r} (choose from {', '.join(RADII_RULES)})",
        )
    labels = decomposition.face_labels
    part_area = np.bincount(labels, weights=face_area, minlength=decomposition.n_parts)
    total_area = max(part_area.sum(), 1e-300)

    n_samples = np.maximum(
        options.min_samples_per_part, np.round(options.n_samples * part_area / total_area)
    ).astype(int)
    frames, extents, samples, part_verts = [], [], [], []
    for p in range(decomposition.n_parts):
        faces = np.flatnonzero(labels == p)
        pts = sample_surface(tri[faces], face_area[faces], n_samples[p], options.seed + p)
        rotation, center = pca_frame(pts)
        if options.axis == "best":
            rotation = best_axis(pts, rotation, center, options)
        verts = mesh.vertices[np.unique(mesh.faces[faces])]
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
        outline = (part_verts[p] - center) @ rotation if options.radii != "fit" else None
        centers, radii, filled = measure_slices(local, lo, hi, n_slices[p], options, outline)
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
            )
        )
    return PartsDescriptor(
        parts=tuple(parts), bounds=mesh.bounds, seed=options.seed, samples=tuple(samples)
    )


def best_axis(
    points: np.ndarray, rotation: np.ndarray, center: np.ndarray, options: DescribeOptions
) -> np.ndarray:
    """The PCA frame cycled so its axis 0 is the slicing axis that fits best.

    Each of the three principal axes (cyclic column orders, so the frame stays
    right-handed) slices the part into ``options.axis_slices`` slabs; the score
    is the samples' mean distance to their slice's ellipse, approximated by
    ``|sqrt((dy/RW)^2 + (dz/RH)^2) - 1| * sqrt(RW * RH)``. The first principal
    axis is kept unless another scores below ``options.axis_gain`` times its
    score: a squat part (a cup, a head) is sliced across its axis of symmetry
    rather than along its widest extent, where slices are not ellipses.
    """
    scores = []
    unsmoothed = replace(options, median_slices=0)  # the score: slices as they are
    frames = [rotation[:, [0, 1, 2]], rotation[:, [1, 2, 0]], rotation[:, [2, 0, 1]]]
    for frame in frames:
        local = (points - center) @ frame
        lo, hi = float(local[:, 0].min()), float(local[:, 0].max())
        n = options.axis_slices
        c, r, _ = measure_slices(local, lo, hi, n, unsmoothed)
        k = np.clip(((local[:, 0] - lo) / max(hi - lo, 1e-300) * n).astype(int), 0, n - 1)
        e = (local[:, 1:] - c[k]) / r[k]
        dist = np.abs(np.sqrt((e * e).sum(axis=1)) - 1) * np.sqrt(r[k].prod(axis=1))
        scores.append(float(dist.mean()))
    best = int(np.argmin(scores))
    return frames[best] if scores[best] < options.axis_gain * scores[0] else frames[0]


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


def pca_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal axes of ``points`` (s, 3): (rotation (3, 3) columns = axes, centre (3,))."""
    center = points.mean(axis=0)
    d = points - center
    values, vectors = np.linalg.eigh(d.T @ d / max(len(d), 1))
    axes = vectors[:, np.argsort(values)[::-1]]
    for i in range(2):
        a = axes[:, i]
        skew = np.mean((d @ a) ** 3)
        scale = np.mean(np.abs(d @ a)) ** 3 + 1e-300
        if abs(skew) > 1e-6 * scale:
            sign = np.sign(skew)
        else:
            sign = np.sign(a[np.argmax(np.abs(a))])
        axes[:, i] = a * sign
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    return axes, center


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
