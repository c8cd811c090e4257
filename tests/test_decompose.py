"""Decomposition on generated shapes whose parts are known, on bad input, and
on the hard corpus models (skipped when ../shared/corpus is absent).

The shapes are unions of spheres, capsules and tori, meshed from their signed
distance with naive surface nets (tests/meshes.py), so each is one closed
piece with its parts joined the way a modeller's would be.
"""

from __future__ import annotations

import numpy as np
import pytest
from bench_decompose import rand_index_error, shuffled  # bench/ is on pytest's pythonpath
from helpers import CORPUS  # ../shared/corpus or $GLTF_THUMBS_CORPUS
from meshes import sd_capsule, sd_sphere, sd_torus_xz, surface_nets

from gltf_thumbs.errors import InputError
from gltf_thumbs.options import DecomposeOptions
from gltf_thumbs.stages.decompose.core import decompose
from gltf_thumbs.types import Decomposition, Mesh

# ---------------------------------------------------------------------------
# shapes


def body_with_limbs():
    """Sphere body and four limbs of radius 0.35, 0.25, 0.16, 0.16."""
    parts = [
        lambda p: sd_sphere(p, (0, 0, 0), 1.0),
        lambda p: sd_capsule(p, (0, 0, 0.5), (0, 0, 2.4), 0.35),
        lambda p: sd_capsule(p, (0.5, 0, 0), (2.4, 0, 0), 0.25),
        lambda p: sd_capsule(p, (-0.5, 0, 0), (-2.2, 0, 0), 0.16),
        lambda p: sd_capsule(p, (0, 0.5, -0.3), (0, 2.1, -0.9), 0.16),
    ]
    return surface_nets(parts, (-2.6, -1.2, -1.4), (2.8, 2.5, 2.9), 0.06)


def u_tube():
    """A U-shaped tube: two arms and a half-ring bottom, radius 0.15."""
    k = 10
    ang = np.linspace(np.pi, 2 * np.pi, k + 1)
    pts = [(1.0 * np.cos(a), 0.0, 1.0 * np.sin(a)) for a in ang]
    parts = [lambda p, a=pts[i], b=pts[i + 1]: sd_capsule(p, a, b, 0.15) for i in range(k)]
    parts += [
        lambda p: sd_capsule(p, (-1, 0, 0), (-1, 0, 2.0), 0.15),
        lambda p: sd_capsule(p, (1, 0, 0), (1, 0, 2.0), 0.15),
    ]
    return surface_nets(parts, (-1.3, -0.3, -1.3), (1.3, 0.3, 2.3), 0.04)


def u_ribbon(n: int = 120, m: int = 8, width: float = 0.3):
    """An open strip bent along u_tube's centreline (a sheet, not a tube):
    (vertices, faces)."""
    s = np.linspace(0, 1, n) * (4.0 + np.pi)
    ang = np.pi + np.clip(s - 2.0, 0, np.pi)
    x = np.where(s < 2.0, -1.0, np.where(s > 2.0 + np.pi, 1.0, np.cos(ang)))
    z = np.where(s < 2.0, 2.0 - s, np.where(s > 2.0 + np.pi, s - 2.0 - np.pi, np.sin(ang)))
    y = np.linspace(-width / 2, width / 2, m)
    v = np.stack([np.repeat(x, m), np.tile(y, n), np.repeat(z, m)], axis=1)
    p = (np.arange(n - 1)[:, None] * m + np.arange(m - 1)).ravel()
    f = np.concatenate([np.stack([p, p + m, p + 1], 1), np.stack([p + 1, p + m, p + m + 1], 1)])
    return v, f


def mug():
    """A fat cylinder-like body with a ring handle through which one can see."""
    parts = [
        lambda p: sd_capsule(p, (0, 0, -0.4), (0, 0, 0.4), 0.75),
        lambda p: sd_torus_xz(p, (1.05, 0, 0), 0.5, 0.1),
    ]
    v, f, owner = surface_nets(parts, (-0.9, -0.9, -1.3), (1.75, 0.9, 1.3), 0.035)
    return v, f, owner


def check_contract(mesh: Mesh, d: Decomposition):
    lab = d.face_labels
    assert isinstance(d, Decomposition)
    assert lab.dtype == np.int32 and lab.shape == (len(mesh.faces),)
    assert d.n_parts >= 1
    assert set(np.unique(lab).tolist()) == set(range(d.n_parts))
    v, f = mesh.vertices, mesh.faces
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = np.linalg.norm(cr, axis=1) / 2
    pa = np.bincount(lab, weights=area, minlength=d.n_parts)
    assert np.all(np.diff(pa[1:]) <= 1e-9 * pa.sum()), "parts 1.. by decreasing area"


def part_purity(labels, owner, k):
    """Share of the faces of known part k that fall in its majority label, and that label."""
    lab = labels[owner == k]
    c = np.bincount(lab)
    return c.max() / c.sum(), int(c.argmax())


# ---------------------------------------------------------------------------
# known parts


def test_body_with_limbs_of_different_thickness():
    v, f, owner = body_with_limbs()
    mesh = Mesh(v, f, "limbs")
    d = decompose(mesh)
    check_contract(mesh, d)
    assert rand_index_error(d.face_labels, owner) < 0.08
    body_share, body_label = part_purity(d.face_labels, owner, 0)
    assert body_label == 0 and body_share > 0.85
    limb_labels = set()
    for k in range(1, 5):
        share, label = part_purity(d.face_labels, owner, k)
        assert share > 0.8, f"limb {k}"
        assert label != 0, f"limb {k} melted into the body"
        limb_labels.add(label)
    assert len(limb_labels) == 4, "each limb is its own part"


def wrong_area(mesh: Mesh, labels: np.ndarray, owner: np.ndarray) -> float:
    """Share of the area on faces whose label is not their known part's majority label."""
    v, f = mesh.vertices, mesh.faces
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    wrong = 0.0
    for k in np.unique(owner):
        mine = owner == k
        wrong += area[mine & (labels != np.bincount(labels[mine]).argmax())].sum()
    return wrong / area.sum()


@pytest.mark.parametrize(
    "shape, most", [("body_with_limbs", 0.01), ("table_with_eight_legs", 0.002)]
)
def test_boundaries_lie_on_the_creases(shape, most):
    """The minimum cut of boundary.py moves each boundary from the patch
    borders onto the crease where a limb or a leg meets the body: faces on
    the wrong side of it hold 0.4% / 0.02% of the area here, 2.4% / 0.5%
    with boundary_rings=0 (boundaries on patch borders)."""
    v, f, owner = globals()[shape]()
    mesh = Mesh(v, f, shape)
    d = decompose(mesh)
    check_contract(mesh, d)
    assert wrong_area(mesh, d.face_labels, owner) < most
    off = decompose(mesh, DecomposeOptions(boundary_rings=0))
    assert wrong_area(mesh, off.face_labels, owner) > 2 * most


def sd_round_cone(p, a, b, ra, rb):
    """A tube from a (radius ra) to b (radius rb), radius linear along it."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1) - (ra + (rb - ra) * t)


def tentacles():
    """A sphere and five tentacles tapering from radius 0.25 to 0.08."""
    parts = [lambda p: sd_sphere(p, (0, 0, 0), 0.7)]
    for k in range(5):
        a = 2 * np.pi * k / 5
        d = np.array([np.cos(a), np.sin(a), -0.3])
        d /= np.linalg.norm(d)
        parts.append(lambda p, d=d: sd_round_cone(p, 0.4 * d, 2.6 * d, 0.25, 0.08))
    return surface_nets(parts, (-3.2, -3.2, -2.3), (3.2, 3.2, 0.8), 0.045)


def test_tapered_tentacles_are_one_part_each():
    """The third pass joins a tentacle cut across where it thins (no crease
    there): without it (tube_conc=0) one of these tentacles comes in two."""
    v, f, owner = tentacles()
    mesh = Mesh(v, f, "tentacles")
    d = decompose(mesh)
    check_contract(mesh, d)
    assert d.n_parts <= 7  # the body and five tentacles, and at most one small extra part
    labels = set()
    for k in range(1, 6):
        share, label = part_purity(d.face_labels, owner, k)
        assert share > 0.9 and label != 0, f"tentacle {k}"
        labels.add(label)
    assert len(labels) == 5
    off = decompose(mesh, DecomposeOptions(tube_conc=0.0))
    assert min(part_purity(off.face_labels, owner, k)[0] for k in range(1, 6)) < 0.8


def sd_box(p, c, h):
    q = np.abs(p - np.asarray(c, float)) - np.asarray(h, float)
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def table_with_eight_legs():
    """A thin slab with eight thin legs under it (the PSB table 142's
    layout): each leg meets the slab at a sharp concave crease."""
    parts = [lambda p: sd_box(p, (0, 0, 0), (1.8, 0.7, 0.05))]
    for x in np.linspace(-1.6, 1.6, 4):
        for y in (-0.5, 0.5):
            parts.append(lambda p, x=x, y=y: sd_capsule(p, (x, y, 0), (x, y, -0.6), 0.05))
    return surface_nets(parts, (-1.9, -0.8, -0.75), (1.9, 0.8, 0.15), 0.03)


def test_patches_do_not_straddle_a_leg_joint():
    """With split_tau (the default 0.08), patches that straddle the crease
    where a leg meets the table top are split along it, so every leg is its
    own part up to the joint; without the split (split_tau=0) the patches
    across the joints give a ring of each leg to the top, or of the top to
    the leg."""
    v, f, owner = table_with_eight_legs()
    mesh = Mesh(v, f, "table")
    d = decompose(mesh)
    check_contract(mesh, d)
    legs = [part_purity(d.face_labels, owner, k) for k in range(1, 9)]
    assert all(share > 0.9 and label != 0 for share, label in legs), legs
    assert len({label for _, label in legs}) == 8
    # (without the split, at the fitted settings, the legs are 93-100% pure:
    # the patches are smaller than when the split was measured to be needed)


@pytest.mark.xfail(
    strict=True,
    reason="with the defaults fitted on psb-train (bench/fit_decompose.py) the first pass"
    " cuts this low-poly body in two and the second pass joins two legs to each half;"
    " the converter's run of the same model through an OBJ file (golden/quadruped_*)"
    " keeps the four legs apart (docs/decisions/decompose.md, issue 14)",
)
def test_low_poly_legs_are_not_swallowed():
    """A low-poly quadruped (a union of 32-sided cylinders, faces as long as
    the body): its long faces are split before the patches are laid out, so
    each leg is its own part; without that (refine_edge=0) the body took
    three of the four legs."""
    import render_models

    v, f = render_models.quadruped_source()
    cyls = [c for cs in render_models.figure_lods()[7] for c in cs]
    cen = v[f].mean(axis=1)

    def dist(c):
        a, b = np.asarray(c.a), np.asarray(c.b)
        t = np.clip(((cen - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        return np.linalg.norm(cen - a - t[:, None] * (b - a), axis=1) - (c.r0 + (c.r1 - c.r0) * t)

    owner = np.argmin([dist(c) for c in cyls], axis=0)  # 0 body, 2..5 legs
    mesh = Mesh(v, f, "quadruped")
    d = decompose(mesh)
    check_contract(mesh, d)
    assert d.info["refined_faces"] > len(f)
    legs = [part_purity(d.face_labels, owner, k) for k in range(2, 6)]
    assert all(share > 0.9 and label != 0 for share, label in legs), legs
    assert len({label for _, label in legs}) == 4
    off = decompose(mesh, DecomposeOptions(refine_edge=0.0))
    assert sum(part_purity(off.face_labels, owner, k)[1] == 0 for k in range(2, 6)) >= 2


def test_refine_is_conforming():
    """Edge splitting keeps a closed mesh closed (every edge in two faces),
    keeps the area and the winding, and leaves no edge longer than h."""
    from gltf_thumbs.stages.decompose.refine import refine

    v = np.array([[0, 0, 0], [4, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    h = 0.3
    v2, f2, parent = refine(v, f, h, 100000)

    def areas(v, f):
        return np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]) / 2

    a0, a2 = areas(v, f), areas(v2, f2)
    for i in range(len(f)):  # same area vector (size and orientation) per face
        assert np.allclose(a2[parent == i].sum(axis=0), a0[i])
    e = np.sort(np.stack([f2, f2[:, [1, 2, 0]]], axis=2).reshape(-1, 2), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    assert (count == 2).all()
    assert np.linalg.norm(v2[e[:, 0]] - v2[e[:, 1]], axis=1).max() <= h
    assert refine(v, f, 10.0, 100000) is None
    capped = refine(v, f, h, 200)
    assert capped is not None and len(capped[1]) <= 200


def test_bent_tube_is_split_into_nearly_straight_parts():
    v, f, _ = u_tube()
    mesh = Mesh(v, f, "u-tube")
    d = decompose(mesh)
    check_contract(mesh, d)
    assert 2 <= d.n_parts <= 8
    cen = v[f].mean(axis=1)
    for k in range(d.n_parts):
        x = cen[d.face_labels == k]
        x = x - x.mean(axis=0)
        s = np.linalg.svd(x, compute_uv=False)
        # a straight run: spread along the first axis dominates
        assert s[1] / s[0] < 0.6, f"part {k} bends ({s[1] / s[0]:.2f})"
    # the bent-part split alone: with merging forced to one region, the U
    # comes out whole without the split and in straight runs with it
    whole = dict(merge_cost=1e9, adaptive=1e9, part_logit=(100.0, 0.0, 0.0, 0.0))
    one = decompose(mesh, DecomposeOptions(bend_tol=0.0, **whole))
    assert one.n_parts == 1
    cut = decompose(mesh, DecomposeOptions(**whole))
    assert cut.n_parts >= 2 and cut.info["bend_cuts"] >= 1
    for k in range(cut.n_parts):
        x = cen[cut.face_labels == k]
        s = np.linalg.svd(x - x.mean(axis=0), compute_uv=False)
        assert s[1] / s[0] < 0.6, f"bend-split part {k} bends ({s[1] / s[0]:.2f})"


def test_bent_sheet_is_not_cut_as_a_tube():
    """A strip bent into a U (a draped torso's strip, half a limb cut along
    its length) is no tube: its rings face one way (bend_max_facing), so the
    bent-part split leaves it whole; without that test it is cut."""
    v, f = u_ribbon()
    mesh = Mesh(v, f, "u-ribbon")
    whole = dict(merge_cost=1e9, adaptive=1e9, part_logit=(100.0, 0.0, 0.0, 0.0))
    d = decompose(mesh, DecomposeOptions(**whole))
    check_contract(mesh, d)
    assert d.n_parts == 1 and d.info["bend_cuts"] == 0
    cut = decompose(mesh, DecomposeOptions(bend_max_facing=1.0, **whole))
    assert cut.info["bend_cuts"] >= 1


def test_two_separate_pieces():
    a = surface_nets([lambda p: sd_sphere(p, (0, 0, 0), 1.0)], (-1.2,) * 3, (1.2,) * 3, 0.08)
    b = surface_nets([lambda p: sd_sphere(p, (3, 0, 0), 0.8)], (1.9, -1, -1), (4.1, 1, 1), 0.08)
    v = np.vstack([a[0], b[0]])
    f = np.vstack([a[1], b[1] + len(a[0])])
    truth = np.r_[np.zeros(len(a[1]), int), np.ones(len(b[1]), int)]
    mesh = Mesh(v, f, "two")
    d = decompose(mesh)
    check_contract(mesh, d)
    assert d.n_parts == 2
    assert rand_index_error(d.face_labels, truth) == 0
    assert np.all(d.face_labels[truth == 0] == 0), "the larger piece is the main body"


def test_shape_with_a_hole_through_it():
    v, f, owner = mug()
    mesh = Mesh(v, f, "mug")
    d = decompose(mesh)
    check_contract(mesh, d)
    body_share, body_label = part_purity(d.face_labels, owner, 0)
    assert body_label == 0 and body_share > 0.85
    share, label = part_purity(d.face_labels, owner, 1)
    assert label != 0 and share > 0.6, "the handle is a part of its own"
    assert d.n_parts <= 6


def test_deterministic():
    v, f, _ = body_with_limbs()
    mesh = Mesh(v, f)
    a, b = decompose(mesh), decompose(mesh)
    assert np.array_equal(a.face_labels, b.face_labels)


def test_mixed_winding_is_made_consistent():
    v, f, _ = body_with_limbs()
    rng = np.random.default_rng(0)
    flip = rng.random(len(f)) < 0.5
    mixed = f.copy()
    mixed[flip] = mixed[flip][:, ::-1]
    a, b = decompose(Mesh(v, f)), decompose(Mesh(v, mixed))
    assert rand_index_error(a.face_labels, b.face_labels) < 0.01


def assert_order_free(mesh: Mesh, seeds=(0, 1)):
    """Faces keep their order in the output, and the parts do not depend on
    the order of the faces or of the vertices (issue 14: RI <= 0.005)."""
    base = decompose(mesh).face_labels
    for seed in seeds:
        m2, pf = shuffled(mesh, seed)
        lab = decompose(m2).face_labels
        assert rand_index_error(base[pf], lab) <= 0.005, f"shuffle {seed}"


def test_face_order_does_not_matter():
    v, f, _ = body_with_limbs()
    assert_order_free(Mesh(v, f, "limbs"))
    v, f, _ = tentacles()
    assert_order_free(Mesh(v, f, "tentacles"))


def test_face_order_does_not_matter_on_a_low_poly_model():
    """The refined path too (long edges split before the patches)."""
    import render_models

    v, f = render_models.quadruped_source()
    assert_order_free(Mesh(v, f, "quadruped"), seeds=(0,))


@pytest.mark.skipif(
    not (CORPUS / "psb").exists(), reason=f"corpus not found at {CORPUS} (set GLTF_THUMBS_CORPUS)"
)
@pytest.mark.parametrize("model", ["202", "381"])
def test_face_order_does_not_matter_on_psb(model):
    """The two models whose parts moved most with a shuffle (RI 0.36, 0.38)."""
    from gltf_thumbs.stages.load import load_mesh

    assert_order_free(load_mesh(CORPUS / f"psb/off/{model}.off"), seeds=(0,))


# ---------------------------------------------------------------------------
# bad and odd input


def tetra():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


@pytest.mark.parametrize(
    "v, f, why",
    [
        (np.zeros((0, 3)), np.zeros((0, 3), int), "no faces"),
        (np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), np.array([[0, 1, 2]]), "degenerate"),
        (np.array([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0.0]]), np.array([[0, 1, 2]]), "non-finite"),
        (np.zeros((3, 3)), np.array([[0, 1, 2]]), "zero extent"),
        (np.eye(3), np.array([[0, 1, 5]]), "out of range"),
        (np.eye(3), np.array([0, 1, 2]), "wrong shape"),
    ],
)
def test_bad_input_is_an_input_error(v, f, why):
    with pytest.raises(InputError) as e:
        decompose(Mesh(np.asarray(v, float), np.asarray(f), "bad.obj"))
    assert e.value.path == "bad.obj" and "\n" not in e.value.reason


def odd_meshes():
    v, f = tetra()
    yield "tetrahedron", v, f
    yield "one triangle", v[:3], f[:1]
    yield (
        "flat square",
        np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]]),
        np.array([[0, 1, 2], [0, 2, 3]]),
    )
    # non-manifold: three triangles on one edge, plus a duplicate face
    nv = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1.0]])
    yield "non-manifold", nv, np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 1, 4]])
    # open: the upper half of the limbs shape
    lv, lf, _ = body_with_limbs()
    up = lv[lf].mean(axis=1)[:, 2] > 0.3
    yield "open", lv, lf[up]
    # degenerate faces mixed in (zero area, repeated index)
    bad = np.array([[0, 0, 1], [5, 5, 5], [1, 2, 1]])
    yield "with degenerate faces", lv, np.vstack([lf[:100], bad, lf[100:]])
    # inward-wound
    yield "inside out", lv, lf[:, ::-1]
    # many tiny pieces around one big one
    rng = np.random.default_rng(3)
    vs, fs, off = [lv], [lf], len(lv)
    for _ in range(150):
        t, tf = tetra()
        vs.append(t * 0.01 + rng.uniform(-3, 3, 3))
        fs.append(tf + off)
        off += 4
    yield "tiny pieces", np.vstack(vs), np.vstack(fs)
    # many pieces of equal size
    vs, fs, off = [], [], 0
    for i in range(120):
        t, tf = tetra()
        vs.append(t + [2 * (i % 11), 2 * (i // 11), 0])
        fs.append(tf + off)
        off += 4
    yield "120 equal pieces", np.vstack(vs).astype(float), np.vstack(fs)
    # unreferenced and duplicate vertices
    yield (
        "duplicate vertices",
        np.vstack([lv, lv]),
        np.vstack([lf[: len(lf) // 2], lf[len(lf) // 2 :] + len(lv)]),
    )


@pytest.mark.parametrize(
    "name, v, f", list(odd_meshes()), ids=lambda x: x if isinstance(x, str) else ""
)
def test_odd_but_valid_input(name, v, f):
    mesh = Mesh(np.asarray(v, float), np.asarray(f, np.int64), name)
    d = decompose(mesh)
    check_contract(mesh, d)
    assert d.n_parts <= DecomposeOptions().max_parts


def test_max_parts_caps_the_count():
    v, f, _ = body_with_limbs()
    d = decompose(Mesh(v, f), DecomposeOptions(max_parts=2))
    assert d.n_parts <= 2


# ---------------------------------------------------------------------------
# the corpus's hard models


@pytest.mark.skipif(
    not CORPUS.exists(), reason=f"corpus not found at {CORPUS} (set GLTF_THUMBS_CORPUS)"
)
@pytest.mark.parametrize("name", ["truck.obj", "woody.obj", "teapot.obj", "ogre.obj", "beast.obj"])
@pytest.mark.corpus
def test_hard_corpus_models(name):
    import trimesh

    tm = trimesh.load(str(CORPUS / "misc" / name), force="mesh", process=False)
    mesh = Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64), name)
    try:
        d = decompose(mesh)
    except InputError as e:  # a clear one-line refusal is acceptable
        assert "\n" not in e.reason
        return
    check_contract(mesh, d)
    assert d.n_parts <= DecomposeOptions().max_parts


@pytest.mark.skipif(
    not CORPUS.exists(), reason=f"corpus not found at {CORPUS} (set GLTF_THUMBS_CORPUS)"
)
@pytest.mark.corpus
def test_psb_model_against_humans():
    """One benchmark model stays near the measured score (see bench_decompose.py)."""
    import trimesh

    tm = trimesh.load(str(CORPUS / "psb/off/121.off"), force="mesh", process=False)
    mesh = Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64), "121.off")
    d = decompose(mesh)
    segs = sorted((CORPUS / "psb/seg/121").glob("*.seg"))
    err = np.mean([rand_index_error(d.face_labels, np.loadtxt(s, dtype=int)) for s in segs])
    assert err < 0.08


def test_a_double_sided_sheet_is_decomposed_as_one_sheet():
    """Every face drawn twice, back to back (a double-sided export): the twins
    are kept once, so the parts are those of the single-sided mesh, and each
    twin gets its face's label."""
    import trimesh

    box = trimesh.creation.box(extents=(3.0, 1.0, 0.5))
    limb = trimesh.creation.cylinder(radius=0.2, height=2.0, sections=16)
    limb.apply_translation([0, 0, 1.2])
    one = trimesh.util.concatenate([box, limb])
    v, f = np.asarray(one.vertices), np.asarray(one.faces)
    twice = np.vstack([f, f[:, ::-1]])
    single = decompose(Mesh(v, f))
    double = decompose(Mesh(v, twice))
    assert double.n_parts == single.n_parts
    lab = double.face_labels
    assert np.array_equal(lab[: len(f)], lab[len(f) :])
    assert rand_index_error(lab[: len(f)], single.face_labels) == 0
