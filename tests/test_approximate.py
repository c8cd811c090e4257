"""Approximation: no part is lost, strict budgets are limits, LODs nest, the error falls."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gltf_thumbs.errors import InputError
from gltf_thumbs.gltf import codec
from gltf_thumbs.options import ApproximateOptions
from gltf_thumbs.stages.approximate import (
    approximate,
    ellipse_perimeter,
    hidden_parts,
    significant_parts,
    slice_errors,
    split_errors,
)
from gltf_thumbs.stages.decompose.core import decompose
from gltf_thumbs.stages.describe import describe
from gltf_thumbs.stages.load import load_mesh
from gltf_thumbs.types import Part, PartsDescriptor


@pytest.fixture(scope="module")
def figure_descriptor(figure_obj):
    mesh = load_mesh(figure_obj)
    return codec.roundtrip(describe(mesh, decompose(mesh)))


def test_strict_budget_is_a_limit(figure_descriptor):
    n_parts = len(figure_descriptor.parts)
    strict = ApproximateOptions(strict_budget=True)
    for budget in [1, 2, 3, n_parts - 1, n_parts, n_parts + 1, 7, 20, 50, 100]:
        t = approximate(figure_descriptor, budget, strict)
        assert len(t.cylinders) <= budget
        assert 0 in t.parts_kept
        assert 1 <= len(t.parts_kept) <= min(budget, n_parts)
        volume = approximate(figure_descriptor, budget, replace(strict, keep="volume"))
        assert len(volume.parts_kept) == min(budget, n_parts)
        assert sorted(t.parts_kept + t.parts_dropped) == list(range(n_parts))
        _assert_covered(figure_descriptor, t)


def test_no_part_is_lost(figure_descriptor):
    """By default every significant part has a d-cylinder; the budget spends the rest."""
    n_parts = len(figure_descriptor.parts)
    significant = significant_parts(figure_descriptor, ApproximateOptions().min_part_area)
    assert len(significant) == n_parts  # the decomposition keeps no part below its rule
    for budget in [1, 2, 3, n_parts - 1, n_parts, n_parts + 1, 7, 20, 50]:
        t = approximate(figure_descriptor, budget)
        assert t.parts_kept == tuple(range(n_parts)) and t.parts_dropped == ()
        assert len(t.cylinders) == max(budget, n_parts)
        _assert_covered(figure_descriptor, t)


def test_parts_below_the_rule_follow_the_budget():
    body = tube(-5, 10, 2.0)
    arm = tube(2, 6, 0.4, axis=1)
    speck = replace(tube(-1, 1, 0.1, axis=2), area=0.001)  # 0.05% of the area
    d = PartsDescriptor((body, arm, speck), np.array([[-5.0, -2, -2], [5, 8, 2]]), 0)
    assert significant_parts(d, 0.0075) == [0, 1]
    t = approximate(d, 1)
    assert t.parts_kept == (0, 1) and t.parts_dropped == (2,) and len(t.cylinders) == 2
    assert approximate(d, 3).parts_kept == (0, 1, 2)


def _assert_covered(descriptor, t):
    """Every kept part is covered slice by slice, once."""
    for p in t.parts_kept:
        spans = [(c.first, c.last) for c in t.cylinders if c.part == p]
        assert spans[0][0] == 0 and spans[-1][1] == descriptor.parts[p].n_slices - 1
        assert all(a[1] == b[0] for a, b in zip(spans, spans[1:]))


def test_dropped_parts_are_the_smallest(figure_descriptor):
    from gltf_thumbs.stages.approximate import part_volume

    n = len(figure_descriptor.parts)
    t = approximate(figure_descriptor, n - 2, ApproximateOptions(keep="volume", strict_budget=True))
    vol = [part_volume(p) for p in figure_descriptor.parts]
    assert max(vol[p] for p in t.parts_dropped) <= min(vol[p] for p in t.parts_kept if p != 0)


def test_lods_nest_and_error_falls(figure_descriptor):
    errors = []
    previous = None
    for budget in [10, 20, 35, 50]:
        t = approximate(figure_descriptor, budget)
        cuts = {(c.part, c.first) for c in t.cylinders}
        if previous is not None:
            assert previous <= cuts
        previous = cuts
        errors.append(t.error)
    assert errors == sorted(errors, reverse=True) and errors[-1] < 0.5 * errors[0]


def test_weights_change_the_choice(figure_descriptor):
    a = approximate(figure_descriptor, 20, ApproximateOptions(weights=(1, 0, 0)))
    b = approximate(figure_descriptor, 20, ApproximateOptions(weights=(0, 1, 0)))
    assert [(c.part, c.first) for c in a.cylinders] != [(c.part, c.first) for c in b.cylinders]


@pytest.mark.parametrize("bad", [0, -1])
def test_bad_budget(figure_descriptor, bad):
    with pytest.raises(InputError):
        approximate(figure_descriptor, bad)


def test_straight_cylinder_has_no_error():
    from gltf_thumbs.types import Part

    n = 20
    part = Part(
        np.eye(3),
        np.zeros(3),
        0.0,
        1.0,
        np.zeros((n, 2)),
        np.tile([2.0, 1.0], (n, 1)),
        np.zeros(n, bool),
        1.0,
        100,
    )
    contrib, per = slice_errors(part, 0, n - 1, 10.0, np.ones(3) / 3)
    assert np.allclose(per, 0)
    # a bend in the skeleton shows up as location error in the middle
    part2 = Part(
        np.eye(3),
        np.zeros(3),
        0.0,
        1.0,
        np.column_stack([np.sin(np.linspace(0, np.pi, n)), np.zeros(n)]),
        np.tile([2.0, 1.0], (n, 1)),
        np.zeros(n, bool),
        1.0,
        100,
    )
    _, per2 = slice_errors(part2, 0, n - 1, 10.0, np.array([0, 1.0, 0]))
    assert np.argmax(per2) in (9, 10)


def test_ellipse_perimeter():
    assert ellipse_perimeter(np.array([[1.0, 1.0]]))[0] == pytest.approx(2 * np.pi)
    assert ellipse_perimeter(np.array([[2.0, 1.0]]))[0] == pytest.approx(9.6884482, rel=1e-6)


def tube(x0, length, radius, center=(0.0, 0.0, 0.0), axis=0, n=16, radii=None):
    """A straight circular part of ``n`` slices along source axis ``axis``."""
    rot = np.eye(3)[:, [axis, (axis + 1) % 3, (axis + 2) % 3]]
    r = np.tile([radius, radius], (n, 1)) if radii is None else np.asarray(radii, float)
    return Part(rot, np.asarray(center, float), x0, length / n, np.zeros((n, 2)), r,
                np.zeros(n, bool), 1.0, 100)  # fmt: skip


def test_silhouette_keeps_what_shows_not_what_is_big():
    body = tube(-5, 10, 2.0)  # along x, radius 2
    hidden = tube(-4, 8, 1.5)  # inside the body: big, but adds no silhouette
    arm = tube(2, 6, 0.4, axis=1)  # sticks out along y: small, but shows
    d = PartsDescriptor((body, hidden, arm), np.array([[-5.0, -2, -2], [5, 8, 2]]), 0)
    strict = ApproximateOptions(strict_budget=True)
    assert approximate(d, 2, replace(strict, keep="volume")).parts_kept == (0, 1)
    assert approximate(d, 2, replace(strict, keep="silhouette", keep_min=0)).parts_kept == (0, 2)
    # a part adding less than keep_min of the silhouette is not worth a
    # cylinder: the budget splits the body instead
    t = approximate(d, 2, replace(strict, keep="silhouette", keep_min=0.5))
    assert t.parts_kept == (0,) and t.parts_dropped == (1, 2)


def test_split_errors_are_the_two_halves():
    n = 30
    x = np.linspace(0, 1, n)
    radii = np.column_stack([1 + np.where(x < 0.7, 0.0, 3 * (x - 0.7)), 1 + x])
    part = tube(0, 10, 1.0, n=n, radii=radii)
    w = np.ones(3) / 3
    pair = split_errors(part, 3, n - 1, 2, 10.0, w)
    loop = [slice_errors(part, 3, c, 10.0, w)[0].sum() + slice_errors(part, c, n - 1, 10.0, w)[0].sum()
            for c in range(5, n - 2)]  # fmt: skip
    np.testing.assert_allclose(pair, loop, rtol=1e-12, atol=1e-15)
    # superellipse slices (a box turning round): the exponent is interpolated
    # like the radii, and the area term sees it
    boxy = replace(part, exponents=np.where(x < 0.5, 40.0, 2.0))
    pair = split_errors(boxy, 3, n - 1, 2, 10.0, w)
    loop = [slice_errors(boxy, 3, c, 10.0, w)[0].sum() + slice_errors(boxy, c, n - 1, 10.0, w)[0].sum()
            for c in range(5, n - 2)]  # fmt: skip
    np.testing.assert_allclose(pair, loop, rtol=1e-12, atol=1e-15)
    assert (
        slice_errors(boxy, 3, n - 1, 10.0, w)[0].sum()
        > slice_errors(part, 3, n - 1, 10.0, w)[0].sum()
    )


def test_best_cut_is_no_worse_than_the_worst_slice():
    n = 40
    x = np.linspace(0, 1, n)
    # a cone then a cylinder: the kink at 0.6 is where one cut removes all error
    r = np.where(x < 0.6, 1 + 2 * x, 2.2)
    part = tube(0, 10, 1.0, n=n, radii=np.column_stack([r, r]))
    d = PartsDescriptor((part,), np.array([[0.0, -3, -3], [10, 3, 3]]), 0)
    errors = {
        s: approximate(d, 2, ApproximateOptions(split=s)).error for s in ("worst", "best", "gain")
    }
    assert errors["best"] <= errors["worst"] + 1e-12 and errors["gain"] <= errors["worst"] + 1e-12
    assert errors["best"] < 0.05 * approximate(d, 1).error


def test_files_from_before_the_new_rules_regenerate_as_built():
    """Settings stored before ``keep`` and ``split`` existed rebuild the old way."""
    from gltf_thumbs.options import Options, apply_settings, settings_of

    old = {
        "preset": "default",
        "approximate": {"weights": [1 / 3] * 3, "min_error": 1e-4, "min_slices": 2},
    }
    a = apply_settings(Options(), old).approximate
    assert (a.keep, a.split, a.strict_budget) == ("volume", "worst", True)
    # files with keep and split but from before no-part-is-lost: strict, as built
    b = apply_settings(Options(), {"approximate": {"keep": "silhouette", "split": "gain"}})
    assert (b.approximate.keep, b.approximate.strict_budget) == ("silhouette", True)
    # files from before the hidden-part rule: every significant part drawn
    c = apply_settings(Options(), {"approximate": {"keep": "silhouette", "strict_budget": False}})
    assert c.approximate.hidden_share == 0.0 and c.approximate.strict_budget is False
    new = apply_settings(Options(), settings_of(Options())).approximate
    assert new == ApproximateOptions()


@pytest.mark.parametrize("bad", [{"keep": "size"}, {"split": "middle"}])
def test_unknown_rules_are_input_errors(figure_descriptor, bad):
    with pytest.raises(InputError, match="unknown rule"):
        approximate(figure_descriptor, 7, ApproximateOptions(**bad))


def _many_limbed(n_limbs: int = 10):
    """(vertices, faces, tips (n_limbs, 3)): a ball with ``n_limbs`` tapered limbs."""
    from manifold3d import Manifold, OpType

    from gltf_thumbs.example import _capsule

    i = np.arange(n_limbs) + 0.5
    z = 1 - 2 * i / n_limbs  # directions spread over the sphere (Fibonacci)
    phi = np.pi * (1 + 5**0.5) * i
    dirs = np.column_stack([np.sqrt(1 - z**2) * np.cos(phi), np.sqrt(1 - z**2) * np.sin(phi), z])
    pieces = [Manifold.sphere(0.5, 48)]
    pieces += [_capsule(0.3 * d, 1.2 * d, 0.08, 0.05) for d in dirs]
    mesh = Manifold.batch_boolean(pieces, OpType.Add).to_mesh()
    v = np.asarray(mesh.vert_properties, np.float64)[:, :3]
    return v, np.asarray(mesh.tri_verts, np.int64), 1.25 * dirs


def _figure_tips():
    """The bundled figure's limb ends: head, forearm, right arm, legs, tail (gltf_thumbs.example)."""
    ends = [((0, 1.40, 0), (0, 1.66, 0.02), 0.14), ((-0.62, 1.30, 0), (-0.70, 1.00, 0.18), 0.04),
            ((0.24, 1.42, 0), (0.78, 1.28, 0.05), 0.045), ((-0.11, 0.90, 0), (-0.15, 0.08, 0.02), 0.06),
            ((0.11, 0.90, 0), (0.17, 0.08, -0.04), 0.05), ((0, 0.92, -0.16), (0, 0.55, -0.62), 0.02)]  # fmt: skip
    tips = []
    for a, b, r in ends:
        a, b = np.asarray(a, float), np.asarray(b, float)
        tips.append(b + r * (b - a) / np.linalg.norm(b - a))
    return np.array(tips)


def _tip_gaps(path, tips, options=None):
    """Distance from each tip to the nearest vertex of LOD 3, over the model's diagonal."""
    from scipy.spatial import cKDTree

    from gltf_thumbs.pipeline import convert

    r = convert(path, lods=(3,), options=options)
    pos = np.vstack([p for _, p, _, strip in r.geometry.lod(3) for p in [p[np.unique(strip)]]])
    return cKDTree(pos).query(tips)[0] / r.descriptor.diagonal, r


@pytest.mark.parametrize("model", ["figure", "many-limbed"])
def test_every_significant_part_shows_at_lod3(model, figure_obj, tmp_path):
    """Each limb's tip is reached by LOD 3; with a strict budget most are not."""
    from helpers import write_obj

    from gltf_thumbs.options import Options

    if model == "figure":
        path, tips = figure_obj, _figure_tips()
    else:
        v, f, tips = _many_limbed()
        path = write_obj(tmp_path / "limbs.obj", v, f)
    gaps, r = _tip_gaps(path, tips)
    t = r.geometry.thumbnails[0]
    significant = significant_parts(r.descriptor, ApproximateOptions().min_part_area)
    assert t.parts_kept == tuple(significant) and len(significant) >= len(tips) + 1
    assert len(t.cylinders) == len(significant) > 3
    assert gaps.max() < 0.05, gaps
    strict = Options(approximate=ApproximateOptions(strict_budget=True))
    gaps_strict, _ = _tip_gaps(path, tips, strict)
    assert (gaps_strict > 0.1).sum() >= len(tips) - 2, gaps_strict


def test_presets_set_the_budget_rule():
    """The paper's budget is a hard limit; the default keeps every significant part."""
    from gltf_thumbs.options import Options, with_preset

    paper = with_preset(Options(), "paper")
    assert paper.approximate.strict_budget is True
    assert with_preset(paper, "default").approximate.strict_budget is False


def test_a_slice_of_no_area_has_a_finite_error():
    """A zero-radius slice (a gap, a flat face's edge) must not make the error
    overflow float32, the type the descriptor stores it in."""
    from gltf_thumbs.stages.approximate import _errors

    r = np.array([[0.0, 0.0], [0.1, 0.2]])
    c = np.zeros((2, 2))
    r_hat = np.array([[0.05, 0.1], [0.1, 0.2]])
    e = _errors(c, r, c, r_hat, 1.0, np.array([1 / 3, 1 / 3, 1 / 3]))
    assert np.all(np.isfinite(e.astype(np.float32)))
    assert e[0] > 1.0 > e[1] == 0.0  # still the worst slice by far


def test_a_hidden_part_takes_a_cylinder_only_when_worth_a_cut():
    """A part no view shows alone (inside the body) is optional (the default
    ``hidden_share``): a small budget cuts the body instead, a large one
    draws it; a part that shows is kept at every budget."""
    bulge = 0.5 + 1.5 * np.sin(np.linspace(0, np.pi, 16))[:, None].repeat(2, 1)
    body = tube(-5, 10, 2.0, radii=bulge)  # along x, a lemon
    inside = tube(-2, 4, 0.8)  # within the body
    arm = tube(1.5, 6, 0.4, axis=1)  # sticks out along y
    d = PartsDescriptor((body, inside, arm), np.array([[-5.0, -2, -2], [5, 7.5, 2]]), 0)
    on, off = ApproximateOptions(), ApproximateOptions(hidden_share=0.0)
    assert hidden_parts(d, [0, 1, 2], on) == [1]
    assert hidden_parts(d, [0, 1, 2], off) == []
    t = approximate(d, 3, off)
    assert t.parts_kept == (0, 1, 2) and len(t.cylinders) == 3
    t = approximate(d, 3, on)
    assert t.parts_kept == (0, 2) and t.parts_dropped == (1,)
    assert [c.part for c in t.cylinders] == [0, 0, 2]
    _assert_covered(d, t)
    kept = [approximate(d, b, on).parts_kept for b in range(3, 41)]
    assert kept[-1] == (0, 1, 2)  # drawn once cuts are worth less
    joined = [1 in k for k in kept]
    assert joined == sorted(joined)  # and kept at every larger budget
    for b in range(3, 41):
        t = approximate(d, b, on)
        assert 2 in t.parts_kept and len(t.cylinders) <= max(b, 2)
        _assert_covered(d, t)
