"""The second pass's concavity over the model's roughness (``rough_alpha``):
a rippled surface is rougher than a smooth one, the second pass sees its
creases scaled down by (roughness / rough_ref) ** rough_alpha, and the
first and third passes keep the raw concavity.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from meshes import sd_sphere, surface_nets
from test_decompose_scale import rippled_sheet

from gltf_thumbs.options import DecomposeOptions
from gltf_thumbs.stages.decompose.merge import roughness, second_pass_graph
from gltf_thumbs.stages.decompose.patches import patch_graph, patches
from gltf_thumbs.stages.decompose.prepare import prepare
from gltf_thumbs.types import Mesh


def _graph(mesh: Mesh, n_patches: int = 200):
    g = prepare(mesh)
    o = DecomposeOptions(n_patches=n_patches)
    patch, _ = patches(g, n_patches)
    return patch_graph(g, patch, o)


def sphere():
    v, f, _ = surface_nets([lambda p: sd_sphere(p, (0, 0, 0), 1.0)], (-1.3,) * 3, (1.3,) * 3, 0.06)
    return Mesh(v, f)


def test_a_rippled_sheet_is_rougher_than_a_flat_one_or_a_sphere():
    rippled = roughness(_graph(rippled_sheet(amp=0.02)))
    flat = roughness(_graph(rippled_sheet(amp=0.0)))
    ball = roughness(_graph(sphere()))
    assert flat == 0.0  # no bend at all
    assert ball == 0.0  # convex everywhere: no concave bend
    assert rippled > 0.02  # measured 0.046


def test_the_second_pass_sees_the_concavity_over_the_roughness():
    pg = _graph(rippled_sheet(amp=0.02))
    o = DecomposeOptions()
    off = dataclasses.replace(o, rough_alpha=0.0)
    assert second_pass_graph(pg, off) is pg
    on = dataclasses.replace(o, rough_alpha=0.75, rough_ref=0.01)
    seen = second_pass_graph(pg, on)
    f = (roughness(pg) / 0.01) ** 0.75
    np.testing.assert_allclose(seen.kappa2, pg.kappa / f, rtol=1e-12)
    np.testing.assert_array_equal(seen.kappa, pg.kappa)  # first and third passes: raw
    assert f > 2  # this sheet's creases count less than half
