"""Unit tests of the headless renderer (gltf_thumbs/renderer/): loading every
LOD scene of a glb, framing, the API's arrays, the 2D fallbacks, the CLI and
the backend errors. Golden-image comparisons are in test_golden.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import render_models as rm
from helpers import CORPUS  # ../shared/corpus or $GLTF_THUMBS_CORPUS


@pytest.fixture(scope="module")
def glb(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("render") / "quad.glb"
    rm.write_glb(path, rm.figure_lods())
    return path


def test_load_every_lod_scene(glb):
    from gltf_thumbs.renderer import load_model

    model = load_model(glb)
    assert [lod.name for lod in model.lods] == ["lod20", "lod7"]  # finest first
    assert [lod.budget for lod in model.lods] == [20, 7]
    assert model.default == "lod20"  # the glTF default scene
    assert model.lod(7).name == model.lod("lod7").name == model.lod("7").name == "lod7"
    assert len(model.lod(7).parts) == 7
    assert model.lod(7).parts[2].name == "lod7/part02"
    np.testing.assert_allclose(model.bounds, rm.figure_bounds(rm.figure_lods()))
    # the same part has the same colour in every LOD
    for a, b in zip(model.lod(7).parts, model.lod(20).parts, strict=True):
        np.testing.assert_array_equal(a.color, b.color)


def test_trimesh_reads_only_the_default_scene(glb):
    """Why renderer/model.py parses the glb itself: trimesh's scene graph places only
    the default scene's nodes (its geometry dict holds every mesh, unplaced)."""
    import trimesh

    scene = trimesh.load(str(glb), force="scene")
    placed = sorted(scene.graph.nodes_geometry)
    assert len(placed) == 7 and all(n.startswith("lod20/") for n in placed)


def test_missing_lod_is_an_input_error(glb):
    from gltf_thumbs.errors import InputError
    from gltf_thumbs.renderer import load_model

    with pytest.raises(InputError, match="no LOD 50.*lod20, lod7"):
        load_model(glb).lod(50)
    with pytest.raises(InputError, match="file not found"):
        load_model(glb.parent / "nope.glb")
    bad = glb.parent / "bad.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00\x10")
    with pytest.raises(InputError):
        load_model(bad)


def test_strips_and_fans():
    from gltf_thumbs.gltf.container import triangles as _triangles

    strip = np.array([0, 1, 2, 3, 3, 4, 4, 5, 6], np.uint32)  # two strips joined by degenerates
    tris = _triangles(strip, 5)
    assert tris.tolist() == [[0, 1, 2], [2, 1, 3], [4, 5, 6]]
    assert _triangles(np.array([0, 1, 2, 3], np.uint32), 6).tolist() == [[0, 1, 2], [0, 2, 3]]


def test_node_transforms():
    from gltf_thumbs.renderer.model import _node_matrix

    m = _node_matrix({"translation": [1, 2, 3], "rotation": [0, 0, np.sqrt(0.5), np.sqrt(0.5)],
                      "scale": [2, 2, 2]})  # fmt: skip
    np.testing.assert_allclose(m @ [1, 0, 0, 1], [1, 4, 3, 1], atol=1e-12)  # x -> 2y, then +t
    col = list(range(16))
    np.testing.assert_array_equal(_node_matrix({"matrix": col})[0], [0, 4, 8, 12])


@pytest.mark.gl
def test_render_api_arrays(glb):
    import gltf_thumbs

    images = gltf_thumbs.render(glb, lod=7, frames=3, size=64)
    assert len(images) == 3
    for im in images:
        assert im.shape == (64, 64, 3) and im.dtype == np.uint8
        assert (im[0, 0] == 255).all()  # white background
        assert (im.min(axis=2) < 200).mean() > 0.05  # the model is there
    assert not np.array_equal(images[0], images[1])  # the turntable turns
    rgba = gltf_thumbs.render(glb, frames=1, size=64, background="transparent")[0]
    assert rgba.shape == (64, 64, 4)
    assert rgba[0, 0, 3] == 0 and rgba[..., 3].max() == 255


@pytest.mark.gl
def test_framing_is_shared_and_fills_the_image(glb):
    """Every LOD gets the same camera (the box from the extras); the box stays
    inside the image at every azimuth and fills most of it at some."""
    from gltf_thumbs.renderer import RenderOptions, load_model, render_model

    model = load_model(glb)
    opts = RenderOptions(size=96, frames=8)
    masks = {
        lod.name: [f.part_ids >= 0 for f in render_model(model, lod.name, opts)]
        for lod in model.lods
    }
    for frames in masks.values():
        for m in frames:
            assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
        widest = max(np.ptp(np.nonzero(m.any(axis=0))[0]) for m in frames)
        assert widest > 0.55 * opts.size
    # coarse and fine LOD of the same model overlap almost everywhere
    for a, b in zip(masks["lod7"], masks["lod20"], strict=True):
        assert (a & b).sum() / (a | b).sum() > 0.7


@pytest.mark.gl
def test_source_uses_the_thumbnail_framing(tmp_path):
    """A source model rendered with the glb's bounds lines up with its thumbnail."""
    from dataclasses import replace

    from gltf_thumbs.renderer import RenderOptions, load_model, render_model

    src = tmp_path / "quad.obj"
    rm.write_obj(src, *rm.quadruped_source())
    coarse = {7: rm.figure_lods()[7]}
    glb = tmp_path / "quad.glb"
    v, _ = rm.quadruped_source()
    rm.write_glb(glb, coarse, np.stack([v.min(axis=0), v.max(axis=0)]))
    thumb = load_model(glb)
    source = replace(load_model(src), bounds=thumb.bounds)
    opts = RenderOptions(size=96, frames=4)
    for a, b in zip(render_model(thumb, 7, opts), render_model(source, None, opts), strict=True):
        ma, mb = a.part_ids >= 0, b.part_ids >= 0
        assert (ma & mb).sum() / (ma | mb).sum() > 0.8


def test_poster_prefers_more_parts_then_silhouette():
    from gltf_thumbs.renderer import Frame, View
    from gltf_thumbs.renderer.fallbacks import choose_poster, poster_score

    def frame(parts: int, area: int) -> Frame:
        ids = np.full((100, 100), -1, np.int16)
        ids.reshape(-1)[:area] = 0
        for k in range(1, parts):
            ids[90:95, 5 * k : 5 * k + 5] = k
        return Frame(View(0, 0), np.zeros((100, 100, 3), np.uint8), ids)

    frames = [frame(3, 4000), frame(5, 2000), frame(5, 3000), frame(2, 9000)]
    assert choose_poster(frames) == 2
    assert poster_score(frames[1]) == pytest.approx(5 + 0.2 + 4 * 25 / 10000)


@pytest.mark.gl
def test_fallbacks_from_one_call(glb, tmp_path):
    from PIL import Image

    from gltf_thumbs.renderer import RenderOptions
    from gltf_thumbs.renderer.fallbacks import write_fallbacks

    src = tmp_path / "quad.obj"
    rm.write_obj(src, *rm.quadruped_source())
    opts = RenderOptions(size=64, frames=4)
    out = write_fallbacks(glb, tmp_path / "r", opts=opts, compare=src)
    assert sorted(out.frames) == ["lod20", "lod7", "source"]
    assert all(len(v) == 4 and all(p.exists() for p in v) for v in out.frames.values())
    assert Image.open(out.poster).size == (64, 64)
    sheet = Image.open(out.contact)
    assert sheet.size == (64 + 4 * 128, 3 * 128)  # a row per LOD and the source
    anim = Image.open(out.animation)
    assert anim.format == "WEBP" and anim.n_frames == 4
    assert Image.open(out.compare).size == (3 * 64, 64)
    from gltf_thumbs.renderer import poster

    assert poster(glb, 7, size=48, frames=3).shape == (48, 48, 3)
    gif = write_fallbacks(glb, tmp_path / "g", lod=7, opts=opts, animation="gif")
    assert list(gif.frames) == ["lod7"]
    assert Image.open(gif.animation).n_frames == 4


@pytest.mark.gl
def test_cli(glb, tmp_path):
    from typer.testing import CliRunner

    from gltf_thumbs.cli.app import app

    runner = CliRunner()
    ok = runner.invoke(app, ["render", str(glb), "-o", str(tmp_path / "o"), "--frames", "2",
                             "--size", "48", "--lod", "7"])  # fmt: skip
    assert ok.exit_code == 0, ok.output
    assert (tmp_path / "o" / "lod7" / "frame_01.png").exists()
    assert (tmp_path / "o" / "turntable.webp").exists()
    for args, msg in [
        ([str(tmp_path / "nope.glb")], "file not found"),
        ([str(glb), "--background", "pink"], "--background"),
        ([str(glb), "--lod", "3"], "no LOD 3"),
    ]:
        bad = runner.invoke(app, ["render", *args, "-o", str(tmp_path / "x")])
        assert bad.exit_code == 2, bad.output
        assert msg in bad.output and "Traceback" not in bad.output


def test_backend_errors_say_what_to_install(monkeypatch):
    from gltf_thumbs.renderer import backend as render_backend

    with pytest.raises(render_backend.BackendError, match="unknown backend"):
        render_backend.choose("vulkan")
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(render_backend, "_have", lambda lib: False)
    with pytest.raises(render_backend.BackendError, match="libosmesa6.*libegl1"):
        render_backend.choose("auto")


@pytest.mark.skipif(
    not (CORPUS / "misc" / "teapot.obj").exists(),
    reason=f"corpus not found at {CORPUS} (set GLTF_THUMBS_CORPUS)",
)
@pytest.mark.gl
@pytest.mark.corpus
def test_corpus_source_open_mesh():
    """An open source model (the teapot) renders, its inside too (double-sided)."""
    import gltf_thumbs

    im = gltf_thumbs.render(CORPUS / "misc" / "teapot.obj", frames=1, size=64)[0]
    assert (im.min(axis=2) < 230).mean() > 0.1


@pytest.mark.gl
def test_quantized_glb_renders_like_the_float_one(tmp_path):
    """KHR_mesh_quantization (int16 positions, int8 normals, dequantized by the
    LOD root node's TRS) reads back to the same triangles and the same pixels."""
    import inspect

    import golden_cases as gc

    from gltf_thumbs.example import write_obj
    from gltf_thumbs.gltf.glb import glb_bytes
    from gltf_thumbs.pipeline import convert, source_info

    if "quantize" not in inspect.signature(glb_bytes).parameters:
        pytest.skip("the writer has no quantized output")
    src = tmp_path / "figure.obj"
    write_obj(str(src))
    r = convert(src, None, lods=(7, 20))
    info = source_info(src, r.mesh)
    (tmp_path / "f.glb").write_bytes(glb_bytes(r.descriptor, r.geometry, info))
    (tmp_path / "q.glb").write_bytes(glb_bytes(r.descriptor, r.geometry, info, quantize=True))
    plain, quant = gc.render_sheets(tmp_path / "f.glb"), gc.render_sheets(tmp_path / "q.glb")
    for lod in plain:
        assert not any(d.failed for d in gc.compare(quant[lod], plain[lod])), lod
