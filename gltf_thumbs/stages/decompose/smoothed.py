"""Concavity at the scale of parts: patch normals of a smoothed copy (opt-in).

A draped torso's folds and a head of curls bend as much, patch to patch,
as a neck; what tells them apart is their size. ``smoothed_patches``
smooths the vertex positions (each step moves a vertex to the mean
centroid of its faces, a Laplacian step of weight about 2/3, so the
kernel's variance grows by about 2/3 of the squared edge length a step;
enough steps that it is ``scale`` patch spacings wide), and returns each
patch's normal and centroid on the smoothed faces; ``patch_graph``
measures the concavity of the adjacent patch pairs on them (``kappa2``,
the second pass's concavity feature). Folds narrower than the kernel
flatten, the bend at a limb's or a head's attachment stays. Measured and
not taken as a default: docs/decisions/decompose.md ("Concavity at the
scale of parts").
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from .prepare import Geo, _cross, group_sums


def smoothing_steps(g: Geo, scale: float, n_patches: int) -> int:
    """Steps for a kernel ``scale`` patch spacings wide (sqrt(area / n))."""
    s = np.sqrt(g.total_area / n_patches)
    e = float(np.mean(g.elen)) if len(g.elen) else s
    return int(np.ceil(1.5 * (scale * s / max(e, 1e-300)) ** 2))


def smoothed_vertices(g: Geo, steps: int) -> np.ndarray:
    """(n, 3) vertex positions after ``steps`` steps. The face-vertex
    incidence (built without a sort) makes a step in two products: the
    face centroids, then their mean around each vertex."""
    k, n = len(g.faces), len(g.vertices)
    F = csr_matrix(
        (np.full(3 * k, 1 / 3), g.faces.ravel(), np.arange(0, 3 * k + 1, 3)), shape=(k, n)
    )
    Ft = F.T
    w = (3.0 / np.maximum(np.bincount(g.faces.ravel(), minlength=n), 1))[:, None]
    v = g.vertices
    for _ in range(steps):
        v = (Ft @ (F @ v)) * w
    return v


def smoothed_patches(g: Geo, patch: np.ndarray, scale: float, n_patches: int):
    """(p, 3) unit normal and (p, 3) centroid of each patch on the smoothed
    faces (area-weighted; the normals oriented as ``g.normal``)."""
    tri = smoothed_vertices(g, smoothing_steps(g, scale, n_patches))[g.faces]
    cr = _cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    # the faces' winding may disagree with their (outward) normals
    t0 = g.vertices[g.faces]
    sgn = np.sign(np.einsum("ij,ij->i", _cross(t0[:, 1] - t0[:, 0], t0[:, 2] - t0[:, 0]), g.normal))
    cr *= sgn[:, None]
    npch = int(patch.max()) + 1
    an = group_sums(patch, cr, npch)
    cen = group_sums(patch, (tri[:, 0] + tri[:, 1] + tri[:, 2]) * (g.area / 3)[:, None], npch)
    cen /= np.maximum(np.bincount(patch, weights=g.area, minlength=npch), 1e-300)[:, None]
    nrm = an / np.maximum(np.linalg.norm(an, axis=1), 1e-300)[:, None]
    return nrm, cen
