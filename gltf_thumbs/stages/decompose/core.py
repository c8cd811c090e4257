"""Decomposition: a mesh into a main body and protruding parts (issue 3).

Public entry point: ``decompose(mesh, options) -> Decomposition``; every knob
is in ``DecomposeOptions`` (options.py). Deterministic: no random numbers.

Method ("concave-merge"), in the order the steps run:

1. ``prepare`` (_decompose_geometry.py): merge coincident vertices, drop
   degenerate faces (they get their nearest face's label at the end), dual
   edges, connected pieces, winding made consistent per piece (only when
   it is not), normals turned outward per closed piece.
   Low-poly models (faces with an edge longer than 1.5 patch spacings hold
   30% of the area or more: the bearings, generated unions of 32-sided
   cylinders, no other PSB model; the cups 22 / 21 hold 23% / 5%) get
   their long edges split at midpoints first (``refine``, red-green, so the
   mesh stays conforming), up to 60k faces; each input face then takes the
   part whose sub-faces span most of its length (``span_vote``). By area,
   a sliver from a foot up to the hip (most of its area at the hip) went to
   the body, which drew a flap down to the foot; by count of sub-faces
   (about area again, where the sliver is wider than a sub-face) 3 such
   faces stayed: a white strip between the figure's legs in golden/; by
   span none (13 of the quadruped's 2978 faces move, 0.6% of its area).
   Without the refinement a face spanning a whole leg
   joins patches across the junction: the generated quadruped's body took
   three of its four legs (tests/test_decompose.py, golden/ images).
2. ``patches``: ~700 geodesic Voronoi patches (one multi-source Dijkstra on
   the dual graph from one seed face per voxel, at least one per piece).
   Every later step works on patches, so its cost barely grows with faces.
   Then, opt-in (``split_tau=0.08``; off by default, see "Patches split
   along concave creases" below), ``split_creases``: a patch that straddles
   a concave crease is split along it: cut its dual edges bending more than 0.08 (1 - cos of
   the face normals, concave only; 23 deg), and every piece left of at
   least 0.2 x the mean patch area whose mean normal turns more than 0.4
   (53 deg) from the patch's largest piece becomes a patch (0-54 more
   patches, 21 of the 38 PSB models touched; the table 142: 740 -> 750,
   at its legs). Without it a patch across
   the joint of a leg and a table top has a normal half way between, so
   the boundaries on both sides of it look flat, one of them is cheap to
   cross, and the small-region discount does the rest: the first pass
   joined 3 of 142's 8 legs (and half a fourth) to the top. The bend test
   keeps most of a detailed surface's small creases from cutting patches
   (the bust 302: 129 pieces without it, 54 with it).
3. Thickness per patch: shrinking-ball medial radius (Ma et al. 2012, a
   stand-in for the shape diameter function without ray casting), then a
   2-step max filter (the medial radius drops to 0 at convex edges where the
   SDF does not: box faces split into rim and centre without it) and a
   2-step average of log thickness.
4. First pass (_decompose_merge.py ``merge_patches``): greedy merging of
   patches across the cheapest boundary, cost = mean concavity along it
   (concave bends only, patch normals) + 0.05 |log thickness ratio|, cheaper
   for regions under 2% of the area, with a Felzenszwalb-Huttenlocher test
   (a boundary survives when it costs clearly more than the merges inside
   both regions). Over-segments on purpose.
5. Second pass (``merge_parts``): merge whole regions while
   0.016 + 1.726 log(neck) - 8.976 concavity - 2.561 share > 0, where
   neck = boundary length / sqrt(area of the smaller region) (a limb's
   boundary is one short loop; a split flat face has a long one) and share
   = the part of the smaller region's perimeter on that boundary. Fitted by
   weighted logistic regression on 491 region pairs of the first pass (then
   at 1500 patches, adaptive 0.003)
   against the majority of the PSB human segmentations (neck alone: 77%).
6. Third pass (``merge_tubes``, issue 6): two regions, neither the main
   body, are one limb cut across when their boundary has no concave crease
   (mean concavity < 0.02) and the thickness goes on through it (ratio of
   the patches' thickness on either side under 4). The second pass keeps
   such pairs apart: a cut across a tube is a short loop (small neck) with
   share 1, like a limb's attachment; what tells them apart is the crease,
   and the body on one side. Octopus tentacles came in two or three runs
   (20 parts; now 10, humans 9), the plier's and fish's in two.
7. Bent parts (_decompose_bend.py): an elongated tube-like part whose
   geodesic skeleton strays more than 0.3 x its chord from straight is cut
   there (Douglas-Peucker), so a U that folds back or a sharp elbow becomes
   straight runs. The main body is left whole unless it is alone.
8. Clean-up on patches: split regions into connected components, merge parts
   under ``min_part_area`` (0.75% of the area; issue 3 had 1%, which merged
   the table 142's legs of 0.7-0.9% into its top) into the neighbour they
   share the longest boundary with (small separate pieces: into the
   nearest part in space, in one batch), cap at ``max_parts``; part 0 =
   largest area x thickness, then by area.

Measured with bench/bench_decompose.py (``make bench-decompose``) on the 38
PSB models of the corpus: mean Rand Index error against every human
segmentation (humans against the other humans 0.092, one part 0.665);
"folds" = the first / the second model of each category, to see overfitting.

  candidate                                             RI error  worst category
  thin-split: regions thinner than 0.5x the piece's
    body are parts (commit 7e432a6)                      0.326    plier 0.62
  concavity + thickness greedy merge, global stop        0.206    plier 0.75
  + FH adaptive stop, convex-edge max filter             0.200    table 0.43
  + second pass on whole regions (neck, conc, share)     0.131    fourleg 0.27
  + thickness and size terms in the second pass,
    coordinate descent on one fold: no gain on the
    other (0.118 -> 0.118, 0.131 -> 0.133); not used
  + the thickness jump across the boundary (patch to
    patch), same test: 0.120 -> 0.122 held out; not used
  first-pass sweep (patches 600-1500, adaptive
    0.0005-0.0025, w_thick 0.02-0.15), chosen
    700 / 0.0007 / 0.05 (folds 0.121 / 0.120)            0.121    fourleg 0.241
  bent-part split off / 0.2 / 0.3 (default) / 0.4        0.1203 / 0.1212 / 0.1209 / 0.1210

Issue 6, the joint objective: RI error and the thumbnails' silhouette IoU at
LODs 7 / 20 / 50 (mean over the 38 PSB models), every row from
``bench_decompose.py --joint NAME:KEY=VALUE,...`` (each run compares its
variants with its own base, same code; rows from separate runs agree on the
base to 0.001).

  candidate                                RI     worst cat.     IoU 7 / 20 / 50
  issue 3 defaults (base)                  0.121  fourleg 0.241  0.778 / 0.888 / 0.908
  previous defaults: 1500 patches,
    12 ball steps, w_thick 0.1, adaptive
    0.0015 (measured last session)         0.131  fourleg 0.269  0.796 / 0.900 / 0.918
  third pass, conc < 0.02, thick < 2,
    normal bend (1 - cos) < 0.1            0.122  fourleg 0.241  0.777 / 0.888 / 0.908
  ... bend bound off                       0.121  fourleg 0.241  0.789 / 0.890 / 0.908
  ... conc < 0.02, thick < 3 (default)     0.120  fourleg 0.241  0.794 / 0.891 / 0.909
  ... conc < 0.02, thick < 4               0.120  fourleg 0.241  0.796 / 0.891 / 0.909
  ... conc < 0.01, thick < 3               0.120  fourleg 0.241  0.793 / 0.891 / 0.909
  ... conc < 0.03, thick < 3               0.122  fourleg 0.241  0.793 / 0.890 / 0.907
  default third pass + min_part_area 0.015 0.125  fourleg 0.243  0.801 / 0.891 / 0.906
  ... min_part_area 0.02                   0.128  fourleg 0.256  0.802 / 0.890 / 0.905
  ... 1000 patches                         0.123  fourleg 0.359  0.794 / 0.891 / 0.910
  ... adaptive 0.001                       0.124  fourleg 0.263  0.798 / 0.892 / 0.911
  ... tube_thick 4                         0.119  fourleg 0.241  0.797 / 0.891 / 0.908
  ... min_part_area 0.012                  0.121  fourleg 0.241  0.798 / 0.891 / 0.906
  ... second pass b0 + 0.25 (merges more)  0.123  fourleg 0.257  0.801 / 0.892 / 0.908
  ... second pass b0 - 0.25                0.129  cup 0.282      0.793 / 0.892 / 0.912
  ... adaptive 0.0009                      0.124  fourleg 0.308  0.797 / 0.892 / 0.909
  (that run's base, with the refinement: 0.119  fourleg 0.241  0.794 / 0.891 / 0.908)

From here the describe / approximate changes of 277ee49 (extent radii,
parts kept by silhouette, look-ahead cuts) are in: the same decomposition
scores higher IoU, so only rows of one run compare.

  tube_thick 4 (base)                      0.119  fourleg 0.241  0.822 / 0.902 / 0.919
  ... second pass b0 + 0.10 / + 0.15       0.121 / 0.122 (fourleg 0.257)  0.825-0.826 / 0.902 / 0.919
  ... min_part_area 0.005                  0.117  fourleg 0.240  0.819 / 0.900 / 0.919
  ... min_part_area 0.0075                 0.118  fourleg 0.240  0.823 / 0.903 / 0.921
  issue-6 pass, thick 3, area 0.01 (base)  0.119  fourleg 0.241  0.819 / 0.902 / 0.920
  ... thick 4, min_part_area 0.0075
      (default)                            0.118  fourleg 0.240  0.823 / 0.903 / 0.921
  ... thick 4, min_part_area 0.006         0.118  fourleg 0.240  0.821 / 0.902 / 0.921
  ... thick 4, area 0.0075, b0 + 0.10      0.120  fourleg 0.240  0.819 / 0.902 / 0.920
  default + the third pass with the body
    too, thickness ratio under 1.3 / 1.6
    / 2 (the horse 382's torso is cut in
    two; a fish's, a bird's body joined
    its tail: rejected)                    0.131 / 0.137 / 0.138 (hand 0.28-0.29)  0.817-0.820 / 0.900-0.903 / 0.918-0.921
  default + the third pass also before
    the second (rejected)                  0.132  fish 0.276     0.822 / 0.904 / 0.923
  issue 3's decomposition (no third pass,
    no refinement, area 0.01), same run    0.121  fourleg 0.241  0.808 / 0.899 / 0.919
  ... now (defaults)                       0.118  fourleg 0.240  0.823 / 0.903 / 0.921

Patches split along concave creases (step 2, issue "legs in the table
top"), one ``--joint`` run each block (A = the defaults of the time):

  candidate                                RI     worst cat.     IoU 7 / 20 / 50
  no split (base, previous defaults)       0.118  fourleg 0.240  0.825 / 0.908 / 0.925
  split 0.08, bend 0.4 (the opt-in values) 0.113  hand 0.238     0.826 / 0.910 / 0.928
    (fourleg 0.236, table 0.173 -> 0.131; 142: 0.257 -> 0.178, 8
    legs as parts, one of them half; _quality_ab worst part 0.0357 /
    0.0087 / 0.0077 -> 0.0365 / 0.0082 / 0.0073; time median +11%)
  split 0.06 / 0.07, bend 0.4              0.113 / 0.114 (fourleg 0.236-0.237)  0.822-0.823 / 0.910 / 0.928
  split 0.07, bend 0.2 / 0.3               0.112 / 0.118 (fourleg 0.244 / 0.247)  0.827 / 0.911 / 0.930, 0.826 / 0.910 / 0.928
  split 0.1, bend 0.2                      0.116  bust 0.285     0.826 / 0.911 / 0.930
  split 0.07 / 0.1, no bend test           0.112 / 0.116 (fourleg 0.270 / 0.275)  0.818-0.821 / 0.908-0.910 / 0.928-0.929
  split 0.08, no bend test (final run)     0.116  fourleg 0.290  0.820 / 0.909 / 0.928

The patch layout alone moves single models by 0.1-0.2 (see Sensitivity),
so every candidate was also scored at 600 / 650 / 700 / 750 / 800 patches
(RI only, mean of the five): no split 0.1197 (fourleg 0.269, table 0.152,
142 0.211); the default 0.1184 (fourleg 0.279, table 0.139, 142 0.186).
The tables, bearings, armadillos gain at every layout; the fourleg mean
over layouts loses 0.01 (the horse 382 +0.02: its joints are not creases
at face scale, humans' leg boundaries on 381/382 bend 5 deg at the
median, as inside), so the 700-patch fourleg gain is luck of the layout.
Not the default (lead, after looking at the golden images it regenerates):
the bundled figure loses a 0.8% part and its left leg takes a strip of the
torso's side up to the arm (visible at LOD 50 in two of the four views),
the generated quadruped's legs swap colours, and the fourleg mean over
layouts is worse; the gain elsewhere is +0.001 / 0.002 / 0.003 IoU. Turn
it on with ``decompose.split_tau=0.08`` (bench/_quality_ab.py,
bench_decompose.py --joint) when a change of the first pass or the patch
layout keeps the figure's legs out of its torso.
Rejected (RI at 700 patches, then the five-layout mean; base 0.118 / 0.1197):
  Dijkstra of the patches slowed across concave face edges, weight x (1 +
    c (1 - cos)), c 1 / 2 / 3 / 4 / 5 / 10 / 30: 0.113 / 0.116 / 0.114 /
    0.113 / 0.133 / 0.141 / 0.142 (c 3: five-layout 0.1198, fourleg 0.291);
    with a threshold 0.03-0.2: 0.123-0.128 at 5 layouts; additive, c patch
    spacings per radian, c 0.5 / 1 / 2 / 4: 0.124 / 0.113 / 0.124 / 0.138
    (c 1: 0.1249 at 5 layouts, chair 0.115); on normals smoothed over 3 / 8
    rings of faces: 0.120-0.142. Every patch moves, so every model moves.
  first-pass concavity blended with the face-level concavity along the
    boundary, 0.1 / 0.2 / 0.3 / 0.6: 5-layout 0.1210 / 0.1187 / 0.1233, at
    700 0.1185 (0.3), 0.147 (0.6); with the crease Dijkstra: 0.118-0.130.
  first-pass cost (1 - l) mean + l max concavity over the boundary's patch
    pairs, l 0.1 / 0.3 / 0.6 / 1: 0.1235 (5 layouts) / 0.136 / 0.127 / 0.142.
  no small-region discount where the boundary's mean concavity is over
    0.1 / 0.2 / 0.3: 0.120 (fourleg 0.283) / 0.118 / 0.118: 142 unchanged
    (its joints' patch-level concavity is low because the patches straddle).
  crease split (0.07, bend 0.4) with pieces of 0.1 / 0.3 x the mean
    patch: 0.119 / 0.118 at 700 (fourleg 0.263 / 0.277).

Sensitivity: at w_thick 0.05 the neighbouring settings score 0.116-0.125
(700, 1000, 1500 patches: 0.121, 0.124, 0.116); the patch layout moves the
mean by about 0.01 (one merge decision can flip a model's error by 0.2):
seeding each voxel with the face nearest its centre (independent of the
face order) instead of its first face gives 0.132 / 0.132 / 0.137 / 0.120
at 600 / 700 / 800 / 1000 patches. Expect 0.12-0.14 on unseen models. Time: median
0.08 s, at most 0.12 s per 10-30k-face model (CPU, one core, loaded host).

Bent parts, measured with the whole pipeline (``bench_decompose.py --thumbs
0.2,0.3``, 20 models with limbs, tentacles, handles, wings; mean over the
LODs 7/20/50): silhouette IoU 0.852 / 0.851 / 0.852 and Chamfer 0.0097 /
0.0098 / 0.0098 diagonals with the split off / at 0.2 / at 0.3. The describe
stage's slice centres already follow a gently curved part (a cup's C handle
comes out curved), so cutting every bend buys nothing; 0.3 only cuts the
strong bends (a U that folds back, where slices would cross both arms; see
tests/test_decompose.py) and costs 0.0006 of RI error.

Rejected: SDF by ray casting (trimesh without embree: ~0.5 s for 1500 rays);
face-level region merging (30k nodes in Python: seconds); np.unique over rows
(5x slower than one int64 key); dense KD-tree for the shrinking balls (far
queries 10x slower than a tree over the patch seeds).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .bend import split_bent
from .patches import (
    Geo,
    dilate,
    longest_edge,
    medial_radius,
    patch_graph,
    patches,
    prepare,
    refine,
    smooth,
    span_vote,
    split_creases,
)
from .merge import merge_parts, merge_patches, merge_tubes
from ...options import DecomposeOptions
from ...types import Decomposition, Mesh

METHODS = ("concave-merge",)


def decompose(mesh: Mesh, options: DecomposeOptions = DecomposeOptions()) -> Decomposition:
    """Split ``mesh`` into a main body (part 0) and protruding parts.

    mesh    : vertices (n, 3) float64, faces (m, 3) int64
    returns : Decomposition with face_labels (m,) int32 over the input faces
              (input order), part 0 the main body, parts 1.. by decreasing
              area, every label 0..n_parts-1 present.
    Raises InputError (one-line reason) for a mesh that cannot be
    decomposed: no faces, only degenerate faces, non-finite coordinates,
    indices out of range, zero extent.
    """
    t0 = time.perf_counter()
    o = options
    if o.method not in METHODS and o.method != "auto":
        raise ValueError(f"unknown decompose method {o.method!r}; one of {METHODS}")
    g0 = g = prepare(mesh)
    parent = None
    h = o.refine_edge * np.sqrt(g.total_area / o.n_patches)
    if o.refine_edge > 0 and g.area[longest_edge(g) > h].sum() >= o.refine_share * g.total_area:
        sub = refine(g.vertices, g.faces, h, max(o.refine_max_faces, len(g.faces)))
        if sub is not None:
            g = prepare(Mesh(sub[0], sub[1], mesh.source))
            parent = sub[2][g.keep]
    patch, seeds = patches(g, o.n_patches)
    if o.split_tau > 0:
        patch, seeds = split_creases(g, patch, seeds, o.split_tau, o.split_frac, o.split_bend)
    pg = patch_graph(g, patch, seeds, o)
    r = medial_radius(g, seeds, rmax=o.max_radius * g.diag, iters=o.ball_iters)
    r = dilate(pg, r, o.dilate_steps)
    r = np.exp(smooth(pg, np.log(np.maximum(r, 1e-12 * g.diag)), o.smooth_steps))
    reg = merge_patches(pg, r, g.total_area, o)
    n_first = len(np.unique(reg))
    if o.part_logit:
        reg = merge_parts(pg, reg, o, r)
    if o.tube_conc > 0:
        reg = merge_tubes(pg, reg, r, o)
    cuts = 0
    if o.bend_tol > 0:
        reg, cuts = split_bent(pg, reg, r, o, g.total_area)
    reg = _components(pg, reg)
    reg = _merge_small(pg, reg, o.min_part_area * g.total_area, o.max_parts)
    info = dict(
        method="concave-merge",
        pieces=int(g.n_pieces),
        patches=int(len(seeds)),
        first_pass_regions=int(n_first),
        bend_cuts=int(cuts),
        dropped_faces=int(len(mesh.faces) - len(g0.keep)),
        refined_faces=int(len(g.faces) if parent is not None else 0),
    )
    dec = _finish(mesh, g0, pg, patch, reg, r, info, parent, g)
    info["seconds"] = time.perf_counter() - t0
    return dec


# ----------------------------------------------------------------------------
# clean-up on the patch graph


def _components(pg: dict, reg: np.ndarray) -> np.ndarray:
    """Split each region into its connected components (patch adjacency)."""
    n = len(reg)
    same = reg[pg["ea"]] == reg[pg["eb"]]
    adj = coo_matrix((np.ones(same.sum()), (pg["ea"][same], pg["eb"][same])), shape=(n, n))
    return connected_components(adj, directed=False)[1]


def _merge_small(pg: dict, reg: np.ndarray, min_area: float, max_parts: int) -> np.ndarray:
    """Merge regions under ``min_area``, then the smallest while there are
    more than ``max_parts``: into the neighbour sharing the longest boundary,
    or, for a region touching none (a separate piece), the nearest region.

    First in one batch, small separate pieces (a truck's bolts) go to the
    nearest region that is not one of them; when every region is small (a
    model of many equal pieces), the ``max_parts`` largest stay.
    """
    reg = np.unique(reg, return_inverse=True)[1].ravel()
    area_p, cen = pg["area"], pg["cen"]
    ea, eb = pg["ea"], pg["eb"]
    n = int(reg.max()) + 1
    area = np.bincount(reg, weights=area_p, minlength=n)
    touched = np.zeros(n, bool)
    x = reg[ea] != reg[eb]
    touched[reg[ea][x]] = True
    touched[reg[eb][x]] = True
    drop = (area < min_area) & ~touched
    if drop.all():
        drop[np.argsort(-area, kind="stable")[:max_parts]] = False
    if drop.any() and not drop.all():
        stay = ~drop[reg]
        _, j = cKDTree(cen[stay]).query(cen[~stay], k=1)
        reg = reg.copy()
        reg[~stay] = reg[stay][j]
        reg = np.unique(reg, return_inverse=True)[1].ravel()
    while True:
        n = int(reg.max()) + 1
        if n == 1:
            return reg
        area = np.bincount(reg, weights=area_p, minlength=n)
        small = area < min_area
        if n > max_parts:
            small[np.argsort(area, kind="stable")[: n - max_parts]] = True
        if not small.any():
            return reg
        i = int(np.flatnonzero(small)[np.argmin(area[small])])
        ra, rb = reg[ea], reg[eb]
        cross = (ra != rb) & ((ra == i) | (rb == i))
        mine = reg == i
        if cross.any():
            other = np.where(ra[cross] == i, rb[cross], ra[cross])
            target = int(np.argmax(np.bincount(other, weights=pg["L"][cross], minlength=n)))
        else:
            _, j = cKDTree(cen[~mine]).query(cen[mine], k=1)
            target = int(np.bincount(reg[~mine][j], minlength=n).argmax())
        reg = reg.copy()
        reg[mine] = target
        reg = np.unique(reg, return_inverse=True)[1].ravel()


def _finish(
    mesh: Mesh, g: Geo, pg: dict, patch, reg, thick, info: dict, parent=None, sub=None
) -> Decomposition:
    """Order parts (body 0, then by decreasing area), map patches to the
    input faces, give degenerate faces the label of the nearest face.

    ``patch`` is over the faces of the refined mesh ``sub`` when ``parent``
    is given ((r,) index into ``g``'s valid faces of each refined face): a
    face then gets the part that spans most of its length (``span_vote``)."""
    n = int(reg.max()) + 1
    area = np.bincount(reg, weights=pg["area"], minlength=n)
    vol = np.bincount(reg, weights=pg["area"] * thick, minlength=n)
    body = int(np.argmax(vol))
    rest = [int(i) for i in np.argsort(-area, kind="stable") if i != body]
    rank = np.empty(n, np.int64)
    rank[[body] + rest] = np.arange(n)
    lab = rank[reg][patch]
    if parent is not None:
        lab = span_vote(g, sub, parent, lab, n)
        # a part can lose every vote, and areas move: order again over the
        # input's faces (the body stays the body while it holds any face)
        have = np.bincount(lab, minlength=n) > 0
        area = np.where(have, np.bincount(lab, weights=g.area, minlength=n), -1.0)
        body = 0 if have[0] else int(np.argmax(area))
        rest = [int(i) for i in np.argsort(-area, kind="stable") if i != body and have[i]]
        n = 1 + len(rest)
        rank = np.zeros(len(have), np.int64)
        rank[[body] + rest] = np.arange(n)
        lab = rank[lab]
    m = len(mesh.faces)
    out = np.full(m, -1, np.int64)
    out[g.keep] = lab
    if len(g.keep) < m:
        bad = np.flatnonzero(out < 0)
        v = np.asarray(mesh.vertices, dtype=np.float64)
        c = v[np.asarray(mesh.faces)[bad]].mean(axis=1)
        _, j = cKDTree(g.centroid).query(c, k=1)
        out[bad] = lab[j]
    return Decomposition(face_labels=out.astype(np.int32), n_parts=n, info=info)
