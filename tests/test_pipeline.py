"""The whole offline pipeline on the bundled figure: layout, validator, round trips."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_valid
from typer.testing import CliRunner

from gltf_thumbs.cli.app import app
from gltf_thumbs.gltf.glb import read_glb
from gltf_thumbs.pipeline import convert, regenerate
from gltf_thumbs.stages.geometry import strip_to_triangles

runner = CliRunner()


@pytest.fixture(scope="module")
def converted(figure_obj, tmp_path_factory):
    out = tmp_path_factory.mktemp("conv") / "figure.glb"
    result = runner.invoke(
        app, ["convert", str(figure_obj), "-o", str(out), "--lods", "7,20,50", "--split"]
    )
    assert result.exit_code == 0, result.output
    return out


def test_layout(converted):
    c = read_glb(converted)
    g = c.gltf
    names = [s["name"] for s in g["scenes"]]
    assert names == ["lod7", "lod20", "lod50"]
    assert g["scenes"][g["scene"]]["name"] == "lod50"  # the finest is the default
    kept = {t.name: list(t.parts_kept) for t in c.thumbnails}
    for scene in g["scenes"]:
        root = g["nodes"][scene["nodes"][0]]
        assert root["name"] == scene["name"]
        # one mesh per box of parts (the LOD node's own, or one per child node)
        holders = [root] if "mesh" in root else [g["nodes"][k] for k in root["children"]]
        assert holders and all("mesh" in n for n in holders)
        # each part of the LOD is one range of one primitive's strip, named in its extras
        ranges = [r for n in holders for prim in g["meshes"][n["mesh"]]["primitives"]
                  for r in prim["extras"]["parts"]]  # fmt: skip
        assert sorted(r[0] for r in ranges) == kept[scene["name"]]
    budgets = {t.budget: len(t.cylinders) for t in c.thumbnails}
    assert budgets == {7: 7, 20: 20, 50: 50}  # lod7: one d-cylinder for each of 7 parts
    assert c.version == "3.0.0" and c.source["name"] == "figure.obj"


def test_validator_clean(converted):
    files = [converted] + sorted(converted.parent.glob("figure.lod*.glb"))
    assert len(files) == 4
    assert_valid(*files)


def test_schema(converted):
    import json
    from importlib import resources

    import jsonschema

    schema = json.loads(
        resources.files("gltf_thumbs")
        .joinpath("gltf/schema/gltf_thumbs-3.0.0.schema.json")
        .read_text()
    )
    g = read_glb(converted).gltf

    def check(obj, kind):
        jsonschema.validate(obj, {**schema, "$ref": f"#/$defs/{kind}"})

    check(g["extras"]["gltf_thumbs"], "parts")
    for s in g["scenes"]:
        check(s["extras"]["gltf_thumbs"], "thumbnail")
    with pytest.raises(jsonschema.ValidationError):
        check({**g["extras"]["gltf_thumbs"], "seed": "x"}, "parts")


def test_trimesh_reads_every_lod_in_source_frame(converted, figure_obj):
    import trimesh

    src = trimesh.load(figure_obj, process=False)
    scene = trimesh.load(converted)  # the default scene: lod50
    mesh = scene.to_mesh() if hasattr(scene, "to_mesh") else scene.dump(concatenate=True)
    diag = np.linalg.norm(src.bounds[1] - src.bounds[0])
    assert np.abs(mesh.bounds - src.bounds).max() < 0.06 * diag
    # each part tube (its range of a joined strip) is closed with outward faces
    c = read_glb(converted)
    g = c.gltf
    for m in g["meshes"]:
        for prim in m["primitives"]:
            assert prim["mode"] == 5
            pos = c.accessor(prim["attributes"]["POSITION"])
            strip = c.accessor(prim["indices"])
            for part, first, count in prim["extras"]["parts"]:
                assert first % 2 == 0  # a piece starts at an even position: its winding
                tri = strip_to_triangles(strip[first : first + count])
                tube = trimesh.Trimesh(pos, tri, process=False)
                tube.merge_vertices()
                assert tube.is_watertight and tube.is_winding_consistent and tube.volume > 0, part
            nrm = c.accessor(prim["attributes"]["NORMAL"])
            # int8 normalized normals (KHR_mesh_quantization): unit length to 1/127
            np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1, atol=1e-2)


def test_regenerate_reproduces_convert(converted, tmp_path):
    out = tmp_path / "regen.glb"
    result = runner.invoke(app, ["regenerate", str(converted), "-o", str(out), "--lods", "7,20,50"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == converted.read_bytes()
    out2 = tmp_path / "regen2.glb"
    r2 = regenerate(converted, out2, lods="5,100")
    assert [t.budget for t in r2.geometry.thumbnails] == [5, 100]
    assert len(r2.geometry.thumbnails[0].cylinders) == len(r2.descriptor.parts)  # one a part
    assert_valid(out2)


def test_deterministic(figure_obj, tmp_path):
    a = convert(figure_obj, tmp_path / "a.glb")
    b = convert(figure_obj, tmp_path / "b.glb")
    assert a.glb == b.glb


def test_budget_smaller_than_parts(figure_obj, tmp_path):
    """By default every part shows, past the budget; --strict-budget leaves parts out."""
    out = tmp_path / "t.glb"
    result = runner.invoke(app, ["convert", str(figure_obj), "-o", str(out), "--lods", "2"])
    assert result.exit_code == 0, result.output
    assert "left out" not in result.output
    c = read_glb(out)
    n_parts = len(c.descriptor.parts)
    assert len(c.thumbnails[0].cylinders) == n_parts > 2 and not c.thumbnails[0].parts_dropped
    shown = runner.invoke(app, ["inspect", str(out)])
    assert f"lod2: {n_parts} d-cylinders (budget 2: one per significant part)" in shown.output
    assert_valid(out)
    strict = tmp_path / "s.glb"
    result = runner.invoke(
        app, ["convert", str(figure_obj), "-o", str(strict), "--lods", "2", "--strict-budget"]
    )
    assert result.exit_code == 0, result.output
    assert "left out" in result.output
    c = read_glb(strict)
    assert len(c.thumbnails[0].cylinders) == 2 and c.thumbnails[0].parts_dropped
    assert_valid(strict)
    # regenerate keeps the stored rule unless told otherwise
    again = tmp_path / "r.glb"
    assert (
        runner.invoke(app, ["regenerate", str(strict), "-o", str(again), "--lods", "3"]).exit_code
        == 0
    )
    assert len(read_glb(again).thumbnails[0].cylinders) == 3
    flag = ["regenerate", str(strict), "-o", str(again), "--lods", "3", "--no-strict-budget"]
    assert runner.invoke(app, flag).exit_code == 0
    assert len(read_glb(again).thumbnails[0].cylinders) == n_parts


def test_several_inputs_to_folder(figure_obj, tmp_path):
    import shutil

    second = tmp_path / "second.obj"
    shutil.copy(figure_obj, second)
    out = tmp_path / "outdir"
    out.mkdir()
    result = runner.invoke(app, ["convert", str(figure_obj), str(second), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["figure.glb", "second.glb"]


def test_inspect_json(converted):
    import json

    result = runner.invoke(app, ["inspect", str(converted), "--json"])
    info = json.loads(result.output)
    assert [lod["cylinders"] for lod in info["lods"]] == [7, 20, 50]  # lod7: 7 parts
    assert info["version"] == "3.0.0" and info["bytes"] == converted.stat().st_size


def test_options_reach_the_file(figure_obj, tmp_path):
    out = tmp_path / "n.glb"
    result = runner.invoke(
        app, ["convert", str(figure_obj), "-o", str(out), "--nseg", "6", "--weights", "1,0,0"]
    )
    assert result.exit_code == 0, result.output
    c = read_glb(out)
    # every part's tube draws whole rings of 6 vertices
    counts = [len(np.unique(c.accessor(prim["indices"])[first : first + n]))
              for m in c.gltf["meshes"] for prim in m["primitives"]
              for _, first, n in prim["extras"]["parts"]]  # fmt: skip
    assert counts and all(n % 6 == 0 for n in counts)
    bad = runner.invoke(app, ["convert", str(figure_obj), "-o", str(out), "--weights", "1,x"])
    assert bad.exit_code == 2 and "--weights" in bad.output


def test_decompose_labels(figure_obj, tmp_path):
    out = tmp_path / "f.seg"
    result = runner.invoke(app, ["decompose", str(figure_obj), "-o", str(out)])
    assert result.exit_code == 0, result.output
    labels = np.loadtxt(out, dtype=int)
    from gltf_thumbs.stages.load import load_mesh

    assert len(labels) == len(load_mesh(figure_obj).faces)
    assert labels.max() >= 5  # body, head, arms, legs, tail


def test_regenerate_uses_the_stored_settings(figure_obj, tmp_path):
    made = tmp_path / "paper.glb"
    args = ["--nseg", "8", "--weights", "1,0,0", "--preset", "paper", "--no-quantize"]
    result = runner.invoke(app, ["convert", str(figure_obj), "-o", str(made), *args])
    assert result.exit_code == 0, result.output
    settings = read_glb(made).gltf["extras"]["gltf_thumbs"]["settings"]
    assert settings["preset"] == "paper" and settings["geometry"]["nseg"] == 8
    assert settings["geometry"]["quantize"] is False and settings["approximate"]["weights"] == [
        1,
        0,
        0,
    ]
    again = tmp_path / "again.glb"
    result = runner.invoke(app, ["regenerate", str(made), "-o", str(again)])
    assert result.exit_code == 0, result.output
    assert again.read_bytes() == made.read_bytes()
    # a flag given to regenerate wins over the stored setting
    changed = tmp_path / "changed.glb"
    result = runner.invoke(
        app, ["regenerate", str(made), "-o", str(changed), "--preset", "default", "--quantize"]
    )
    assert result.exit_code == 0, result.output
    s2 = read_glb(changed).gltf["extras"]["gltf_thumbs"]["settings"]
    assert (
        s2["preset"] == "default"
        and s2["geometry"]["quantize"] is True
        and s2["geometry"]["nseg"] == 8
    )
    assert settings["geometry"]["rings"] == "ends" and s2["geometry"]["rings"] == "fit"
    assert changed.stat().st_size < made.stat().st_size
    assert_valid(made, changed)
    bad = runner.invoke(
        app, ["regenerate", str(made), "-o", str(tmp_path / "x.glb"), "--preset", "nope"]
    )
    assert bad.exit_code == 2 and "--preset" in bad.output and not (tmp_path / "x.glb").exists()


def test_outputs_get_the_usual_file_mode(figure_obj, tmp_path):
    import os

    out = tmp_path / "mode.glb"
    convert(figure_obj, out)
    umask = os.umask(0)
    os.umask(umask)
    assert (out.stat().st_mode & 0o777) == 0o666 & ~umask


def test_public_api_names_are_callables():
    import gltf_thumbs

    for name in ("convert", "regenerate", "load_mesh", "build_geometry", "read_glb", "render"):
        assert callable(getattr(gltf_thumbs, name)), name
    from gltf_thumbs.stages.approximate import approximate
    from gltf_thumbs.stages.decompose.core import decompose
    from gltf_thumbs.stages.describe import describe

    assert callable(decompose) and callable(describe) and callable(approximate)


def test_descriptor_1x_is_refused_clearly(converted, tmp_path):
    """A glb of descriptor major version 1 (the layout before 2.0.0) is an InputError, exit 2."""
    from gltf_thumbs.errors import InputError
    from gltf_thumbs.gltf.container import pack_glb, unpack_glb

    gltf, data = unpack_glb(converted.read_bytes())
    for obj in [gltf["extras"]] + [s["extras"] for s in gltf["scenes"]]:
        obj["gltf_thumbs"]["version"] = "1.0.0"
    old = tmp_path / "old.glb"
    old.write_bytes(pack_glb(gltf, data))
    with pytest.raises(InputError, match="descriptor version 1.0.0 is not supported"):
        read_glb(old)
    result = runner.invoke(app, ["regenerate", str(old), "-o", str(tmp_path / "new.glb")])
    assert result.exit_code == 2 and "version 1.0.0 is not supported" in result.output
    assert not (tmp_path / "new.glb").exists()


def test_boxes_of_parts_are_int8_under_their_own_node(converted):
    """Each box of parts (no wider than the widest part) has int8 positions in about
    254 steps of its box, dequantized by its node's uniform scale."""
    c = read_glb(converted)
    g = c.gltf
    used: dict[tuple, list] = {}
    widest = 0.0
    for node in g["nodes"]:
        if "mesh" not in node:
            continue
        assert len(set(node["scale"])) == 1  # uniform: normals stay undistorted
        for prim in g["meshes"][node["mesh"]]["primitives"]:
            assert g["accessors"][prim["attributes"]["POSITION"]]["componentType"] == 5120
            pos = c.accessor(prim["attributes"]["POSITION"]).astype(np.float64)
            q = pos[np.unique(c.accessor(prim["indices"]))]
            key = (tuple(node["translation"]), node["scale"][0])
            used.setdefault(key, []).append(q)
            world = q * node["scale"][0] + node["translation"]
            for _, first, n in prim["extras"]["parts"]:
                v = pos[np.unique(c.accessor(prim["indices"])[first : first + n])]
                widest = max(widest, float(np.ptp(v, axis=0).max() * node["scale"][0]))
            assert np.isfinite(world).all()
    for (_, scale), qs in used.items():  # the scale is rounded up to 3 digits: within 1%
        q = np.concatenate(qs)
        assert 120 <= np.abs(q).max() <= 127
        assert np.ptp(q, axis=0).max() * scale <= widest * 1.02  # no box wider than a part


def test_small_split_file_colours_its_vertices(converted):
    """The LOD 7 split file is smaller with the colours as COLOR_0 (one white material,
    one int16 box, fewer primitives): it shows the same parts in the same colours."""
    from gltf_thumbs.renderer import load_model

    small = converted.with_name("figure.lod7.glb")
    g = read_glb(small, require_descriptor=False).gltf
    prims = [p for m in g["meshes"] for p in m["primitives"]]
    assert all("COLOR_0" in p["attributes"] for p in prims) and len(g["materials"]) == 1
    assert len(prims) < len(read_glb(converted).thumbnails[0].parts_kept)
    assert {g["accessors"][p["attributes"]["POSITION"]]["componentType"] for p in prims} == {5122}
    whole = {p.name: p.color for p in load_model(converted).lod(7).parts}
    split = {p.name: p.color for p in load_model(small).lod(7).parts}
    assert sorted(split) == sorted(whole)
    for name, colour in split.items():  # linear bytes: within 1/255
        np.testing.assert_allclose(colour, whole[name], atol=0.5 / 255 + 1e-6)


def test_a_plate_keeps_its_thickness(tmp_path):
    """A 100 x 80 x 1.2 plate: int8 in its box would be 3 steps thick, a
    third off; a plate puts the file in int16, and each LOD as read back is
    within 5% of the plate's thickness (the figure stays int8, above)."""
    import trimesh
    from helpers import write_obj

    m = trimesh.creation.box((100, 1.2, 80))
    m = m.subdivide_to_size(10)
    src = write_obj(tmp_path / "plate.obj", np.asarray(m.vertices), np.asarray(m.faces))
    out = tmp_path / "plate.glb"
    convert(src, out, lods=(7, 20))
    assert_valid(out)
    for ctype, world in _drawn_positions(out):
        assert ctype == 5122
        assert abs(np.ptp(world[:, 1]) - 1.2) < 0.06, np.ptp(world[:, 1])


def _drawn_positions(glb):
    """(position componentType, (n, 3) world positions it draws) per primitive of ``glb``."""
    c = read_glb(glb)
    g = c.gltf
    for node in g["nodes"]:
        if "mesh" not in node:
            continue
        for prim in g["meshes"][node["mesh"]]["primitives"]:
            pos = c.accessor(prim["attributes"]["POSITION"]).astype(np.float64)
            world = pos[np.unique(c.accessor(prim["indices"]))] * node["scale"][0]
            ctype = g["accessors"][prim["attributes"]["POSITION"]]["componentType"]
            yield ctype, world + node["translation"]


def test_only_the_plates_box_is_int16(tmp_path):
    """A plate and, far from it, a ball: the ball's box stays int8 in its
    own vertex view (a stride of 8 bytes), only the plate's box is int16
    (12), and the plate keeps its thickness. (Every part int16 in one box,
    the other layout glb_bytes tries, is larger here.)"""
    import trimesh
    from helpers import write_obj

    plate = trimesh.creation.box((100, 1.2, 80)).subdivide_to_size(10)
    ball = trimesh.creation.icosphere(2, 12).apply_translation((300, 0, 0))
    m = trimesh.util.concatenate([plate, ball])
    src = write_obj(tmp_path / "plate_ball.obj", np.asarray(m.vertices), np.asarray(m.faces))
    out = tmp_path / "plate_ball.glb"
    convert(src, out, lods=(7, 20))
    assert_valid(out)
    views = read_glb(out).gltf["bufferViews"]
    strides = sorted(v["byteStride"] for v in views if "byteStride" in v)
    assert strides == [8, 12], strides
    seen = set()
    for ctype, world in _drawn_positions(out):
        is_plate = world[:, 0].max() < 100
        assert ctype == (5122 if is_plate else 5120)
        if is_plate:
            assert abs(np.ptp(world[:, 1]) - 1.2) < 0.06, np.ptp(world[:, 1])
        seen.add(is_plate)
    assert seen == {True, False}
