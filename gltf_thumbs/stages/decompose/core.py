"""Decomposition: a mesh into a main body and protruding parts.

Public entry point: ``decompose(mesh, options) -> Decomposition``; every knob
is in ``DecomposeOptions`` (options.py). Deterministic: no random numbers.

Method ("concave-merge"): clean the mesh (``prepare``), split the long edges
of low-poly models (``refine``), group the faces into ~700 geodesic patches
(``patches``), measure each patch's thickness (shrinking balls,
``thickness``), then merge patches greedily across cheap boundaries
(concavity and thickness, a Felzenszwalb-Huttenlocher stop), merge whole
regions where a logistic score of the boundary's shape says humans would
(neck, concavity, share), join the runs of a limb cut across, cut bent
tubes into straight runs (``bend``), and clean up on the patch graph here:
connected components, parts under ``min_part_area`` merged into their
neighbour, at most ``max_parts``; last, each boundary moves from the patch
borders onto the crease within a patch of it (a minimum cut, ``boundary``).
Part 0 is the largest by area x thickness.
The steps, what each was measured against and the variants rejected are in
docs/decisions/decompose.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ...options import DecomposeOptions
from ...types import Decomposition, Mesh
from .bend import split_bent
from .boundary import refine_boundaries
from .merge import merge_parts, merge_patches, merge_tubes
from .patches import PatchGraph, patch_graph, patches, split_creases
from .prepare import Geo, prepare
from .refine import longest_edge, refine, span_vote
from .thickness import dilate, medial_radius, smooth

METHODS = ("concave-merge",)


@dataclass(frozen=True)
class Surface:
    """The patch stage of one mesh: what the merge passes work on.

    g0     : the cleaned input (its faces are the ones labelled)
    g      : the faces the patches cover (``g0``, or its refinement)
    parent : (r,) face of ``g0`` of each face of ``g``, or None (not refined)
    patch  : (k,) patch of each face of ``g``
    pg     : the patch graph
    thick  : (p,) smoothed thickness of each patch
    """

    g0: Geo
    g: Geo
    parent: np.ndarray | None
    patch: np.ndarray
    pg: PatchGraph
    thick: np.ndarray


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
    s = surface(mesh, o)
    first = merge_patches(s.pg, s.thick, s.g.total_area, o)
    reg, cuts = merge_regions(s, first, o)
    info = dict(
        method="concave-merge",
        pieces=int(s.g.n_pieces),
        patches=int(len(s.pg.area)),
        first_pass_regions=int(len(np.unique(first))),
        bend_cuts=int(cuts),
        dropped_faces=int(len(mesh.faces) - len(s.g0.keep)),
        refined_faces=int(len(s.g.faces) if s.parent is not None else 0),
    )
    dec = _finish(mesh, s, reg, info, o.boundary_rings, o.min_part_area)
    info["seconds"] = time.perf_counter() - t0
    return dec


def surface(mesh: Mesh, o: DecomposeOptions) -> Surface:
    """Clean, refine (low-poly models), cut into patches, measure thickness."""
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
    pg = patch_graph(g, patch, o)
    r = medial_radius(g, seeds, rmax=o.max_radius * g.diag, iters=o.ball_iters)
    r = dilate(pg, r, o.dilate_steps)
    r = np.exp(smooth(pg, np.log(np.maximum(r, 1e-12 * g.diag)), o.smooth_steps))
    return Surface(g0=g0, g=g, parent=parent, patch=patch, pg=pg, thick=r)


def merge_regions(s: Surface, reg: np.ndarray, o: DecomposeOptions) -> tuple[np.ndarray, int]:
    """From the first pass's regions ``reg`` (p,) to the parts (p,): the
    second and third passes, bent parts, clean-up. Returns (parts, cuts)."""
    pg, r, total = s.pg, s.thick, s.g.total_area
    if o.part_logit:
        reg = merge_parts(pg, reg, o, r)
    if o.tube_conc > 0:
        reg = merge_tubes(pg, reg, r, o)
    cuts = 0
    if o.bend_tol > 0:
        reg, cuts = split_bent(pg, reg, r, o, total)
    reg = _components(pg, reg)
    return _merge_small(pg, reg, o.min_part_area * total, o.max_parts), cuts


def face_labels(
    mesh: Mesh, s: Surface, reg: np.ndarray, rings: int = 0, min_area: float = 0.0
) -> np.ndarray:
    """(m,) int32 part of each input face from the parts ``reg`` (p,), the
    boundaries moved within ``rings`` patches (``boundary.refine_boundaries``)."""
    return _finish(mesh, s, reg, {}, rings, min_area).face_labels


# ----------------------------------------------------------------------------
# clean-up on the patch graph


def _components(pg: PatchGraph, reg: np.ndarray) -> np.ndarray:
    """Split each region into its connected components (patch adjacency)."""
    n = len(reg)
    same = reg[pg.ea] == reg[pg.eb]
    adj = coo_matrix((np.ones(same.sum()), (pg.ea[same], pg.eb[same])), shape=(n, n))
    return connected_components(adj, directed=False)[1]


def _merge_small(pg: PatchGraph, reg: np.ndarray, min_area: float, max_parts: int) -> np.ndarray:
    """Merge regions under ``min_area``, then the smallest while there are
    more than ``max_parts``: into the neighbour sharing the longest boundary,
    or, for a region touching none (a separate piece), the nearest region.

    First in one batch, small separate pieces (a truck's bolts) go to the
    nearest region that is not one of them; when every region is small (a
    model of many equal pieces), the ``max_parts`` largest stay.
    """
    reg = np.unique(reg, return_inverse=True)[1].ravel()
    area_p, cen = pg.area, pg.centroid
    ea, eb = pg.ea, pg.eb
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
            target = int(np.argmax(np.bincount(other, weights=pg.length[cross], minlength=n)))
        else:
            _, j = cKDTree(cen[~mine]).query(cen[mine], k=1)
            target = int(np.bincount(reg[~mine][j], minlength=n).argmax())
        reg = reg.copy()
        reg[mine] = target
        reg = np.unique(reg, return_inverse=True)[1].ravel()


def _finish(
    mesh: Mesh, s: Surface, reg: np.ndarray, info: dict, rings: int = 0, min_area: float = 0.0
) -> Decomposition:
    """Order parts (body 0, then by decreasing area), map patches to the
    input faces, give degenerate faces the label of the nearest face.

    On a refined mesh a face of ``s.g0`` gets the part that spans most of
    its length (``span_vote``)."""
    g, pg, thick, parent = s.g0, s.pg, s.thick, s.parent
    n = int(reg.max()) + 1
    if rings > 0:
        flab = refine_boundaries(s.g, s.patch, pg, reg, rings, min_area)
        have = np.bincount(flab, minlength=n) > 0  # parts it emptied go
        flab = (np.cumsum(have) - 1)[flab]
        n = int(have.sum())
        area = np.bincount(flab, weights=s.g.area, minlength=n)
        vol = np.bincount(flab, weights=s.g.area * thick[s.patch], minlength=n)
    else:
        flab = reg[s.patch]
        area = np.bincount(reg, weights=pg.area, minlength=n)
        vol = np.bincount(reg, weights=pg.area * thick, minlength=n)
    body = int(np.argmax(vol))
    rest = [int(i) for i in np.argsort(-area, kind="stable") if i != body]
    rank = np.empty(n, np.int64)
    rank[[body] + rest] = np.arange(n)
    lab = rank[flab]
    if parent is not None:
        lab = span_vote(g, s.g, parent, lab, n)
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
