"""The second pass's hull depth (opt-in: a seventh weight in ``part_logit``):
a limb meets its body deep inside their union's convex hull, two halves of
one convex body meet on it; with the weight 0 the pass is the one without it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from meshes import sd_capsule, sd_sphere, surface_nets

from gltf_thumbs.options import DecomposeOptions
from gltf_thumbs.stages.decompose.hull import hull_depth
from gltf_thumbs.stages.decompose.merge import _join, merge_parts, pair_features
from gltf_thumbs.stages.decompose.patches import patch_graph, patches
from gltf_thumbs.stages.decompose.prepare import prepare
from gltf_thumbs.types import Mesh


def _sphere_limb():
    """Patch graph of a sphere with a limb along +z, and (p,) regions: the
    sphere's x < 0 half 0, its x >= 0 half 1, the limb 2."""
    parts = [
        lambda p: sd_sphere(p, (0, 0, 0), 1.0),
        lambda p: sd_capsule(p, (0, 0, 0.5), (0, 0, 2.2), 0.35),
    ]
    v, f, _ = surface_nets(parts, (-1.3, -1.3, -1.3), (1.3, 1.3, 2.7), 0.06)
    g = prepare(Mesh(v, f))
    o = DecomposeOptions(n_patches=400)
    pg = patch_graph(g, patches(g, 400)[0], o)
    c = pg.centroid
    reg = np.where(c[:, 2] > 1.0, 2, np.where(c[:, 0] < 0, 0, 1))
    return pg, reg


def test_depth_limb_against_halves():
    pg, reg = _sphere_limb()
    i, j, X6 = pair_features(pg, reg)
    i7, j7, X = pair_features(pg, reg, depth=True)
    np.testing.assert_array_equal(X[:, :6], X6)  # the other columns unchanged
    d = {(int(a), int(b)): float(x) for a, b, x in zip(i7, j7, X[:, 6])}
    halves, limb = d[(0, 1)], max(d[(0, 2)], d[(1, 2)])
    assert np.exp(halves) - 0.01 < 0.03  # on the hull (measured 0.006)
    assert np.exp(limb) - 0.01 > 0.1  # inside it (measured 0.20, 0.21)


def test_depth_weight_decides_merge():
    pg, reg = _sphere_limb()
    # score = -3 - log(depth + 0.01): the halves merge, the limb stays apart
    o = dataclasses.replace(DecomposeOptions(), part_logit=(-3.0, 0, 0, 0, 0, 0, -1.0))
    out = merge_parts(pg, reg, o)
    assert len(np.unique(out)) == 2
    assert len(np.unique(out[reg < 2])) == 1
    assert not np.isin(out[reg == 2], out[reg < 2]).any()
    # without the depth's weight, the same weights merge nothing
    o0 = dataclasses.replace(o, part_logit=(-3.0, 0, 0, 0, 0, 0, 0.0))
    np.testing.assert_array_equal(merge_parts(pg, reg, o0), reg)


def test_depth_cache_gives_the_same_depths():
    """The cache of one merge pass: after a merge, the pairs it left alone
    come from the cache, the others are measured; the same numbers as
    measuring all of them."""
    pg, reg = _sphere_limb()
    cache: dict = {}
    i, j, X = pair_features(pg, reg, depth=True, cache=cache)
    assert len(cache) == 1 + len(i)  # the directions' supports and each pair
    reg2 = _join(reg.copy(), 0, 1)  # the halves merged: one new pair, (body, limb)
    i2, j2, X2 = pair_features(pg, reg2, depth=True, cache=cache)
    _, _, X0 = pair_features(pg, reg2, depth=True)
    np.testing.assert_array_equal(X2, X0)
    assert len(cache) == 2 + len(i)
    # a cached pair is not measured again (its key holds both regions' sets)
    key = next(k for k in cache if k != "D")
    cache[key] = 123.0
    again = hull_depth(pg, reg, i, j, np.ones(len(i)), np.ones(len(i)), cache)
    assert 123.0 in again.tolist()
