"""Golden-image cases, the comparison measure, and ``make golden``.

A case builds a glb from nothing (the converter run on a generated model, or a
glb written directly by tests/render_models.py), renders each LOD from
``VIEWS`` and tiles the views side by side: one PNG per case and LOD,
``golden/<case>_<lod>.png``, (SIZE, 4 * SIZE, 3).

The measure (``compare``): a pixel differs when any channel differs by more
than ``PIXEL_THRESHOLD`` = 16 levels of 255; a view fails when its differing
pixels hold a solid 3 x 3 block (a pixel that differs with all 8 of its
neighbours: a 3 x 3 binary erosion of the mask leaves something). Each view
is judged alone. Rasterizer last-bit differences only move the coverage of
edge pixels, a rim 1-2 px wide, which never holds a solid block; any real
change of the geometry that is visible at 256 px is at least 3 px across.
Measured on the example figure (tests/test_golden.py prints them): EGL instead
of OSMesa, or the camera turned by 0.05 deg, change up to 0.5% of a view's
pixels, all in thin rims, 0 solid blocks; a part moved by 2% of the bounding-box
diagonal gives hundreds of solid pixels; leaving out any one of lod50's
d-cylinders gives 2 to >1000 solid pixels, except cylinders hidden inside
other parts (a removal that changes no more than a handful of pixels).

    .venv/bin/python tests/golden_cases.py          # rewrite golden/ (make golden)
    .venv/bin/python tests/golden_cases.py --check  # compare only, print the table,
                                                    # write tests/_failures/*_diff.png

Status per image: ``same`` (identical pixels), ``drift`` (pixels moved but the
test passes: rewritten so golden/ stays the current render), ``CHANGED`` (the
test fails: look at it), ``new``.
"""

from __future__ import annotations

import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

GOLDEN = ROOT / "golden"
FAILURES = ROOT / "tests" / "_failures"
SIZE = 256  # pixels per view
PIXEL_THRESHOLD = 16  # of 255, any channel
BLOCK = 3  # a view fails on a solid BLOCK x BLOCK square of differing pixels
LODS = (7, 20, 50)


def views():
    from gltf_thumbs.renderer import turntable_views

    return turntable_views(4, 20.0, 30.0)  # azimuths 30, 120, 210, 300


def options():
    from gltf_thumbs.renderer import RenderOptions

    return RenderOptions(size=SIZE, backend=os.environ.get("PYOPENGL_PLATFORM", "osmesa"))


@dataclass(frozen=True)
class Case:
    name: str
    kind: str  # "example" | "quadruped" | "direct"


CASES = (
    Case("figure", "example"),  # the bundled articulated figure, through the converter
    Case("quadruped", "quadruped"),  # a generated watertight quadruped, through the converter
    Case("cylinders", "direct"),  # a glb written by render_models (the renderer alone)
)


def build(case: Case, folder: Path) -> Path:
    """Write the case's glb into ``folder`` and return its path."""
    import render_models

    glb = folder / f"{case.name}.glb"
    if case.kind == "direct":
        render_models.write_glb(glb, render_models.figure_lods())
        return glb
    from gltf_thumbs.pipeline import convert

    src = folder / f"{case.name}.obj"
    if case.kind == "example":
        from gltf_thumbs.example import write_obj

        write_obj(str(src))
    else:
        render_models.write_obj(src, *render_models.quadruped_source())
    convert(src, glb, lods=LODS)
    return glb


def render_sheets(glb: Path, model=None) -> dict[str, np.ndarray]:
    """LOD name -> (SIZE, 4 * SIZE, 3) uint8, views side by side."""
    from gltf_thumbs.renderer import load_model, render_model

    model = model or load_model(glb)
    return {
        lod.name: np.hstack([f.image for f in render_model(model, lod.name, options(), views())])
        for lod in model.lods
    }


@dataclass(frozen=True)
class ViewDiff:
    share: float  # of the view's pixels that differ (> PIXEL_THRESHOLD)
    solid: int  # differing pixels whose 3 x 3 neighbourhood all differs

    @property
    def failed(self) -> bool:
        return self.solid > 0


def compare(new: np.ndarray, old: np.ndarray) -> list[ViewDiff]:
    """The measure of the module header, per view (views side by side, SIZE wide)."""
    from scipy.ndimage import binary_erosion

    if new.shape != old.shape:
        return [ViewDiff(1.0, new.size)]
    diff = np.abs(new.astype(np.int16) - old.astype(np.int16)).max(axis=2) > PIXEL_THRESHOLD
    out = []
    for v in np.split(diff, new.shape[1] // SIZE, axis=1):
        solid = int(binary_erosion(v, np.ones((BLOCK, BLOCK), bool)).sum()) if v.any() else 0
        out.append(ViewDiff(float(v.mean()), solid))
    return out


def summary(diffs: list[ViewDiff]) -> str:
    return ", ".join(f"{d.share:.2%} differ/{d.solid} solid" for d in diffs)


def diff_image(new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """Golden in pale grey, differing pixels in red (darker = larger difference)."""
    d = np.abs(new.astype(np.int16) - old.astype(np.int16)).max(axis=2)
    grey = 255 - (255 - old.mean(axis=2)) * 0.3
    out = np.stack([grey] * 3, axis=2)
    hot = d > PIXEL_THRESHOLD
    out[hot] = np.stack([255 - 0.3 * d[hot], 40 * np.ones(hot.sum()), 40 * np.ones(hot.sum())], 1)
    return out.clip(0, 255).astype(np.uint8)


def save_failure(name: str, new: np.ndarray, old: np.ndarray | None) -> Path:
    """Write <name>_new.png (and _golden.png, _diff.png) into tests/_failures/."""
    from PIL import Image

    FAILURES.mkdir(parents=True, exist_ok=True)
    Image.fromarray(new).save(FAILURES / f"{name}_new.png")
    if old is not None and old.shape == new.shape:
        Image.fromarray(old).save(FAILURES / f"{name}_golden.png")
        Image.fromarray(diff_image(new, old)).save(FAILURES / f"{name}_diff.png")
    return FAILURES / f"{name}_new.png"


def load_png(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def main(argv: list[str]) -> int:
    from PIL import Image

    check = "--check" in argv
    GOLDEN.mkdir(exist_ok=True)
    print(f"{'golden image':<28}{'solid px':>9}{'worst share':>12}  status")
    changed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for case in CASES:
            for lod, sheet in render_sheets(build(case, Path(tmp))).items():
                path = GOLDEN / f"{case.name}_{lod}.png"
                old = load_png(path) if path.exists() else None
                diffs = compare(sheet, old) if old is not None else [ViewDiff(1.0, sheet.size)]
                if old is None:
                    status = "new"
                elif any(d.failed for d in diffs):
                    status = "CHANGED"  # fails the test: look at it
                elif not np.array_equal(sheet, old):
                    status = "drift"  # passes, but the pixels moved: rewritten too
                else:
                    status = "same"
                changed += status in ("new", "CHANGED")
                solid = sum(d.solid for d in diffs)
                share = max(d.share for d in diffs)
                print(f"{path.name:<28}{solid:>9}{share:>12.3%}  {status}")
                if status == "same":
                    continue
                if check:
                    if status != "drift":
                        save_failure(f"{case.name}_{lod}", sheet, old)
                else:
                    Image.fromarray(sheet).save(path, optimize=True)
    if check:
        print(f"{changed} image(s) fail the test (new, golden and diff PNGs in tests/_failures/)")
    else:
        print(f"{changed} image(s) new or CHANGED (drifted ones rewritten too): look at each "
              "before committing, e.g. run with --check first for the diff images")  # fmt: skip
    return 1 if check and changed else 0


if __name__ == "__main__":
    # run as a script (make golden): tests/ is sys.path[0]; the tree's package wins over an
    # installed one, so a `git archive` export renders what it holds
    sys.path.insert(1, str(ROOT))
    raise SystemExit(main(sys.argv[1:]))
