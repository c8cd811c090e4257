"""The parts descriptor: radii that give back an elliptic cylinder's, PCA frames, seeds."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import elliptic_cylinder

from gltf_thumbs.options import DescribeOptions
from gltf_thumbs.stages.describe import describe, measure_slices, pca_frame, sample_surface
from gltf_thumbs.types import Decomposition, Mesh


def one_part(v, f):
    return Decomposition(np.zeros(len(f), np.int32), 1)


@pytest.mark.parametrize("a,b", [(1.0, 1.0), (2.0, 1.0), (1.0, 0.4)])
def test_slices_of_elliptic_cylinder_give_true_radii(a, b):
    v, f = elliptic_cylinder(a, b, 12.0)
    rng = np.random.default_rng(3)
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    rot *= np.sign(np.linalg.det(rot))
    v = v @ rot.T + [5.0, -2.0, 1.0]  # anywhere, any orientation
    d = describe(Mesh(v, f), one_part(v, f), DescribeOptions(n_samples=20000))
    part = d.parts[0]
    inner = slice(2, -2)  # the end slices also hold cap samples
    rw, rh = np.sort(part.radii[inner], axis=1).T[::-1]  # larger first
    assert np.median(rw) == pytest.approx(max(a, b), rel=0.02)
    assert np.median(rh) == pytest.approx(min(a, b), rel=0.02)
    # the skeleton runs along the axis
    assert np.abs(part.centers[inner]).max() < 0.05 * max(a, b)
    # the literal "average distance" would give ~2/pi of the radius
    if a == b:
        pts = (d.samples[0] - part.translation) @ part.rotation
        mid = np.abs(pts[:, 0]) < 2
        avg = np.mean(np.abs(pts[mid, 1]))
        assert avg == pytest.approx(2 / np.pi * a, rel=0.05)


def test_measure_slices_exact_on_ellipse_points():
    t = np.random.default_rng(0).random(4000) * 2 * np.pi
    x = np.random.default_rng(1).random(4000) * 10
    pts = np.column_stack([x, 3 + 2.5 * np.cos(t), -1 + 0.7 * np.sin(t)])
    centers, radii, filled = measure_slices(pts, 0, 10, 20)
    assert not filled.any()
    np.testing.assert_allclose(radii, np.tile([2.5, 0.7], (20, 1)), rtol=0.01)
    np.testing.assert_allclose(centers, np.tile([3, -1], (20, 1)), atol=0.05)


def test_pca_frame_is_right_handed_and_ordered():
    pts = np.random.default_rng(0).normal(size=(5000, 3)) * [5, 2, 0.5]
    rot, c = pca_frame(pts)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    assert abs(rot[0, 0]) > 0.99 and abs(rot[1, 1]) > 0.99


def test_same_input_same_output(figure_obj):
    from gltf_thumbs.stages.decompose.core import decompose
    from gltf_thumbs.stages.load import load_mesh

    mesh = load_mesh(figure_obj)
    dec = decompose(mesh)
    a, b = describe(mesh, dec), describe(mesh, dec)
    for pa, pb in zip(a.parts, b.parts):
        np.testing.assert_array_equal(pa.radii, pb.radii)
        np.testing.assert_array_equal(pa.rotation, pb.rotation)
    c = describe(mesh, dec, DescribeOptions(seed=7))
    assert not np.array_equal(c.samples[0], a.samples[0])


def test_samples_are_uniform_by_area():
    tris = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1], [3, 0, 1], [0, 3, 1]]], float)
    areas = np.array([0.5, 4.5])
    pts = sample_surface(tris, areas, 20000, 0)
    share = np.mean(pts[:, 2] > 0.5)
    assert share == pytest.approx(0.9, abs=0.01)


def test_u_shaped_slices_take_their_extent():
    """A cup cut across its axis: each slice is a U (two walls and a bottom).

    The least-squares ellipse of a U is far off (its centre moves towards the
    open side and its radius grows); ``radii="auto"`` sees the fit stray and
    takes the ellipse inscribed in the slice's bounding box instead."""
    rng = np.random.default_rng(0)
    t = rng.random(6000) * np.pi  # a half circle, open at the top (z > 0)
    wall = np.where(rng.random(6000) < 0.5, 1.0, 0.85)  # outer and inner wall
    x = rng.random(6000) * 10
    pts = np.column_stack([x, wall * np.cos(t), -wall * np.sin(t)])
    c_fit, r_fit, _ = measure_slices(pts, 0, 10, 10, DescribeOptions(radii="fit"))
    c, r, _ = measure_slices(pts, 0, 10, 10, DescribeOptions(radii="auto"))
    np.testing.assert_allclose(r, np.tile([1.0, 0.5], (10, 1)), rtol=0.02)
    np.testing.assert_allclose(c, np.tile([0.0, -0.5], (10, 1)), atol=0.02)
    assert (np.abs(r_fit[:, 1] - 0.5) > 0.05).all()  # the fit is >10% off: no ellipse of the U


def test_extent_counts_the_vertices():
    """Vertices in a slab count for its extent: a coarse mesh's samples miss
    the extremes, its vertices do not."""
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.random(400) * 4, rng.random(400) * 1.6 - 0.8, rng.random(400) - 0.5])
    verts = np.array([[0.0, -1, -0.5], [4, 1, 0.5], [2, 1, -0.5], [2, -1, 0.5]])
    _, r, _ = measure_slices(pts, 0, 4, 2, DescribeOptions(radii="extent"), outline=verts)
    np.testing.assert_allclose(r, [[1.0, 0.5], [1.0, 0.5]], atol=1e-9)
    _, r0, _ = measure_slices(pts, 0, 4, 2, DescribeOptions(radii="extent"))
    assert (r0[:, 0] < 0.81).all()


def test_unknown_radii_rule_is_an_input_error():
    from gltf_thumbs.errors import InputError

    v, f = elliptic_cylinder(1.0, 1.0, 4.0)
    with pytest.raises(InputError, match="unknown rule"):
        describe(Mesh(v, f), one_part(v, f), DescribeOptions(radii="box"))


def test_stub_under_a_slab_leaves_its_slices_alone():
    """A flat slab (a table top) with a short stub under it (a leg's top the
    decomposition left in the body): the slices the stub crosses keep the
    slab's thickness and centre (the robust pass along the axis, on by
    default); without it (the paper preset) they hang down to the stub."""
    rng = np.random.default_rng(0)
    n = 40000
    # slab 10 x 4 x 0.2, its surface sampled by area (the sides are thin)
    x, y, side = rng.random(n) * 10, rng.random(n) * 4 - 2, rng.random(n) < 0.5
    slab = np.column_stack([x, y, np.where(side, 0.1, -0.1)])
    # a stub 0.6 x 0.6 across, 1.2 deep, under x in [4.2, 4.8]
    m = 6000
    t, depth = rng.random(m) * 2.4, rng.random(m) * 1.2
    face = (t // 0.6).astype(int)
    u = t % 0.6
    sx = np.choose(face, [u, np.full(m, 0.6), 0.6 - u, np.zeros(m)]) + 4.2
    sy = np.choose(face, [np.zeros(m), u, np.full(m, 0.6), 0.6 - u]) - 0.3
    stub = np.column_stack([sx, sy, -0.1 - depth])
    pts = np.vstack([slab, stub])
    on = DescribeOptions()
    assert on.median_slices > 0
    c, r, _ = measure_slices(pts, 0, 10, 50, on)
    np.testing.assert_allclose(r[:, 1], 0.1, rtol=0.05)  # every slice as thick as the slab
    np.testing.assert_allclose(c[:, 1], 0.0, atol=0.01)
    np.testing.assert_allclose(r[:, 0], 2.0, rtol=0.05)
    c0, r0, _ = measure_slices(pts, 0, 10, 50, DescribeOptions(median_slices=0))
    under = slice(21, 24)  # the slices the stub crosses
    assert (r0[under, 1] > 0.3).all() and (c0[under, 1] < -0.2).all()


def test_robust_pass_keeps_a_taper_and_the_paper_preset_turns_it_off():
    from gltf_thumbs.options import Options, with_preset

    rng = np.random.default_rng(2)
    x = rng.random(20000) * 10
    t = rng.random(20000) * 2 * np.pi
    rad = 0.5 + 0.15 * x  # a cone: every slice's radius differs from its neighbours'
    pts = np.column_stack([x, rad * np.cos(t), 0.5 * rad * np.sin(t)])
    _, r, _ = measure_slices(pts, 0, 10, 40)
    _, r0, _ = measure_slices(pts, 0, 10, 40, DescribeOptions(median_slices=0))
    np.testing.assert_allclose(r, r0, rtol=0.01)
    assert with_preset(Options(), "paper").describe.median_slices == 0
    paper_then_default = with_preset(with_preset(Options(), "paper"), "default")
    assert paper_then_default.describe.median_slices == DescribeOptions().median_slices


def _boxes(name: str):
    """A generated man-made model, turned off the axes, and its face directions (3, 3) rows."""
    import trimesh

    turn = trimesh.transformations.rotation_matrix(0.3, [1, 2, 3])
    if name == "cube":
        m = trimesh.creation.box((1, 1, 1))
    elif name == "box":
        m = trimesh.creation.box((2, 1, 0.5))
    else:  # an L-bracket: two plates at a right angle, one part each
        plates = [trimesh.creation.box((2, 0.4, 1), trimesh.transformations.translation_matrix((1, 0.2, 0.5))),
                  trimesh.creation.box((0.4, 2, 1), trimesh.transformations.translation_matrix((0.2, 1.0, 0.5)))]  # fmt: skip
        m = trimesh.util.concatenate(plates)
    # the parts are given (this tests describe, not decompose: the decomposition of a
    # 28-face L-bracket is one part or two plates depending on its patch count)
    labels = np.repeat(np.arange(len(m.faces) // 12, dtype=np.int32), 12)
    m.apply_transform(turn)
    mesh = Mesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))
    return mesh, turn[:3, :3].T, Decomposition(labels, int(labels.max()) + 1)


@pytest.mark.parametrize("name", ["cube", "box", "L-bracket"])
def test_man_made_parts_get_square_face_aligned_rings(name):
    from gltf_thumbs.gltf import codec

    mesh, faces, parts = _boxes(name)
    d = codec.roundtrip(describe(mesh, parts))  # as the glb stores it
    for part in d.parts:
        # face-aligned: each axis of the frame is one of the model's face directions
        np.testing.assert_allclose(np.abs(faces @ part.rotation).max(axis=0), 1.0, atol=1e-6)
        # square: the rings of the slices that hold the part's full cross-section
        full = (part.radii > 0.9 * part.radii.max(axis=0)).all(axis=1)
        assert part.exponents is not None and full.sum() >= 0.5 * part.n_slices
        assert (part.exponents[full] >= 12).all(), part.exponents
    off = describe(mesh, parts, DescribeOptions(flat_share=2.0))
    assert all(p.exponents is None for p in off.parts)


def test_a_block_with_a_slanted_fin_keeps_its_faces_frame():
    """A bar with a thin fin at 45 degrees at one end: its minimum-volume box
    tilts by 7.6 degrees, on which only a quarter of the area lies; the frame
    of its faces holds 93% and is the bar's."""
    import trimesh

    tf = trimesh.transformations
    fin = trimesh.creation.box((1.6, 0.05, 1.0))
    fin.apply_transform(tf.rotation_matrix(np.radians(45), [0, 0, 1]))
    fin.apply_translation([3 + 0.34, 0.5 + 0.34, 0])
    m = trimesh.util.concatenate([trimesh.creation.box((6, 1, 2.5)), fin])
    turn = tf.rotation_matrix(0.3, [1, 2, 3])
    m.apply_transform(turn)
    mesh = Mesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))
    [part] = describe(mesh, one_part(mesh.vertices, mesh.faces)).parts
    assert part.exponents is not None  # man-made
    bar = turn[:3, :3]  # columns: the bar's axes, length 6, 2.5, 1
    np.testing.assert_allclose(np.abs(bar.T @ part.rotation), np.eye(3)[[0, 2, 1]].T, atol=1e-6)


def _slanted_tube(height: float, slope: float, n: int = 48, rows: int = 20):
    """An open tube of radius 1 along z, its top end cut at ``slope`` (a limb
    cut off obliquely at its attachment)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    s = np.linspace(0, 1, rows + 1)[:, None]
    v = np.stack([np.broadcast_to(np.cos(t), (rows + 1, n)), np.broadcast_to(np.sin(t), (rows + 1, n)),
                  s * (height + slope * np.cos(t))], axis=2).reshape(-1, 3)  # fmt: skip
    a = (np.arange(rows)[:, None] * n + np.arange(n)).ravel()
    b = (np.arange(rows)[:, None] * n + (np.arange(n) + 1) % n).ravel()
    f = np.concatenate([np.stack([a, b, b + n], 1), np.stack([a, b + n, a + n], 1)])
    return v, f


def test_an_obliquely_cut_tube_is_sliced_along_its_axis():
    """PCA's axes of a tube cut at 45 degrees tilt by about 37 degrees; the
    faces' normals are square to the tube's axis, and its slices are circles."""
    import trimesh

    v, f = _slanted_tube(2.0, 1.0)
    turn = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3]
    mesh = Mesh(v @ turn.T, f)
    off = {}
    for axis in ("best", "principal"):
        [part] = describe(mesh, one_part(v, f), DescribeOptions(axis=axis)).parts
        off[axis] = np.degrees(np.arccos(min(1.0, abs(part.rotation[:, 0] @ turn[:, 2]))))
    assert off["best"] < 1.0 and off["principal"] > 10.0, off
    from gltf_thumbs.errors import InputError

    with pytest.raises(InputError, match="unknown axis"):
        describe(mesh, one_part(v, f), DescribeOptions(axis="sideways"))


def test_curved_parts_stay_ellipses():
    v, f = elliptic_cylinder(2.0, 1.0, 10.0)
    d = describe(Mesh(v, f), Decomposition(np.zeros(len(f), np.int32), 1))
    assert d.parts[0].exponents is None


def test_cube_thumbnail_reaches_its_corners(tmp_path):
    """The baked rings of a cube's LOD: on the cube's faces, with a vertex at each corner."""
    import jsonschema
    from helpers import assert_valid, write_obj

    from gltf_thumbs.gltf.glb import read_glb
    from gltf_thumbs.pipeline import convert, regenerate

    mesh, faces, _ = _boxes("cube")
    out = tmp_path / "cube.glb"
    r = convert(write_obj(tmp_path / "cube.obj", mesh.vertices, mesh.faces), out, lods=(7,))
    again = regenerate(out, tmp_path / "again.glb", lods=(7,))  # the exponents are stored
    assert again.glb == r.glb
    assert_valid(out)
    extras = read_glb(out).gltf["extras"]["gltf_thumbs"]
    assert "exponents" in extras
    jsonschema.validate(extras, {**_schema(), "$ref": "#/$defs/parts"})
    [(_, pos, _, strip)] = r.geometry.lod(7)
    local = np.abs((pos[np.unique(strip)] - mesh.vertices.mean(axis=0)) @ faces.T)  # cube frame
    assert local.max() < 0.52  # nothing far outside the cube (half-size 0.5)
    on_face = local.max(axis=1)
    assert np.median(on_face) > 0.48
    corners = (local > 0.47).all(axis=1)
    assert corners.sum() >= 8


def _schema() -> dict:
    import json
    from importlib import resources

    path = resources.files("gltf_thumbs").joinpath("gltf/schema/gltf_thumbs-3.0.0.schema.json")
    return json.loads(path.read_text())


@pytest.mark.parametrize("height", [1.4, 1.6, 1.8])
def test_a_hollow_mug_is_sliced_along_its_axis(height):
    """A mug about as tall as wide: scored by the slices' outlines, its inner
    wall is no error, and it is sliced along its axis (the slices are rings);
    scored by every sample ("all", before), the inner wall made slicing across
    look better and the mug became a sideways barrel (PSB 22, psb-train 24)."""
    import trimesh

    wall = trimesh.creation.annulus(r_min=0.88, r_max=1.0, height=height, sections=48)
    base = trimesh.creation.cylinder(radius=0.88, height=0.1, sections=48)
    base.apply_translation([0, 0, -height / 2 + 0.05])
    mug = trimesh.util.concatenate([wall, base])
    rng = np.random.default_rng(5)
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    rot *= np.sign(np.linalg.det(rot))
    v, f = np.asarray(mug.vertices) @ rot.T, np.asarray(mug.faces)

    def along_axis(score):
        d = describe(Mesh(v, f), one_part(v, f), DescribeOptions(axis_score=score))
        return abs(float(d.parts[0].rotation[:, 0] @ rot[:, 2]))

    assert along_axis("outline") > 0.95
    assert along_axis("all") < 0.5  # across the mug
