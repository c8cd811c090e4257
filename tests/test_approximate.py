"""Approximation: budgets are limits, LODs nest, the error falls as budgets grow."""

from __future__ import annotations

import numpy as np
import pytest

from gltf_thumbs.errors import InputError
from gltf_thumbs.gltf import codec
from gltf_thumbs.options import ApproximateOptions
from gltf_thumbs.stages.approximate import (
    approximate,
    ellipse_perimeter,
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


def test_budget_is_a_limit(figure_descriptor):
    n_parts = len(figure_descriptor.parts)
    for budget in [1, 2, 3, n_parts - 1, n_parts, n_parts + 1, 7, 20, 50, 100]:
        t = approximate(figure_descriptor, budget)
        assert len(t.cylinders) <= budget
        assert 0 in t.parts_kept
        assert 1 <= len(t.parts_kept) <= min(budget, n_parts)
        volume = approximate(figure_descriptor, budget, ApproximateOptions(keep="volume"))
        assert len(volume.parts_kept) == min(budget, n_parts)
        assert sorted(t.parts_kept + t.parts_dropped) == list(range(n_parts))
        # every kept part is covered slice by slice, once
        for p in t.parts_kept:
            spans = [(c.first, c.last) for c in t.cylinders if c.part == p]
            assert spans[0][0] == 0 and spans[-1][1] == figure_descriptor.parts[p].n_slices - 1
            assert all(a[1] == b[0] for a, b in zip(spans, spans[1:]))


def test_dropped_parts_are_the_smallest(figure_descriptor):
    from gltf_thumbs.stages.approximate import part_volume

    n = len(figure_descriptor.parts)
    t = approximate(figure_descriptor, n - 2, ApproximateOptions(keep="volume"))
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
    assert approximate(d, 2, ApproximateOptions(keep="volume")).parts_kept == (0, 1)
    assert approximate(d, 2, ApproximateOptions(keep="silhouette", keep_min=0)).parts_kept == (0, 2)
    # a part adding less than keep_min of the silhouette is not worth a
    # cylinder: the budget splits the body instead
    t = approximate(d, 2, ApproximateOptions(keep="silhouette", keep_min=0.5))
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
    assert (a.keep, a.split) == ("volume", "worst")
    new = apply_settings(Options(), settings_of(Options())).approximate
    assert new == ApproximateOptions()


@pytest.mark.parametrize("bad", [{"keep": "size"}, {"split": "middle"}])
def test_unknown_rules_are_input_errors(figure_descriptor, bad):
    with pytest.raises(InputError, match="unknown rule"):
        approximate(figure_descriptor, 7, ApproximateOptions(**bad))
