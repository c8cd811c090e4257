"""The fidelity metrics of bench/bench_quality.py on shapes with known answers."""

from __future__ import annotations

import _quality_metrics as qm  # bench/ is on pytest's pythonpath
import numpy as np
import pytest
import trimesh


def _sphere(radius=1.0, center=(0.0, 0.0, 0.0), subdivisions=4):
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return m.vertices + np.asarray(center), m.faces


def test_point_to_surface_distance_is_exact_for_a_square():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    s = qm.Surface(v, f, n_dense=2000)
    pts = np.array([[0.5, 0.5, 1.0], [0.2, 0.7, -0.25], [2.0, 0.5, 0.0], [1.3, 1.4, 0.0]])
    np.testing.assert_allclose(s.distance(pts), [1.0, 0.25, 1.0, 0.5], atol=1e-9)


def test_rasterize_counts_pixel_centres():
    # a 10 x 6 px rectangle from (2, 3): exactly its 60 pixels, both windings
    quad = np.array([[[2, 3], [12, 3], [12, 9]], [[2, 3], [2, 9], [12, 9]]], float)
    mask = qm.rasterize(quad, 16)
    assert mask.sum() == 60 and mask[3:9, 2:12].all()
    # a right triangle of legs 40 px: about half of 1600 pixels; big and tiny
    # triangles (one pixel box, sub-pixel) go through the same rule
    tri = np.array([[[0.0, 0.0], [40.0, 0.0], [0.0, 40.0]]])
    assert abs(qm.rasterize(tri, 64).sum() - 800) <= 41
    tiny = np.array([[[5.4, 5.4], [5.6, 5.4], [5.4, 5.6]], [[7.0, 7.0], [8.5, 7.0], [7.0, 8.5]]])
    assert qm.rasterize(tiny, 16).sum() == 2  # (5.5, 5.5) and (7.5, 7.5) are inside
    # off the image: nothing, and no error
    assert not qm.rasterize(tri + 100, 64).any()


def test_identical_mesh_scores_perfectly():
    v, f = _sphere()
    ref = qm.reference(v, f, res=96)
    r = qm.evaluate(ref, v, f)
    assert r["iou"] > 0.99
    assert r["chamfer"] < 1e-3


def test_silhouette_iou_of_concentric_spheres_is_their_area_ratio():
    v, f = _sphere(1.0)
    ref = qm.reference(v, f, res=160)
    small_v, small_f = _sphere(0.5)
    value, masks = qm.silhouette_iou(ref, small_v, small_f)
    assert masks.shape == (7, 160, 160)
    assert value == pytest.approx(0.25, abs=0.02)  # disc of radius 0.5 in a disc of radius 1


def test_silhouette_iou_of_disjoint_shapes_is_zero():
    v, f = _sphere(1.0, (-3, 0, 0), 2)
    w, g = _sphere(1.0, (3, 0, 0), 2)
    both = qm.reference(np.vstack([v, w]), np.vstack([f, g + len(v)]), res=96)
    # the left sphere alone: half of the union in the views that see both apart
    value, _ = qm.silhouette_iou(both, v, f)
    assert 0.45 < value < 0.75
    ref = qm.reference(v, f, res=96)
    # moved off every view's line of sight, a shape has no overlap at all;
    # moved along a view direction (x), it hides behind the source in that view only
    far, _ = qm.silhouette_iou(ref, w + [10, 37, -53], g)
    behind, _ = qm.silhouette_iou(ref, w + [10, 0, 0], g)
    assert far == 0.0
    assert behind == pytest.approx(1 / 7)


def test_chamfer_of_offset_spheres_is_the_offset():
    v, f = _sphere(1.0, subdivisions=5)
    ref = qm.reference(v, f)
    w, g = _sphere(1.1, subdivisions=5)
    r = qm.evaluate(ref, w, g)
    assert r["chamfer"] == pytest.approx(0.1 / ref.diag, rel=0.05)


def test_worst_part_finds_the_missing_segment():
    a = trimesh.creation.box(extents=(1, 1, 1))
    b = trimesh.creation.box(extents=(1, 1, 1))
    b.apply_translation((3, 0, 0))
    tiny = trimesh.creation.box(extents=(0.01, 0.01, 0.01))  # under 2% of the area
    tiny.apply_translation((0, 3, 0))
    v = np.vstack([a.vertices, b.vertices, tiny.vertices])
    f = np.vstack([a.faces, b.faces + 8, tiny.faces + 16])
    seg = np.repeat([0, 1, 2], 12)
    ref = qm.reference(v, f, seg, res=96)
    assert list(ref.segments) == [0, 1]
    r = qm.evaluate(ref, a.vertices, a.faces)  # only the first box
    # every point of box 1 is between 2 and ~3.2 from box 0; its mean is ~2.5
    assert 2.0 / ref.diag < r["worst_part"] < 3.2 / ref.diag
    assert r["parts_kept"] == 0.5
    whole = qm.evaluate(ref, v, f)
    assert whole["worst_part"] < 1e-3 and whole["parts_kept"] == 1.0
