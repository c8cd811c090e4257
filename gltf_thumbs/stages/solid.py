"""Meshes the later stages can take: flat models thickened, huge ones simplified.

Public: ``thicken_flat(v, f, thickness) -> (v, f, note | None)`` and
``simplify(v, f, target) -> (v, f, note)``, both called by ``load``.

Flat: a sign, a card, a drawing on a plane has no volume, and slicing it
gives zero radii. Its thinnest direction is the smallest principal axis;
where the extent along it is under ``thickness`` (a share of the diagonal)
the model becomes a slab of that thickness: a closed one is stretched
along the axis about its middle, an open one (a sheet) is offset to both
sides with walls along its boundary edges. The source's faces stay first
and in order (the top side), so per-face data of the source lines up.

Huge: decomposition and sampling cost grows with the face count, so a mesh
above ``LoadOptions.simplify_above`` faces is reduced once, before any
other stage, by quadric error metrics (the fast-simplification package, a C++ QEM),
centred first so that its float32 keeps the precision. Numbers and the
variants measured: docs/decisions/load.md.
"""

from __future__ import annotations

import numpy as np


def thicken_flat(
    v: np.ndarray, f: np.ndarray, thickness: float
) -> tuple[np.ndarray, np.ndarray, str | None, np.ndarray | None]:
    """A slab ``thickness`` x diagonal thick where the model is thinner.

    v : (n, 3) float64, f : (m, 3) int64. Returns the new vertices and faces
    (the first m faces are the source's, same order), a note, and for each
    new face the source face it comes from (None: faces unchanged); or the
    input, None and None when the model is thick enough.
    """
    centre = v.mean(axis=0)
    _, axes = np.linalg.eigh(np.cov((v - centre).T))
    normal = axes[:, 0]
    depth = (v - centre) @ normal
    extent = float(depth.max() - depth.min())
    diagonal = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    target = thickness * diagonal
    if extent >= target:
        return v, f, None, None
    boundary, owner = _boundary_edges(f)
    origin = None
    if len(boundary) == 0 and extent > 1e-3 * target:
        middle = 0.5 * (depth.max() + depth.min())
        v = v + np.outer((depth - middle) * (target / extent - 1.0), normal)
        how = "stretched"
    else:
        m = len(f)
        v, f = _slab(v, f, boundary, normal * (0.5 * target))
        origin = np.concatenate([np.arange(m), np.arange(m), owner, owner])
        how = "offset to both sides"
    note = (
        f"flat ({100 * extent / diagonal:.2g}% of its size thick): shown as a slab "
        f"{100 * thickness:g}% thick ({how} along its thinnest axis)"
    )
    return v, f, note, origin


def _boundary_edges(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b, 2) int64 directed edges (as their face has them) used by one face,
    and (b,) the face each belongs to."""
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    alone = counts[inverse.ravel()] == 1
    return directed[alone], np.tile(np.arange(len(f)), 3)[alone]


def _slab(v, f, boundary, offset) -> tuple[np.ndarray, np.ndarray]:
    """Top copy (+offset, source faces), bottom copy (-offset, reversed), walls."""
    n = len(v)
    # the faces' mean normal says which side is the top: keep their winding there
    tri = v[f]
    facing = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0) @ offset
    if facing < 0:
        offset = -offset
    vertices = np.concatenate([v + offset, v - offset])
    a, b = boundary[:, 0], boundary[:, 1]
    walls = np.concatenate([np.stack([b, a, a + n], axis=1), np.stack([b, a + n, b + n], axis=1)])
    faces = np.concatenate([f, f[:, ::-1] + n, walls])
    return vertices, faces.astype(np.int64)


def simplify(v: np.ndarray, f: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Reduce (m, 3) faces to about ``target`` by QEM; returns v, f and a note.

    ``transfer_colors`` carries per-face data over to the simplified faces."""
    import fast_simplification

    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    points, triangles = fast_simplification.simplify(
        (v - centre).astype(np.float32), f.astype(np.int32), target_count=int(target)
    )
    note = f"simplified from {len(f)} to {len(triangles)} faces (QEM) before decomposition"
    return np.asarray(points, np.float64) + centre, np.asarray(triangles, np.int64), note


def transfer_colors(
    v: np.ndarray, f: np.ndarray, colors: np.ndarray, new_v: np.ndarray, new_f: np.ndarray
) -> np.ndarray:
    """Each simplified face takes the colour of the nearest source face centroid
    (of at most 2 M of them, drawn at random: a tree over 13 M costs seconds)."""
    from scipy.spatial import cKDTree

    pick = np.arange(len(f))
    if len(f) > 2_000_000:
        pick = np.sort(np.random.default_rng(0).choice(len(f), 2_000_000, replace=False))
    centres = v[f[pick]].mean(axis=1)
    _, nearest = cKDTree(centres).query(new_v[new_f].mean(axis=1))
    return colors[pick[nearest]]
