"""The instanced glb (``convert --instanced``): EXT_mesh_gpu_instancing d-cylinders.

Models: the bundled example figure and the generated table of test_viewers,
converted with LODs 7, 20, 50, ``--split`` and ``--instanced``. Checked: the
Khronos validator reports nothing; our renderer draws each LOD of the
instanced file with the silhouette of the baked file (IoU >= 0.95 at two
azimuths) and every shown part in its own colour; three.js (GLTFLoader in
headless Chromium, through the gallery's view.js) draws it like our
renderer does (test_viewers' tolerance: silhouette and colour) and with the
silhouette of the baked file; ``regenerate`` reproduces both outputs byte
for byte; ``inspect`` counts the instances; the gallery draws the
instanced file when it is there.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_valid
from test_viewers import AZIMUTHS, ELEVATION, _pyrender, _table_obj, _three_shots, browser, compare  # noqa: F401

from gltf_thumbs.gltf.glb import part_colour
from gltf_thumbs.gltf.instanced import EXTENSION, instanced_path

IOU_MIN = 0.95


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    from gltf_thumbs import example
    from gltf_thumbs.options import InstancedOptions, Options, WriteOptions
    from gltf_thumbs.pipeline import convert

    d = tmp_path_factory.mktemp("instanced")
    example.write_obj(str(d / "figure.obj"))
    _table_obj(d / "table.obj")
    opts = dataclasses.replace(Options(), write=WriteOptions(split=True),
                               instanced=InstancedOptions(enabled=True))  # fmt: skip
    for name in ("figure", "table"):
        convert(d / f"{name}.obj", d / f"{name}.glb", lods=(7, 20, 50), options=opts)
    return {name: d / f"{name}.glb" for name in ("figure", "table")}


def _json(path: Path) -> dict:
    from gltf_thumbs.gltf.glb import read_glb

    return read_glb(path, require_descriptor=False).gltf


def _silhouette(frame) -> np.ndarray:
    return frame.image[..., 3] >= 128


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.mark.parametrize("name", ["figure", "table"])
def test_validator_clean_and_extension_declared(models, name):
    inst = instanced_path(models[name])
    files = [inst, *sorted(inst.parent.glob(f"{inst.stem}.lod*.glb"))]
    assert len(files) == 4
    assert_valid(*files)
    for f in files:
        gltf = _json(f)
        assert EXTENSION in gltf["extensionsUsed"] and EXTENSION in gltf["extensionsRequired"]
        nodes = [n for n in gltf["nodes"] if EXTENSION in n.get("extensions", {})]
        assert nodes and all(
            set(n["extensions"][EXTENSION]["attributes"]) == {"TRANSLATION", "ROTATION", "SCALE", "_COLOR_0"}
            for n in nodes
        )  # fmt: skip


@pytest.mark.parametrize("name", ["figure", "table"])
@pytest.mark.gl
def test_renderer_draws_the_baked_silhouette_in_part_colours(models, name):
    from gltf_thumbs.gltf.summary import summary
    from gltf_thumbs.renderer import load_model

    glb, inst = models[name], instanced_path(models[name])
    info = {lod["name"]: lod for lod in summary(glb)["lods"]}
    report = []
    for lod in info:
        for az in AZIMUTHS:
            iou = _iou(_silhouette(_pyrender(inst, lod, az, ELEVATION)),
                       _silhouette(_pyrender(glb, lod, az, ELEVATION)))  # fmt: skip
            report.append(f"{lod} az {az:.0f}: {iou:.3f}")
            assert iou >= IOU_MIN, (lod, az, iou)
        # every shown part in its colour (instance _COLOR_0 times the white material)
        drawn = {
            tuple(np.round(np.asarray(p.color[:3]) * 100).astype(int))
            for p in load_model(inst).lod(lod).parts
        }
        want = {
            tuple(np.round(np.asarray(part_colour(p)) * 100).astype(int))
            for p in info[lod]["parts_kept"]
        }
        assert drawn == want, (lod, drawn, want)
    print(f"\n{name} instanced vs baked (ours): " + "; ".join(report))


@pytest.mark.browser
@pytest.mark.gl
def test_three_draws_instanced_like_our_renderer_and_the_baked_file(models, browser):  # noqa: F811
    glb = models["figure"]
    inst = instanced_path(glb)
    lods = ["lod7", "lod20", "lod50"]
    res = _three_shots(browser, inst, [(lod, az, ELEVATION) for lod in lods for az in AZIMUTHS])
    assert sorted(res["lods"]) == sorted(lods)
    report = []
    for s in res["shots"]:
        ours = compare(s["image"], _pyrender(inst, s["lod"], s["az"], s["el"]))
        baked = _iou(
            s["image"][..., 3] >= 128, _silhouette(_pyrender(glb, s["lod"], s["az"], s["el"]))
        )
        report.append(f"{s['lod']} az {s['az']:.0f}: vs ours IoU {ours['iou']:.3f} "
                      f"mean {ours['mean']:.2f}, vs baked IoU {baked:.3f}")  # fmt: skip
        # colours within tolerance of ours means three.js applied the instance colours
        assert ours["ok"], (s["lod"], s["az"], ours)
        assert baked >= IOU_MIN, (s["lod"], s["az"], baked)
    print("\nthree.js instanced: " + "; ".join(report))


def test_regenerate_reproduces_both_outputs(models, tmp_path):
    from gltf_thumbs.pipeline import regenerate

    glb = models["figure"]
    for src in (glb, instanced_path(glb)):  # either file holds the settings and descriptor
        out = tmp_path / f"r_{src.stem.replace('.', '_')}.glb"
        regenerate(src, out, lods=(7, 20, 50))
        assert out.read_bytes() == glb.read_bytes()
        assert instanced_path(out).read_bytes() == instanced_path(glb).read_bytes()


def test_inspect_counts_instances(models):
    from gltf_thumbs.gltf.summary import summary

    info = summary(instanced_path(models["figure"]))
    assert info["instanced"] and not summary(models["figure"])["instanced"]
    for lod in info["lods"]:
        assert lod["instances"] == lod["cylinders"] >= lod["budget"]  # one per part at least
        # every instance draws a closed 12-segment tube: 2 x 12 side + 2 x 10 cap triangles
        assert lod["triangles"] == 44 * lod["instances"]


def test_gallery_draws_the_instanced_file(models, tmp_path):
    import shutil

    from gltf_thumbs.gallery.page import GalleryOptions, build_gallery

    folder = tmp_path / "lib"
    folder.mkdir()
    for f in models["figure"].parent.glob("figure*.glb"):
        shutil.copy(f, folder / f.name)
    gallery = build_gallery(
        folder, folder / "index.html", GalleryOptions(render_missing=False, sprite_size=0)
    )
    assert gallery.models == 1  # the instanced and --split files are not models of their own
    data = next((folder / "index_files" / "models").glob("*.js")).read_text()
    b64 = re.search(r'"([A-Za-z0-9+/=]{100,})"', data).group(1)
    assert base64.b64decode(b64) == (folder / "figure.instanced.glb").read_bytes()
    html = (folder / "index.html").read_text()
    assert json.dumps("figure.glb")[1:-1] in html  # the download link is the baked file


def test_instance_rotations_round_to_the_nearest_matrix():
    """ROTATION is normalized int8; three.js composes the instance matrix from the
    decoded quaternion without normalizing it, so each quaternion takes the rounding
    whose matrix is nearest the rotation: never worse than plain rounding, and for
    some much better (measured on 2000 random rotations: worst 0.034 -> 0.024)."""
    from gltf_thumbs.gltf.rotation import quantized, rotation_matrix

    q = np.random.default_rng(0).normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]

    def error(c):
        return np.sqrt(((rotation_matrix(c / 127) - rotation_matrix(q)) ** 2).sum(axis=(1, 2)))

    ours, plain = error(quantized(q, 127)), error(np.round(q * 127))
    assert (ours <= plain + 1e-12).all()
    assert ours.max() < 0.025 < plain.max()
    assert np.abs(quantized(q, 127)).max() <= 127
