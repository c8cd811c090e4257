"""Our glbs in viewers we did not write: three.js, f3d, trimesh, pygltflib, the validator.

Models: the bundled example figure (gltf_thumbs.example), a generated
table (a box top on four cylinder legs, five pieces) and a board beside a
ball (two vertex views: the board's box int16, the ball's int8), each converted by the
pipeline with LODs 7, 20, 50 and ``--split`` (so triangle strips, mode 5,
shared interleaved vertices, one scene per LOD).

three.js (GLTFLoader in headless Chromium, SwiftShader WebGL) loads every LOD
scene through gltf_thumbs/gallery/web/view.js, the gallery's own view code, with the
renderer's camera and lights, and is compared with our pyrender frame of the
same view (azimuths 30 and 150, elevation 20, 256 px, transparent background).
Tolerance, stated: silhouette IoU >= 0.95 (alpha >= 50%), and over the pixels
both call the model's, away (3 px) from pyrender's part and depth outlines
(which three.js does not draw), mean absolute RGB difference <= 8 / 255 and
95th percentile <= 20 / 255. Measured on this machine: IoU 0.978-0.993, mean
2.2-3.1, p95 4-5. A negative control shows the comparison can fail: the same
three.js image against pyrender 30 deg further round is out of tolerance.
On failure both images and their difference go to tests/_failures/.

f3d (pip ``f3d``, offscreen EGL) renders every file (the whole glb, its
default scene, and each per-LOD split file); since f3d reads the strips,
each render must equal, pixel for pixel up to 2 levels, f3d's render of the
same file rewritten with the strips expanded to plain triangles (mode 4).
trimesh and pygltflib read each file, and write it back, with the same
triangles as our reader; the Khronos validator reports nothing on any file.
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import chromium
import numpy as np
import pytest
from helpers import ROOT, assert_valid

# every test here converts the two models first and runs a viewer we did not write
pytestmark = pytest.mark.slow

FAILURES = ROOT / "tests" / "_failures"
WEB = ROOT / "gltf_thumbs" / "gallery" / "web"
IOU_MIN, MEAN_MAX, P95_MAX = 0.95, 8.0, 20.0
AZIMUTHS, ELEVATION, SIZE = (30.0, 150.0), 20.0, 256


# ---- models ----------------------------------------------------------------------------


def _table_obj(path: Path) -> Path:
    import trimesh

    parts = [trimesh.creation.box((1.2, 0.1, 0.8)).apply_translation((0, 0.75, 0))]
    for x in (-0.5, 0.5):
        for z in (-0.3, 0.3):
            leg = trimesh.creation.cylinder(0.05, 0.7, sections=16)
            leg.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
            parts.append(leg.apply_translation((x, 0.35, z)))
    trimesh.util.concatenate(parts).export(path)
    return path


def _plate_ball_obj(path: Path) -> Path:
    """A board 12 mm thick beside a ball: the board's box int16, the ball's int8."""
    import trimesh

    board = trimesh.creation.box((1.0, 0.8, 0.012)).subdivide_to_size(0.1)  # faces the camera
    ball = trimesh.creation.icosphere(2, 0.15).apply_translation((1.2, 0, 0))
    trimesh.util.concatenate([board, ball]).export(path)
    return path


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    from gltf_thumbs import example
    from gltf_thumbs.gltf.glb import read_glb
    from gltf_thumbs.options import Options, WriteOptions
    from gltf_thumbs.pipeline import convert

    d = tmp_path_factory.mktemp("viewers")
    example.write_obj(str(d / "figure.obj"))
    _table_obj(d / "table.obj")
    _plate_ball_obj(d / "plates.obj")
    opts = dataclasses.replace(Options(), write=WriteOptions(split=True))
    out = {}
    for name in ("figure", "table", "plates"):
        convert(d / f"{name}.obj", d / f"{name}.glb", lods=(7, 20, 50), options=opts)
        out[name] = d / f"{name}.glb"
    out["figure.lod7"] = d / "figure.lod7.glb"  # colours per vertex (COLOR_0), int16
    out["table.lod7"] = d / "table.lod7.glb"  # COLOR_0 with int8 positions
    for name, ctype in (("figure.lod7", 5122), ("table.lod7", 5120)):
        g = read_glb(out[name], require_descriptor=False).gltf
        prims = [p for m in g["meshes"] for p in m["primitives"]]
        assert all("COLOR_0" in p["attributes"] for p in prims)
        types = {g["accessors"][p["attributes"]["POSITION"]]["componentType"] for p in prims}
        assert types == {ctype}, (name, types)
    views = read_glb(out["plates"], require_descriptor=False).gltf["bufferViews"]
    assert sorted(v["byteStride"] for v in views if "byteStride" in v) == [8, 12]
    return out


def _files(glb: Path) -> list[Path]:
    """The glb and its per-LOD split files."""
    return [glb, *sorted(glb.parent.glob(f"{glb.stem}.lod*.glb"))]


def _strip_free_copy(src: Path, dst: Path) -> Path:
    """``src`` with every triangle strip rewritten as a triangle list (pygltflib)."""
    import pygltflib as g

    from gltf_thumbs.gltf.glb import read_glb
    from gltf_thumbs.stages.geometry import strip_to_triangles

    contents = read_glb(src, require_descriptor=False)
    gl = g.GLTF2().load_binary(str(src))
    blob = bytearray(gl.binary_blob())
    for mesh in gl.meshes:
        for prim in mesh.primitives:
            if prim.mode != 5:
                continue
            tri = strip_to_triangles(contents.accessor(prim.indices)).astype(np.uint32).ravel()
            blob.extend(b"\0" * (-len(blob) % 4))
            gl.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=tri.nbytes,
                                               target=g.ELEMENT_ARRAY_BUFFER))  # fmt: skip
            blob.extend(tri.tobytes())
            gl.accessors.append(g.Accessor(bufferView=len(gl.bufferViews) - 1, type="SCALAR",
                                           componentType=g.UNSIGNED_INT, count=int(tri.size)))  # fmt: skip
            prim.indices, prim.mode = len(gl.accessors) - 1, 4
    blob.extend(b"\0" * (-len(blob) % 4))
    gl.buffers[0].byteLength = len(blob)
    gl.set_binary_blob(bytes(blob))
    gl.save_binary(str(dst))
    return dst


def _our_triangles(path: Path, scene: str | None = None) -> np.ndarray:
    """(n, 3, 3) float64 world-space triangles of one scene by our reader, sorted."""
    from gltf_thumbs.renderer import load_model

    lod = load_model(path).lod(scene)
    tris = np.concatenate([p.positions[p.faces] for p in lod.parts]).astype(np.float64)
    return _canonical(tris)


def _canonical(tris: np.ndarray) -> np.ndarray:
    """Triangles as a sorted array, each starting at its smallest corner (winding kept).
    Triangles with two corners at one point draw nothing and are left out (a strip's
    joins, and a cap's corner where a ring closes on itself, repeat a position)."""
    tris = np.round(np.asarray(tris, np.float64), 5)
    same = (tris[:, 0] == tris[:, 1]) | (tris[:, 1] == tris[:, 2]) | (tris[:, 0] == tris[:, 2])
    tris = tris[~same.all(axis=1)]
    out = np.empty_like(tris)
    for k, t in enumerate(tris):
        i = min(range(3), key=lambda j: tuple(t[j]))
        out[k] = np.roll(t, -i, axis=0)
    flat = out.reshape(len(out), 9)
    return flat[np.lexsort(flat.T[::-1])]


# ---- three.js ----------------------------------------------------------------------------

VIEW_HTML = f"""<!doctype html><html><body style="margin:0;background:#fff">
<canvas id="c" width="{SIZE}" height="{SIZE}"></canvas>
<script src="{(WEB / "vendor" / "three.bundle.js").as_uri()}"></script>
<script src="{(WEB / "view.js").as_uri()}"></script></body></html>"""

RENDER_JS = """async ({b64, size, shots}) => {
  const canvas = document.getElementById('c');
  if (!window.R) {
    window.R = GTView.makeRenderer(canvas, {preserveDrawingBuffer: true});
    R.setPixelRatio(1); R.setSize(size, size, false);
  }
  const gltf = await GTView.parseGlb(GTView.base64ToBuffer(b64));
  const v = new GTView.ThumbView(gltf, {});
  const out = [];
  for (const [lod, az, el] of shots) {
    v.setLod(lod); v.setView(az, el);
    let tris = 0;
    v.shown.root.traverse((m) => {
      if (!m.isMesh) return;
      const ix = m.geometry.index.array;
      for (let i = 0; i + 2 < ix.length; i += 3)
        if (ix[i] !== ix[i + 1] && ix[i + 1] !== ix[i + 2] && ix[i] !== ix[i + 2]) tris++;
    });
    R.clear(); R.render(v.scene, v.camera);
    out.push({lod, az, el, tris, png: canvas.toDataURL('image/png')});
  }
  return {lods: v.lodNames(), revision: GTView.revision, shots: out};
}"""


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    why = chromium.missing()
    if why:
        pytest.skip(why)
    page_path = tmp_path_factory.mktemp("three") / "view.html"
    page_path.write_text(VIEW_HTML)
    with chromium.launch(viewport=(SIZE, SIZE)) as (ctx, _):
        page = ctx.new_page()
        errors = chromium.watch_console(page)
        page.goto(page_path.as_uri())
        yield page, errors


def _three_shots(browser, glb: Path, shots: list[tuple[str, float, float]]) -> dict:
    from PIL import Image

    page, errors = browser
    b64 = base64.b64encode(glb.read_bytes()).decode()
    del errors[:]
    res = page.evaluate(RENDER_JS, {"b64": b64, "size": SIZE, "shots": [list(s) for s in shots]})
    assert errors == [], f"three.js console errors for {glb.name}: {errors}"
    for s in res["shots"]:
        png = base64.b64decode(s.pop("png").split(",", 1)[1])
        s["image"] = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))
    return res


def _pyrender(glb: Path, lod: str, az: float, el: float):
    from gltf_thumbs.renderer import RenderOptions, View, load_model, render_views

    model = load_model(glb)
    opts = dataclasses.replace(RenderOptions(), size=SIZE, background="transparent")
    return render_views(model.lod(lod), model.bounds, [View(az, el)], opts)[0]


def compare(web: np.ndarray, frame) -> dict:
    """Silhouette IoU and colour differences of a three.js image and a pyrender Frame."""
    from scipy import ndimage

    py, ids = frame.image, frame.part_ids
    mw, mp = web[..., 3] >= 128, py[..., 3] >= 128
    iou = float((mw & mp).sum() / max((mw | mp).sum(), 1))
    edge = np.zeros(ids.shape, bool)
    for axis in (0, 1):
        d = np.diff(ids, axis=axis) != 0
        lo = [slice(None)] * 2
        hi = [slice(None)] * 2
        lo[axis], hi[axis] = slice(None, -1), slice(1, None)
        edge[tuple(lo)] |= d
        edge[tuple(hi)] |= d
    inner = mw & mp & ~ndimage.binary_dilation(edge, iterations=3)
    diff = np.abs(web[..., :3].astype(np.int16) - py[..., :3].astype(np.int16))[inner]
    mean = float(diff.mean()) if diff.size else 255.0
    p95 = float(np.percentile(diff, 95)) if diff.size else 255.0
    ok = iou >= IOU_MIN and mean <= MEAN_MAX and p95 <= P95_MAX
    return {"iou": iou, "mean": mean, "p95": p95, "pixels": int(inner.sum()), "ok": ok}


def _save_failure(name: str, web: np.ndarray, py: np.ndarray) -> Path:
    from PIL import Image

    FAILURES.mkdir(parents=True, exist_ok=True)
    diff = np.abs(web.astype(np.int16) - py.astype(np.int16)).astype(np.uint8)
    diff[..., 3] = 255
    path = FAILURES / f"three_vs_pyrender_{name}.png"
    Image.fromarray(np.hstack([web, py, diff])).save(path)
    return path


@pytest.mark.parametrize("name", ["figure", "table", "figure.lod7", "table.lod7", "plates"])
@pytest.mark.browser
@pytest.mark.gl
def test_three_loads_every_lod_and_matches_pyrender(models, browser, name):
    from gltf_thumbs.gltf.summary import summary

    glb = models[name]
    info = summary(glb)
    lods = [lod["name"] for lod in info["lods"]]
    shots = [(lod, az, ELEVATION) for lod in lods for az in AZIMUTHS]
    res = _three_shots(browser, glb, shots)
    assert sorted(res["lods"]) == sorted(lods)
    tris = {lod["name"]: lod["triangles"] for lod in info["lods"]}
    report = []
    for s in res["shots"]:
        # GLTFLoader turned the strips into the same triangles (degenerate joins aside)
        assert s["tris"] == tris[s["lod"]], (s["lod"], s["tris"], tris[s["lod"]])
        frame = _pyrender(glb, s["lod"], s["az"], s["el"])
        m = compare(s["image"], frame)
        report.append(
            f"{s['lod']} az {s['az']:.0f}: IoU {m['iou']:.3f} mean {m['mean']:.2f} p95 {m['p95']:.0f}"
        )
        if not m["ok"]:
            path = _save_failure(f"{name}_{s['lod']}_{s['az']:.0f}", s["image"], frame.image)
            pytest.fail(f"{name} {s['lod']} az {s['az']}: {m} out of tolerance; see {path}")
    print(f"\n{name}: " + "; ".join(report))


@pytest.mark.browser
@pytest.mark.gl
def test_three_comparison_can_fail(models, browser):
    """Negative control: a view 30 deg off is out of tolerance."""
    glb = models["figure"]
    res = _three_shots(browser, glb, [("lod50", 30.0, ELEVATION)])
    m = compare(res["shots"][0]["image"], _pyrender(glb, "lod50", 60.0, ELEVATION))
    assert not m["ok"], m


def test_vendored_three_is_the_pinned_npm_package(tmp_path):
    pinned = json.loads((ROOT / "tools" / "package.json").read_text())["dependencies"]["three"]
    bundle = WEB / "vendor" / "three.bundle.js"
    assert f"npm three@{pinned}," in bundle.read_text()[:300]
    assert "MIT License" in (WEB / "vendor" / "LICENSE.three.txt").read_text()
    if not (ROOT / "tools" / "node_modules" / ".bin" / "esbuild").exists():
        pytest.skip("esbuild not installed (make setup): cannot rebuild the bundle to compare")
    out = tmp_path / "three.bundle.js"
    subprocess.run(["bash", str(ROOT / "scripts" / "vendor_three.sh"), str(out)], check=True,
                   capture_output=True, timeout=120)  # fmt: skip
    assert out.read_bytes() == bundle.read_bytes(), "run scripts/vendor_three.sh and commit"


# ---- f3d ----------------------------------------------------------------------------------

F3D_SCRIPT = r"""
import sys, numpy as np, f3d
f3d.Log.set_verbose_level(f3d.Log.VerboseLevel.QUIET)
out = []
for path in sys.argv[1:]:
    eng = f3d.Engine.create_egl()
    eng.window.size = (256, 256)
    eng.scene.add(path)
    img = eng.window.render_to_image()
    a = np.frombuffer(bytes(img.content), np.uint8).reshape(img.height, img.width, img.channel_count)
    np.save(path + ".f3d.npy", a[::-1].copy())
    out.append(path)
print("\n".join(out))
"""


def _f3d_render(paths: list[Path]) -> list[np.ndarray]:
    import importlib.util

    # f3d is only imported in a child process: its wheel bundles an OpenSSL newer than
    # Debian 12's, and once the test process has loaded the system libssl (Playwright
    # and urllib do), importing f3d here fails with "OPENSSL_3.2.0 not found".
    if importlib.util.find_spec("f3d") is None:
        pytest.skip("f3d is not installed (make setup)")
    env = dict(os.environ, PYOPENGL_PLATFORM="egl")
    proc = subprocess.run([sys.executable, "-c", F3D_SCRIPT, *map(str, paths)], capture_output=True,
                          text=True, timeout=300, env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return [np.load(f"{p}.f3d.npy") for p in paths]


@pytest.mark.parametrize("name", ["figure", "table", "plates"])
@pytest.mark.gl
def test_f3d_renders_each_file_and_reads_strips(models, tmp_path, name):
    files = _files(models[name])
    assert len(files) == 4
    plain = [_strip_free_copy(f, tmp_path / f"{f.stem}.triangles.glb") for f in files]
    images = _f3d_render(files + plain)
    n = len(files)
    for f, img, ref in zip(files, images[:n], images[n:], strict=True):
        bg = img[0, 0].astype(int)
        fg = np.any(np.abs(img.astype(int) - bg) > 12, axis=2)
        assert 0.02 < fg.mean() < 0.9, f"{f.name}: f3d drew {fg.mean():.1%} of the image"
        colours = {tuple(c) for c in (img[fg] // 32).reshape(-1, 3)}
        assert len(colours) >= 3, f"{f.name}: f3d shows {len(colours)} colour groups"
        diff = np.abs(img.astype(int) - ref.astype(int))
        assert diff.max() <= 2, (
            f"{f.name}: strips and triangles render differently in f3d (max {diff.max()})"
        )


# ---- trimesh, pygltflib, validator ------------------------------------------------------


def _trimesh_triangles(scene) -> np.ndarray:
    """Drawn triangles of a trimesh scene: trimesh keeps the strips' degenerate joins
    (a corner index repeated; they draw nothing), so those are left out here."""
    tris = []
    for g in scene.dump():
        f = np.asarray(g.faces)
        keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
        tris.append(np.asarray(g.vertices)[f[keep]])
    return _canonical(np.concatenate(tris))


@pytest.mark.parametrize("name", ["figure", "table", "plates"])
def test_trimesh_reads_and_writes_the_same_triangles(models, tmp_path, name):
    import trimesh

    for f in _files(models[name])[1:]:  # one scene per file: trimesh reads the default scene only
        want = _our_triangles(f)
        scene = trimesh.load(str(f), force="scene", process=False)
        got = _trimesh_triangles(scene)
        assert got.shape == want.shape and np.allclose(got, want, atol=1e-5), f.name
        again = tmp_path / f"{f.stem}.trimesh.glb"
        scene.export(str(again))
        back = trimesh.load(str(again), force="scene", process=False)
        got2 = _trimesh_triangles(back)
        assert got2.shape == want.shape and np.allclose(got2, want, atol=1e-5), again.name
    # the default scene of the full glb is the finest LOD
    scene = trimesh.load(str(models[name]), force="scene", process=False)
    got = _trimesh_triangles(scene)
    assert np.allclose(got, _our_triangles(models[name], "lod50"), atol=1e-5)


@pytest.mark.parametrize("name", ["figure", "table", "plates"])
def test_pygltflib_round_trip_keeps_every_lod(models, tmp_path, name):
    import pygltflib as g

    from gltf_thumbs.gltf.summary import summary

    for f in _files(models[name]):
        again = tmp_path / f"{f.stem}.pygltflib.glb"
        gl = g.GLTF2().load_binary(str(f))
        if f == models[name]:  # split files hold no parts descriptor, which summary() needs
            assert [s.name for s in gl.scenes] == [lod["name"] for lod in summary(f)["lods"]]
        else:
            assert len(gl.scenes) == 1 and f.stem.endswith(gl.scenes[0].name)
        assert all(p.mode == 5 for m in gl.meshes for p in m.primitives)
        gl.save_binary(str(again))
        for scene in gl.scenes:
            assert np.array_equal(
                _our_triangles(again, scene.name), _our_triangles(f, scene.name)
            ), (f.name, scene.name)
        assert_valid(again)


def test_descriptor_survives_pygltflib_round_trip(models, tmp_path):
    import pygltflib as g

    from gltf_thumbs.gltf.summary import summary

    again = tmp_path / "figure.pygltflib.glb"
    g.GLTF2().load_binary(str(models["figure"])).save_binary(str(again))
    a, b = summary(models["figure"]), summary(again)
    assert {k: v for k, v in a.items() if k not in ("file", "bytes")} == {
        k: v for k, v in b.items() if k not in ("file", "bytes")
    }


@pytest.mark.parametrize("name", ["figure", "table", "plates"])
def test_validator_clean_on_every_file(models, name):
    assert_valid(*_files(models[name]))
