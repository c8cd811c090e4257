"""Bad input: one clear line naming the file, exit code 2, no traceback, no output."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers import ROOT, elliptic_cylinder, write_obj
from typer.testing import CliRunner

from gltf_thumbs.cli.app import app
from gltf_thumbs.errors import InputError
from gltf_thumbs.stages.load import load_mesh

runner = CliRunner()


def run_convert(src, out, *extra):
    result = runner.invoke(app, ["convert", str(src), "-o", str(out), *extra])
    return result


def assert_clean_failure(result, out, *words):
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    assert lines[0].startswith("error: "), lines[0]
    assert "Traceback" not in result.output
    for w in words:
        assert w in lines[0], lines[0]
    assert not out.exists()
    assert not list(out.parent.glob(f".{out.name}.*")), "temporary file left behind"


def put(path, data):
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


TETRA = "v 0 0 0\nv {x} 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n"
OFF_TETRA = "OFF\n4 4 0\n0 0 0\n{x} 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 2 3\n3 0 1 {i}\n3 1 2 3\n"
CASES = {
    "missing": (lambda d: d / "nope.obj", "no such file"),
    "empty": (lambda d: put(d / "empty.obj", b""), "is empty"),
    "unknown format": (lambda d: put(d / "m.xyz9", "1 2 3"), "unknown format"),
    "png named obj": (
        lambda d: put(d / "pic.obj", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(64)),
        "not a OBJ file",
    ),
    "text named glb": (lambda d: put(d / "t.glb", "hello world"), "magic"),
    "text named ply": (lambda d: put(d / "t.ply", "solid nothing"), "not a PLY file"),
    "point cloud": (
        lambda d: put(d / "pc.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"),
        "no faces",
    ),
    "nan": (lambda d: put(d / "nan.obj", TETRA.format(x="nan")), "NaN or infinite"),
    "inf off": (lambda d: put(d / "inf.off", OFF_TETRA.format(x="inf", i=3)), "NaN or infinite"),
    "index out of range": (
        lambda d: put(d / "oor.off", OFF_TETRA.format(x=1, i=9)),
        "out of range",
    ),
    "line": (
        lambda d: put(d / "line.obj", "v 0 0 0\nv 1 1 1\nv 2 2 2\nv 3 3 3\nf 1 2 3\nf 2 3 4\n"),
        "no surface",
    ),
    "zero area": (
        lambda d: put(d / "za.obj", TETRA.format(x=1).split("f")[0] + "f 1 1 2\nf 3 4 4\n"),
        "every face has zero area",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_cli(tmp_path, case):
    make, words = CASES[case]
    src = make(tmp_path)
    out = tmp_path / "out" / "x.glb"
    out.parent.mkdir()
    assert_clean_failure(run_convert(src, out), out, str(src.name), words)


def test_many_disconnected_pieces(tmp_path):
    rng = np.random.default_rng(0)
    n = 6000  # separate tetrahedra scattered in a box, none dominant
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) * 0.01
    v = (base[None] + rng.random((n, 1, 3))).reshape(-1, 3)
    tet = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    f = (tet[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
    src = write_obj(tmp_path / "dust.obj", v, f)
    out = tmp_path / "dust.glb"
    assert_clean_failure(run_convert(src, out), out, "dust.obj", "disconnected pieces")


@pytest.mark.parametrize(
    "lods,word",
    [("0", "at least 1"), ("7,abc", "not a whole number"), ("-3", "at least 1"), ("", "")],
)
def test_bad_budget(tmp_path, lods, word):
    v, f = elliptic_cylinder(1.0, 0.5, 4.0, 24, 8)
    src = write_obj(tmp_path / "c.obj", v, f)
    out = tmp_path / "c.glb"
    result = run_convert(src, out, "--lods", lods)
    assert_clean_failure(result, out, "--lods", word)


def test_regenerate_refuses_glb_without_extras(tmp_path):
    import trimesh

    plain = tmp_path / "plain.glb"
    trimesh.creation.box().export(plain)
    out = tmp_path / "new.glb"
    result = runner.invoke(app, ["regenerate", str(plain), "-o", str(out)])
    assert_clean_failure(result, out, "plain.glb", "no gltf-thumbs parts descriptor")


def _gltf_with_buffer_uri(tmp_path, uri):
    gltf = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 0],
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }
    path = tmp_path / "evil.gltf"
    path.write_text(json.dumps(gltf))
    return path


@pytest.mark.parametrize(
    "uri,word",
    [
        ("https://example.com/evil.bin", "is a URL"),
        ("file:///etc/passwd", "is a URL"),
        ("../../../../etc/passwd", "outside the file's folder"),
        ("/etc/passwd", "absolute path"),
    ],
)
def test_gltf_resources_outside_folder_refused(tmp_path, uri, word, monkeypatch):
    src = _gltf_with_buffer_uri(tmp_path, uri)
    import trimesh

    def boom(*a, **k):  # nothing may be read: trimesh is never reached
        raise AssertionError("trimesh.load called on a refused glTF")

    monkeypatch.setattr(trimesh, "load", boom)
    out = tmp_path / "o.glb"
    assert_clean_failure(run_convert(src, out), out, "evil.gltf", word, "refused")


def test_gltf_buffer_inside_folder_is_read(tmp_path):
    import trimesh

    box = trimesh.creation.box()
    box.export(tmp_path / "box.gltf")
    mesh = load_mesh(tmp_path / "box.gltf")
    assert len(mesh.faces) == 12


def test_scene_flattened_with_transforms(tmp_path):
    import trimesh

    scene = trimesh.Scene()
    scene.add_geometry(
        trimesh.creation.box(), transform=trimesh.transformations.translation_matrix([10, 0, 0])
    )
    scene.add_geometry(
        trimesh.creation.icosphere(subdivisions=1),
        transform=trimesh.transformations.translation_matrix([0, 5, 0]),
    )
    scene.export(tmp_path / "scene.glb")
    mesh = load_mesh(tmp_path / "scene.glb")
    assert len(mesh.faces) == 12 + 80
    assert mesh.bounds[1][0] == pytest.approx(10.5) and mesh.bounds[1][1] == pytest.approx(
        6.0, abs=1e-6
    )


def test_face_order_kept_and_soup_merged(tmp_path):
    import trimesh

    box = trimesh.creation.box()
    soup = trimesh.Trimesh(
        box.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False
    )
    soup.export(tmp_path / "soup.stl")
    mesh = load_mesh(tmp_path / "soup.stl")
    assert len(mesh.faces) == 12 and len(mesh.vertices) == 8
    np.testing.assert_allclose(mesh.vertices[mesh.faces], box.triangles, atol=1e-6)


@pytest.mark.slow  # a CLI process that imports the whole pipeline (about 1 s)
def test_real_binary_one_line_no_traceback(tmp_path):
    out = tmp_path / "x.glb"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gltf_thumbs.cli",
            "convert",
            str(tmp_path / "missing.off"),
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"error: {tmp_path / 'missing.off'}: no such file"]
    assert not out.exists()


def test_input_error_is_one_line():
    e = InputError("a.obj", "first\nsecond")
    assert "\n" not in str(e)


def _box_gltf(folder):
    import trimesh

    trimesh.creation.box().export(folder / "box.gltf")
    return json.loads((folder / "box.gltf").read_text())


def _set(doc, path, value):
    """doc with the field at ``path`` ('meshes.0.primitives') set (None: deleted)."""
    *keys, last = [int(k) if k.isdigit() else k for k in path.split(".")]
    node = doc
    for k in keys:
        node = node[k]
    if value is None:
        del node[last]
    else:
        node[last] = value
    return doc


# field -> value -> words of the one-line reason (the field's JSON path first)
BAD_GLTF = [
    ("buffers.0.uri", "BoxTextured0.bin", ["buffers[0] file 'BoxTextured0.bin' is missing"]),
    ("meshes.0.primitives.0.attributes", "POSITION", ["meshes[0].primitives[0].attributes", "the string"]),
    ("meshes.0", "mesh", ["meshes[0] is the string \"mesh\", not an object"]),
    ("meshes.0.primitives.0.attributes.POSITION", "1", ["attributes.POSITION", "not an index"]),
    ("meshes.0.primitives.0.indices", 77, ["primitives[0].indices is 77", "accessors has 2"]),
    ("accessors.0.count", 1000, ["accessors[0] needs", "bufferViews[0]"]),
    ("accessors.0.componentType", 9999, ["accessors[0].componentType is 9999"]),
    ("nodes.0.matrix", "identity", ["nodes[0].matrix", "not 16 numbers"]),
    ("nodes.0.children", "abc", ["nodes[0].children", "not an array"]),
    ("scenes", {"a": 1}, ["'scenes' is an object, not an array"]),
    ("bufferViews.0.byteLength", 1e9, ["bufferViews[0].byteLength", "whole number"]),
    ("buffers.0.byteLength", 10**6, ["buffers[0] holds", "less than its byteLength"]),
    ("materials", ["red"], ["materials[0] is the string"]),
    ("meshes.0.primitives.0.material", 5, ["primitives[0].material is 5"]),
]  # fmt: skip


@pytest.mark.parametrize("field,value,words", BAD_GLTF, ids=[c[0] for c in BAD_GLTF])
def test_malformed_gltf_names_the_field(tmp_path, field, value, words):
    doc = _set(_box_gltf(tmp_path), field, value)
    src = tmp_path / "bad.gltf"
    src.write_text(json.dumps(doc))
    out = tmp_path / "o.glb"
    result = run_convert(src, out)
    assert_clean_failure(result, out, "bad.gltf", "is not valid glTF", *words)
    for bare in ("Error", "object has no attribute", "list index", "reshape", "sequence element"):
        assert bare not in result.output


def test_malformed_glb_bin_chunk_short(tmp_path):
    """A glb whose buffer declares more bytes than its BIN chunk holds."""
    import trimesh

    from gltf_thumbs.gltf.container import pack_glb, unpack_glb

    doc, blob = unpack_glb(trimesh.creation.box().export(file_type="glb"))
    doc["buffers"][0]["byteLength"] = len(blob) + 4096
    src = put(tmp_path / "short.glb", pack_glb(doc, blob))
    out = tmp_path / "o.glb"
    assert_clean_failure(run_convert(src, out), out, "short.glb", "buffers[0] holds")


def test_reader_failure_is_not_bare_exception_text(tmp_path):
    """A file the format's reader chokes on gets a sentence, not the exception."""
    src = put(tmp_path / "broken.ply", "ply\nformat ascii 1.0\nelement vertex two\nend_header\n")
    out = tmp_path / "o.glb"
    result = run_convert(src, out)
    assert_clean_failure(result, out, "broken.ply", "could not be read as PLY")
    assert "malformed" in result.output or "missing" in result.output
