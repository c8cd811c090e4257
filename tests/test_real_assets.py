"""Every valid asset gets a thumbnail: 3MF, COLLADA, OBJ in any encoding,
flat models (as slabs), meshes of any size (simplified first), and the
real/ corpus assets when the corpus is there."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from helpers import assert_valid, blob, corpus_or_skip
from typer.testing import CliRunner

from gltf_thumbs.cli.app import app
from gltf_thumbs.options import LoadOptions
from gltf_thumbs.pipeline import convert
from gltf_thumbs.stages.load import _merge_vertices, _read, load_mesh
from gltf_thumbs.stages.readers import read_fast

runner = CliRunner()


def _bracket() -> trimesh.Trimesh:
    """An L-shaped solid: two boxes united (not a primitive any reader special-cases)."""
    a = trimesh.creation.box([4.0, 1.0, 1.0])
    b = trimesh.creation.box([1.0, 3.0, 1.0])
    b.apply_translation([-1.5, 2.0, 0.0])
    return trimesh.boolean.union([a, b], engine="manifold")


@pytest.mark.parametrize("ext", [".3mf", ".dae"])
def test_generated_3mf_and_dae_convert(tmp_path, ext):
    src = tmp_path / f"bracket{ext}"
    _bracket().export(src)
    mesh = load_mesh(src)
    assert abs(trimesh.Trimesh(mesh.vertices, mesh.faces).volume - 7.0) < 1e-6
    out = tmp_path / "bracket.glb"
    result = convert(src, out)
    assert_valid(out)
    np.testing.assert_allclose(
        result.descriptor.bounds, [[-2, -0.5, -0.5], [2, 3.5, 0.5]], atol=1e-5
    )


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["counterX.3MF", "blue_cube.dae"])
def test_corpus_3mf_and_dae_convert(tmp_path, name):
    src = corpus_or_skip() / "real" / name
    if not src.exists():
        pytest.skip(f"{src} not in this corpus")
    out = tmp_path / "x.glb"
    convert(src, out)
    assert_valid(out)


def test_obj_in_latin1_converts(tmp_path):
    """Comments and names in Latin-1 (not UTF-8): trimesh needs charset_normalizer."""
    body = "# mod\xe8le \xe9t\xe9\no cub\xe9\n" + "".join(
        f"v {x} {y} {z}\n" for x, y, z in trimesh.creation.box().vertices
    )
    body += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in trimesh.creation.box().faces)
    src = tmp_path / "latin.obj"
    src.write_bytes(body.encode("latin-1"))
    with pytest.raises(UnicodeDecodeError):
        src.read_bytes().decode("utf-8")
    assert len(load_mesh(src).faces) == 12


def _sheet(n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """An open flat disc in the plane x + y + z = 0 (no volume at all)."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])
    v = np.vstack([[0, 0, 0], ring]) * 10.0
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    rot = trimesh.geometry.align_vectors([0, 0, 1], [1, 1, 1])[:3, :3]
    return v @ rot.T, f


def _thickness(vertices: np.ndarray, normal: np.ndarray) -> float:
    d = vertices @ (normal / np.linalg.norm(normal))
    return float(d.max() - d.min())


def test_flat_sheet_becomes_a_slab_with_a_note(tmp_path):
    v, f = _sheet()
    src = tmp_path / "sign.obj"
    trimesh.Trimesh(v, f, process=False).export(src)
    mesh = load_mesh(src)
    diagonal = np.linalg.norm(np.ptp(v, axis=0))
    assert _thickness(mesh.vertices, np.ones(3)) == pytest.approx(0.005 * diagonal, rel=1e-6)
    slab = trimesh.Trimesh(mesh.vertices, mesh.faces)
    assert slab.is_watertight and slab.is_winding_consistent and slab.volume > 0
    np.testing.assert_array_equal(mesh.faces[: len(f)], f)  # the source's faces first
    out = tmp_path / "sign.glb"
    convert(src, out)
    assert_valid(out)
    shown = runner.invoke(app, ["inspect", str(out)]).output
    assert "note: flat" in shown and "slab 0.5% thick" in shown
    info = json.loads(runner.invoke(app, ["inspect", str(out), "--json"]).output)
    assert info["source"]["notes"][0].startswith("flat")


def test_decompose_labels_line_up_with_a_flat_source(tmp_path):
    """`decompose` writes one label per source face: no slab faces added."""
    v, f = _sheet()
    src = tmp_path / "sign.obj"
    trimesh.Trimesh(v, f, process=False).export(src)
    labels = tmp_path / "sign.seg"
    result = runner.invoke(app, ["decompose", str(src), "-o", str(labels)])
    assert result.exit_code == 0, result.output
    assert len(labels.read_text().split()) == len(f)


def test_thin_closed_card_is_stretched_not_doubled(tmp_path):
    src = tmp_path / "card.stl"
    trimesh.creation.box([85.6, 54.0, 0.01]).export(src)
    mesh = load_mesh(src)
    assert len(mesh.faces) == 12  # stretched in place: no faces added
    diagonal = np.linalg.norm([85.6, 54.0, 0.01])
    assert _thickness(mesh.vertices, [0, 0, 1]) == pytest.approx(0.005 * diagonal, rel=1e-3)
    assert mesh.notes and "stretched" in mesh.notes[0]
    thick = load_mesh(src, LoadOptions(flat_thickness=5e-5))
    assert not thick.notes and _thickness(thick.vertices, [0, 0, 1]) == pytest.approx(0.01)


@pytest.mark.corpus
@pytest.mark.parametrize("rel", ["misc/woody.obj", "real/1002_tray_bottom.STL"])
def test_corpus_flat_models_convert(tmp_path, rel):
    src = corpus_or_skip() / rel
    if not src.exists():
        pytest.skip(f"{src} not in this corpus")
    out = tmp_path / "flat.glb"
    result = convert(src, out)
    assert_valid(out)
    assert len(result.geometry.thumbnails[-1].cylinders) >= 7


def test_fast_readers_match_trimesh(tmp_path):
    v, f = blob(12)
    m = trimesh.Trimesh(v, f, process=False)
    for ext in (".off", ".ply"):
        path = tmp_path / f"b{ext}"
        m.export(path)
        fast = read_fast(path, ext)
        assert fast is not None, ext
        slow = trimesh.load(path, process=False)
        np.testing.assert_array_equal(fast[0], slow.vertices)
        np.testing.assert_array_equal(fast[1], slow.faces)
    odd = tmp_path / "comment.off"
    odd.write_text("OFF\n# a comment\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    assert read_fast(odd, ".off") is None  # trimesh reads the unusual ones
    assert _read(odd, ".off")[1].tolist() == [[0, 1, 2]]


def test_merge_matches_exact_row_comparison():
    rng = np.random.default_rng(1)
    v = np.round(rng.random((3000, 3)), 1)  # many exact duplicates
    v[::7] *= -0.0  # -0.0 and 0.0 are one position
    f = rng.integers(0, len(v), (4000, 3))
    got_v, got_f = _merge_vertices(v, f)
    np.testing.assert_array_equal(got_v[got_f], v[f] + 0.0)
    assert len(got_v) == len(np.unique(got_v, axis=0))
    first_use = [int(np.flatnonzero((v + 0.0 == row).all(axis=1))[0]) for row in got_v]
    assert first_use == sorted(first_use)


def test_huge_mesh_is_simplified_once_with_a_note(tmp_path):
    v, f = blob(40)  # 19,200 faces, above a lowered limit
    src = tmp_path / "b.ply"
    trimesh.Trimesh(v, f, process=False).export(src)
    mesh = load_mesh(src, LoadOptions(simplify_above=10_000, simplify_to=5_000))
    assert 4_500 <= len(mesh.faces) <= 5_000
    assert mesh.notes == (
        f"simplified from 19200 to {len(mesh.faces)} faces (QEM) before decomposition",
    )
    t = trimesh.Trimesh(mesh.vertices, mesh.faces)
    full = trimesh.Trimesh(*_merge_vertices(v, f))
    assert t.is_watertight and abs(t.volume / full.volume - 1) < 0.01


@pytest.mark.slow
def test_two_and_a_half_million_faces_convert(tmp_path):
    v, f = blob(456)  # 2,495,232 faces
    src = tmp_path / "scan.ply"
    trimesh.Trimesh(v, f, process=False).export(src)
    del v, f
    out = tmp_path / "scan.glb"
    result = convert(src, out)
    assert_valid(out)
    assert result.mesh.notes[0].startswith("simplified from 2495232 to")
    assert len(result.mesh.faces) <= LoadOptions().simplify_to
    assert len(result.geometry.thumbnails[-1].cylinders) >= 20
    b = result.descriptor.bounds
    assert np.all(b[1] - b[0] > 1.9)  # the whole blob, not a piece of it
