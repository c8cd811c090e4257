"""Thumbnails wear the source's colours: textures (sRGB), vertex colours,
material colours come back per part within a CIE76 tolerance; --colors
parts keeps the palette; regenerate, --split files and the renderer agree."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from helpers import assert_valid, elliptic_cylinder
from PIL import Image
from typer.testing import CliRunner

from gltf_thumbs.cli.app import app
from gltf_thumbs.gltf.glb import read_glb
from gltf_thumbs.options import Options, WriteOptions
from gltf_thumbs.pipeline import convert, regenerate
from gltf_thumbs.renderer import load_model
from gltf_thumbs.stages.colors import lab, linear_to_srgb, srgb_to_linear

runner = CliRunner()
ORANGE = np.array([230, 120, 30]) / 255.0  # sRGB
TEAL = np.array([20, 150, 140]) / 255.0


def shown_srgb(glb) -> dict[int, np.ndarray]:
    """part -> the sRGB colour it shows in the finest LOD, as the renderer reads it (the
    primitives' extras name their parts)."""
    from gltf_thumbs.renderer import load_model

    out = {}
    for part in load_model(glb).lod().parts:
        out[int(part.name.rsplit("/part", 1)[1])] = linear_to_srgb(part.color[:3])
    return out


def delta_e(a, b) -> float:
    return float(np.linalg.norm(lab(np.asarray(a)) - lab(np.asarray(b))))


def _cylinder() -> trimesh.Trimesh:
    return trimesh.Trimesh(*elliptic_cylinder(1.0, 0.6, 5.0, 48, 16), process=False)


def test_textured_model_wears_its_texture(tmp_path):
    """Half the texture orange, half teal, UVs over both halves in a 3:1 area
    ratio: the part is their mean in linear light (not in sRGB)."""
    m = _cylinder()
    x = (m.vertices[:, 0] + 2.5) / 5.0  # 0..1 along the cylinder
    u = np.where(x < 0.75, 0.25 * x / 0.75, 0.5 + 0.5 * (x - 0.75) / 0.25) * 0.999
    uv = np.column_stack([u, np.full(len(u), 0.5)])
    image = np.zeros((8, 16, 3), np.uint8)
    image[:, :4] = ORANGE * 255  # u < 0.25
    image[:, 4:8] = ORANGE * 255
    image[:, 8:] = TEAL * 255  # u >= 0.5
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=Image.fromarray(image))
    m.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    src = tmp_path / "tex.glb"
    m.export(src)
    out = tmp_path / "tex.glb.out.glb"
    result = convert(src, out)
    assert_valid(out)
    shown = shown_srgb(out)
    # area-weighted mean of the source's colours, in linear light
    want = linear_to_srgb(0.75 * srgb_to_linear(ORANGE) + 0.25 * srgb_to_linear(TEAL))
    body = shown[0] if len(shown) == 1 else None
    if body is None:  # decomposed into pieces: their mean by area matches
        lin = np.array([srgb_to_linear(shown[p]) for p in sorted(shown)])
        areas = np.array([result.descriptor.parts[p].area for p in sorted(shown)])
        body = linear_to_srgb((lin * areas[:, None]).sum(0) / areas.sum())
    assert delta_e(body, want) < 3.0, (body * 255, want * 255)
    naive = 0.75 * ORANGE + 0.25 * TEAL  # averaged in sRGB: not what a viewer shows
    assert delta_e(want, naive) > 3.0


@pytest.mark.parametrize("fmt", ["glb", "ply"])
def test_vertex_coloured_model(tmp_path, fmt):
    """glTF COLOR_0 is linear, PLY vertex colours are sRGB: both show as given."""
    m = _cylinder()
    m.visual = trimesh.visual.ColorVisuals(
        m,
        vertex_colors=np.tile(
            np.append(np.round(TEAL * 255), 255).astype(np.uint8), (len(m.vertices), 1)
        ),
    )
    src = tmp_path / f"vc.{fmt}"
    m.export(src)
    out = tmp_path / "vc.out.glb"
    convert(src, out)
    [(part, srgb)] = [(p, c) for p, c in shown_srgb(out).items() if p == 0]
    expect = linear_to_srgb(TEAL) if fmt == "glb" else TEAL  # COLOR_0 bytes are linear
    assert delta_e(srgb, expect) < 2.0, (srgb * 255, expect * 255)


def test_material_coloured_obj_and_palette_flag(tmp_path):
    v, f = elliptic_cylinder(1.0, 0.6, 5.0, 48, 16)
    (tmp_path / "m.mtl").write_text("newmtl paint\nKd {:.6f} {:.6f} {:.6f}\n".format(*ORANGE))
    lines = ["mtllib m.mtl", "usemtl paint"] + [f"v {a} {b} {c}" for a, b, c in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    src = tmp_path / "paint.obj"
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "paint.glb"
    result = runner.invoke(app, ["convert", str(src), "-o", str(out), "--split"])
    assert result.exit_code == 0, result.output
    for glb in [out, *tmp_path.glob("paint.lod*.glb")]:
        assert all(delta_e(c, ORANGE) < 2.0 for c in shown_srgb(glb).values()), glb
    # regenerate keeps them, from the descriptor alone
    again = tmp_path / "again.glb"
    regenerate(out, again, lods=(3, 30))
    assert all(delta_e(c, ORANGE) < 2.0 for c in shown_srgb(again).values())
    # the renderer draws what the file says
    part = load_model(again).lods[0].parts[0]
    assert delta_e(linear_to_srgb(part.color[:3]), ORANGE) < 2.0
    # --colors parts: the palette, also through regenerate
    pal = tmp_path / "pal.glb"
    assert (
        runner.invoke(app, ["convert", str(src), "-o", str(pal), "--colors", "parts"]).exit_code
        == 0
    )
    assert all(delta_e(c, ORANGE) > 20 for c in shown_srgb(pal).values())
    re_pal = tmp_path / "re_pal.glb"
    ok = runner.invoke(app, ["regenerate", str(out), "-o", str(re_pal), "--colors", "parts"])
    assert ok.exit_code == 0
    assert {p: c.tolist() for p, c in shown_srgb(re_pal).items()} == {
        p: c.tolist() for p, c in shown_srgb(pal).items()
    }
    bad = runner.invoke(app, ["convert", str(src), "-o", str(pal), "--colors", "rainbow"])
    assert bad.exit_code == 2 and "--colors" in bad.output


def test_uncoloured_model_keeps_the_palette(tmp_path):
    src = tmp_path / "plain.stl"
    _cylinder().export(src)
    result = convert(src, tmp_path / "plain.glb")
    assert result.descriptor.colors is None
    assert "colors" not in read_glb(tmp_path / "plain.glb").gltf["extras"]["gltf_thumbs"]
    default = convert(src, tmp_path / "p2.glb", options=Options(write=WriteOptions(colors="parts")))
    assert default.glb == result.glb


def test_colors_in_the_descriptor_follow_the_schema(tmp_path):
    import json
    from importlib import resources

    import jsonschema

    m = _cylinder()
    m.visual = trimesh.visual.ColorVisuals(m, face_colors=[200, 30, 30, 255])
    src = tmp_path / "red.ply"
    m.export(src)
    out = tmp_path / "red.glb"
    convert(src, out)
    parts = read_glb(out).gltf["extras"]["gltf_thumbs"]
    assert len(parts["colors"]) == parts["count"]
    schema = json.loads(
        resources.files("gltf_thumbs")
        .joinpath("gltf/schema/gltf_thumbs-3.0.0.schema.json")
        .read_text()
    )
    check = {**schema, "$ref": "#/$defs/parts"}
    jsonschema.validate(parts, check)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**parts, "colors": [[1, 2]]}, check)
