"""Concavity at the scale of parts (``conc_scale``, opt-in): folds narrower
than the smoothing kernel flatten, a limb's attachment stays concave; off,
the patch graph is the one without it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from meshes import sd_capsule, sd_sphere, surface_nets

from gltf_thumbs.options import DecomposeOptions
from gltf_thumbs.stages.decompose.patches import patch_graph, patches
from gltf_thumbs.stages.decompose.prepare import prepare
from gltf_thumbs.types import Mesh


def rippled_sheet(n: int = 80, waves: int = 5, amp: float = 0.02):
    """A unit square sheet, normals up, folded along x into ``waves`` ripples."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    z = amp * np.sin(2 * np.pi * waves * x)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    i = i.ravel()
    f = np.concatenate([np.stack([i, i + n, i + 1], 1), np.stack([i + 1, i + n, i + n + 1], 1)])
    return Mesh(v, f)


def body_with_limb():
    """A sphere and a limb of radius 0.35 (one closed piece)."""
    parts = [
        lambda p: sd_sphere(p, (0, 0, 0), 1.0),
        lambda p: sd_capsule(p, (0, 0, 0.5), (0, 0, 2.2), 0.35),
    ]
    v, f, _ = surface_nets(parts, (-1.3, -1.3, -1.3), (1.3, 1.3, 2.7), 0.06)
    return Mesh(v, f)


def _graphs(mesh: Mesh, n_patches: int):
    g = prepare(mesh)
    o = DecomposeOptions(n_patches=n_patches)
    patch, _ = patches(g, n_patches)
    raw = patch_graph(g, patch, o)
    part = patch_graph(g, patch, dataclasses.replace(o, conc_scale=0.75))
    return raw, part


def test_folds_flatten():
    raw, part = _graphs(rippled_sheet(), 100)
    assert raw.kappa2 is None
    w = raw.length
    k_raw, k_part = (w * raw.kappa).sum() / w.sum(), (w * part.kappa2).sum() / w.sum()
    assert k_raw > 0.02
    assert k_part < 0.2 * k_raw  # measured 0.09 x
    np.testing.assert_array_equal(raw.kappa, part.kappa)  # the first pass's is unchanged


def test_attachment_stays_concave():
    raw, part = _graphs(body_with_limb(), 300)
    crease = raw.kappa > 0.1
    assert crease.sum() >= 5
    # measured 0.41 x: the crease rounds over the kernel's width, it stays
    assert part.kappa2[crease].sum() > 0.3 * raw.kappa[crease].sum()
