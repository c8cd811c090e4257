"""Golden-image regression: render the cases of tests/golden_cases.py again and
compare them with the reviewed images in golden/.

THE MEASURE (tests/golden_cases.py ``compare``): a pixel differs when any of
its channels differs by more than PIXEL_THRESHOLD = 16 levels (of 255); a view
(256 x 256 px) fails when its differing pixels hold a solid 3 x 3 block (a
differing pixel whose 8 neighbours all differ too). Every view of every LOD
is judged alone.

Why: a software rasterizer's last bits move shading by a few levels (under
the threshold) and flip the supersampled coverage of edge pixels, a rim 1-2 px
wide that never holds a solid 3 x 3 block; a visible change of the geometry at
256 px is at least 3 px across. The tests below show both sides: an EGL render
and a render with the camera turned by 0.05 deg pass, a part moved by 2% of
the model's size and a missing d-cylinder fail. On failure the new render, the
golden image and a diff image (differing pixels in red) are written to
tests/_failures/.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import golden_cases as gc
import numpy as np
import pytest

pytestmark = [pytest.mark.gl, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


@pytest.fixture(scope="session")
def built(tmp_path_factory) -> dict[str, Path]:
    """Every case's glb, built once per session."""
    folder = tmp_path_factory.mktemp("golden")
    return {case.name: gc.build(case, folder) for case in gc.CASES}


def _golden_names() -> list[str]:
    return sorted(p.stem for p in gc.GOLDEN.glob("*.png"))


def _check(name: str, sheet: np.ndarray, allow_solid: int = 0) -> list[float]:
    path = gc.GOLDEN / f"{name}.png"
    if not path.exists():
        gc.save_failure(name, sheet, None)
        pytest.fail(f"no golden image {path}: run `make golden` and review it", pytrace=False)
    old = gc.load_png(path)
    diffs = gc.compare(sheet, old)
    if any(d.solid > allow_solid for d in diffs):
        new = gc.save_failure(name, sheet, old)
        pytest.fail(
            f"{name}: views changed ({gc.summary(diffs)}; a solid 3x3 block of pixels differing "
            f"by > {gc.PIXEL_THRESHOLD} fails); see {new} and the _diff.png beside it; "
            "if the change is intended, run `make golden` and review the images",
            pytrace=False,
        )
    return diffs


def test_every_case_has_golden_images(built):
    expected = set()
    for case in gc.CASES:
        expected |= {f"{case.name}_{lod}" for lod in gc.render_sheets(built[case.name])}
    assert expected == set(_golden_names()), "golden/ does not match the cases: run `make golden`"


@pytest.mark.parametrize("case", [c.name for c in gc.CASES])
def test_golden(built, case):
    for lod, sheet in gc.render_sheets(built[case]).items():
        _check(f"{case}_{lod}", sheet)


# --- the measure absorbs rasterizer noise ---------------------------------


def test_tiny_camera_turn_passes(built):
    """Every vertex moves on screen by a fraction of a pixel: the edge rim only."""
    from gltf_thumbs.renderer import View, load_model, render_model

    model = load_model(built["figure"])
    for lod in model.lods:
        views = [View(v.azimuth + 0.05, v.elevation) for v in gc.views()]
        sheet = np.hstack([f.image for f in render_model(model, lod.name, gc.options(), views)])
        diffs = _check(f"figure_{lod.name}", sheet)
        print(f"figure {lod.name}, camera turned 0.05 deg: {gc.summary(diffs)}")


def test_egl_render_passes(built, tmp_path):
    """Another GL path (EGL: framebuffer objects with 4x MSAA on top of the 2x2
    supersampling) gives the same images within the measure, for every case."""
    from ctypes.util import find_library

    if find_library("EGL") is None:
        pytest.skip("libEGL not installed")
    out = tmp_path / "egl.npz"
    code = (
        "import sys, numpy as np; from pathlib import Path; "
        "import golden_cases as gc; s = {}; "
        "[s.update({f'{Path(g).stem}_{k}': v for k, v in gc.render_sheets(Path(g)).items()}) "
        "for g in sys.argv[2:]]; np.savez(sys.argv[1], **s)"
    )
    path = os.pathsep.join([str(gc.ROOT), str(gc.ROOT / "tests"), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", PYTHONPATH=path.rstrip(os.pathsep))
    args = [str(out), *map(str, built.values())]
    subprocess.run([sys.executable, "-c", code, *args], check=True, env=env, timeout=180)
    sheets = np.load(out)
    assert len(sheets.files) == len(_golden_names())
    for name in sheets.files:
        # EGL's 4x MSAA also blends the part-index outline: at a part's root on the body
        # (the quadruped's tail at LOD 7) that rim can close one 3x3 block. One solid pixel
        # per view is allowed here only; a moved part or a missing d-cylinder gives 2 to
        # >1000 (golden_cases.py), and the OSMesa comparisons above allow none.
        print(f"{name}, EGL: {gc.summary(_check(name, sheets[name], allow_solid=1))}")


# --- ... and fails on small real changes -----------------------------------


def _move_node(glb: Path, out: Path, node_name: str, offset) -> None:
    """Copy a glb with one node moved by ``offset`` in world units (edits the JSON
    chunk only). The offset is taken into the parent's frame: with quantized
    positions the LOD root node carries the dequantizing scale."""
    from gltf_thumbs.renderer.model import _node_matrix

    data = glb.read_bytes()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + jlen])
    nodes = doc["nodes"]
    index = next((i for i, n in enumerate(nodes) if n.get("name") == node_name), None)
    if index is None:  # a part of a joined strip (gltf/layout.py): give it a node of its own
        index = _part_node(doc, node_name)
    parent, i = np.eye(4), index
    while (
        up := next((j for j, n in enumerate(nodes) if i in n.get("children", [])), None)
    ) is not None:
        parent, i = _node_matrix(nodes[up]) @ parent, up
    local = np.linalg.solve(parent[:3, :3], np.asarray(offset, float))
    node = nodes[index]
    if "matrix" in node:
        node["matrix"][12:15] = (np.asarray(node["matrix"][12:15]) + local).tolist()
    else:
        node["translation"] = (np.asarray(node.get("translation", [0.0] * 3)) + local).tolist()
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    rest = data[20 + jlen :]
    out.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + len(rest))
                    + struct.pack("<II", len(js), 0x4E4F534A) + js + rest)  # fmt: skip


def _part_node(doc: dict, name: str) -> int:
    """Take part ``lod<N>/part<NN>`` out of its primitive (its ``extras.parts`` range,
    which is all the renderer draws) into a new node beside its mesh's node, drawing
    the same strip range; returns the new node."""
    lod, part = name.rsplit("/part", 1)
    nodes = doc["nodes"]
    root = next(i for i, n in enumerate(nodes) if n.get("name") == lod)
    holders = [root] if "mesh" in nodes[root] else nodes[root]["children"]
    for h in holders:
        mesh = doc["meshes"][nodes[h]["mesh"]]
        for prim in mesh["primitives"]:
            found = [r for r in prim["extras"]["parts"] if r[0] == int(part)]
            if found:
                break
        if found:
            break
    _, first, count = found[0]
    prim["extras"]["parts"].remove(found[0])
    if not prim["extras"]["parts"]:  # nothing left of it
        mesh["primitives"].remove(prim)
    acc = dict(doc["accessors"][prim["indices"]])
    size = {5121: 1, 5123: 2, 5125: 4}[acc["componentType"]]
    acc.update(byteOffset=acc.get("byteOffset", 0) + first * size, count=count)
    doc["accessors"].append(acc)
    doc["meshes"].append({"primitives": [{**prim, "indices": len(doc["accessors"]) - 1,
                                          "extras": {}}]})  # fmt: skip
    holder = {k: v for k, v in nodes[h].items() if k in ("translation", "scale")}
    nodes.append({"name": name, "mesh": len(doc["meshes"]) - 1, **holder})
    if h == root:  # the LOD node held the mesh: the part's node hangs from the scene
        scene = next(sc for sc in doc["scenes"] if root in sc["nodes"])
        scene["nodes"].append(len(nodes) - 1)
    else:
        nodes[root]["children"].append(len(nodes) - 1)
    return len(nodes) - 1


def _solid(sheets: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> dict[str, int]:
    """LOD -> solid differing pixels of its worst view against ``ref``."""
    return {lod: max(d.solid for d in gc.compare(sheets[lod], ref[lod])) for lod in sheets}


@pytest.fixture(scope="session")
def references(built) -> dict[str, dict[str, np.ndarray]]:
    """This session's renders of the unchanged cases (the changed renders are
    compared with these, so the proofs hold even while golden/ is stale)."""
    return {name: gc.render_sheets(glb) for name, glb in built.items()}


@pytest.mark.parametrize("case", ["figure", "cylinders"])
def test_part_moved_by_2_percent_fails(built, references, tmp_path, case):
    """Move one limb part by 2% of the bounding-box diagonal, sideways (x), in every LOD."""
    from gltf_thumbs.renderer import load_model

    model = load_model(built[case])
    step = 0.02 * float(np.linalg.norm(model.bounds[1] - model.bounds[0]))
    moved = built[case]
    for lod in model.lods:  # the same part in every LOD
        out = tmp_path / f"{lod.name}.glb"
        part = next(p.name for p in lod.parts if p.name.endswith("part02"))
        _move_node(moved, out, part, (step, 0.0, 0.0))
        moved = out
    solid = _solid(gc.render_sheets(moved), references[case])
    print(f"{case}: part02 moved by {step:.4f} (2% of the diagonal): solid pixels {solid}")
    assert all(n > 0 for n in solid.values()), solid


def test_missing_cylinder_fails_direct(references, tmp_path):
    """Drop one d-cylinder (a leg's middle one) from lod20 of the directly written glb."""
    import render_models as rm

    lods = rm.figure_lods()
    bounds = rm.figure_bounds(lods)
    leg = lods[20][2]
    lods[20][2] = leg[:1] + leg[2:]
    glb = tmp_path / "missing.glb"
    rm.write_glb(glb, lods, bounds)
    solid = _solid(gc.render_sheets(glb), references["cylinders"])
    print(f"cylinders: one of lod20's d-cylinders left out: solid pixels {solid}")
    assert solid["lod20"] > 0
    assert solid["lod7"] == 0  # the untouched LOD still passes


def test_missing_cylinder_fails_converter(tmp_path):
    """Rebuild the figure's glb through the converter's own geometry and writer
    stages with one d-cylinder of lod50 left out, for each d-cylinder in turn.
    Every removal that is visible (changes more than 0.05% of a view's pixels
    by more than the threshold) must fail; removals that change fewer pixels
    are d-cylinders hidden inside other parts. At least 90% must fail."""
    from gltf_thumbs.example import write_obj
    from gltf_thumbs.gltf.glb import glb_bytes
    from gltf_thumbs.pipeline import convert, source_info
    from gltf_thumbs.renderer import load_model, render_model
    from gltf_thumbs.stages.geometry import build_geometry

    def sheet(glb: Path, lod: str) -> np.ndarray:
        frames = render_model(load_model(glb), lod, gc.options(), gc.views())
        return np.hstack([f.image for f in frames])

    src = tmp_path / "figure.obj"
    write_obj(str(src))
    result = convert(src, tmp_path / "figure.glb", lods=gc.LODS)
    thumbs = list(result.geometry.thumbnails)
    k = next(i for i, t in enumerate(thumbs) if t.budget == max(gc.LODS))
    fine = thumbs[k]
    ref = sheet(tmp_path / "figure.glb", fine.name)
    rows = []
    for drop in range(len(fine.cylinders)):
        thumbs[k] = replace(fine, cylinders=fine.cylinders[:drop] + fine.cylinders[drop + 1 :])
        geometry = build_geometry(result.descriptor, thumbs)
        glb = tmp_path / "missing.glb"
        glb.write_bytes(glb_bytes(result.descriptor, geometry, source_info(src, result.mesh)))
        diffs = gc.compare(sheet(glb, fine.name), ref)
        rows.append((max(d.share for d in diffs), max(d.solid for d in diffs)))
    caught = sum(solid > 0 for _, solid in rows)
    print(f"figure {fine.name}: {caught} of {len(rows)} single d-cylinder removals fail; "
          f"(worst share, solid px) per removal: {[(round(a, 5), b) for a, b in rows]}")  # fmt: skip
    missed_visible = [(i, a) for i, (a, solid) in enumerate(rows) if solid == 0 and a > 0.0005]
    assert not missed_visible, missed_visible
    assert caught >= 0.9 * len(rows), rows
