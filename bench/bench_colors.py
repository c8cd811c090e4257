"""Colour fidelity of the thumbnails of the coloured real/ models (a table).

    .venv/bin/python bench/bench_colors.py [--corpus ../shared/corpus] [--samples 5000]

For surface samples of the source (area-uniform, seeded), the colour a
viewer shows there (texture at the UV, vertex colour or material colour, in
sRGB; gltf_thumbs.stages.colors.point_colors) against the colour of the
thumbnail's nearest surface point (its part's colour as the renderer's reader reads it, in sRGB):
mean CIE76 dE in L*a*b* per model and LOD, for `--colors source` and, as
the baseline in the same run, `--colors parts` (the palette). Target (issue
13): median dE <= 15 at LOD 20 over the coloured models.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from gltf_thumbs.options import Options, WriteOptions
from gltf_thumbs.pipeline import convert
from gltf_thumbs.renderer.model import load_model
from gltf_thumbs.stages.colors import lab, linear_to_srgb, point_colors
from gltf_thumbs.stages.load import FORMATS

ROOT = Path(__file__).resolve().parents[1]
LODS = (7, 20, 50)


def source_samples(path: Path, n: int, seed: int = 0):
    """(points (k, 3), sRGB (k, 3)) of ``n`` area-uniform samples, or None (no colour)."""
    loaded = trimesh.load(str(path), file_type=FORMATS[path.suffix.lower()], process=False)
    geoms = []
    if isinstance(loaded, trimesh.Scene):
        for name in loaded.graph.nodes_geometry:
            transform, g = loaded.graph[name]
            geom = loaded.geometry[g]
            if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
                geoms.append((geom, transform))
    else:
        geoms.append((loaded, np.eye(4)))
    gltf = path.suffix.lower() in (".gltf", ".glb")
    areas = np.array([g.area * abs(np.linalg.det(t[:3, :3])) ** (2 / 3) for g, t in geoms])
    rng = np.random.default_rng(seed)
    per = rng.multinomial(n, areas / areas.sum())
    points, colors, any_color = [], [], False
    for (geom, transform), k in zip(geoms, per):
        if k == 0:
            continue
        face = rng.choice(len(geom.faces), k, p=geom.area_faces / geom.area)
        bary = rng.dirichlet((1.0, 1.0, 1.0), k)
        tri = geom.vertices[geom.faces[face]]
        p = np.einsum("kj,kjc->kc", bary, tri)
        points.append(trimesh.transform_points(p, transform))
        lin = point_colors(geom, gltf, face, bary)
        any_color |= lin is not None
        colors.append(np.ones((k, 3)) if lin is None else lin)
    if not any_color:
        return None
    return np.concatenate(points), linear_to_srgb(np.concatenate(colors))


def thumbnail_delta_e(result, budget: int, points: np.ndarray, srgb: np.ndarray) -> float:
    """Mean dE of the source samples against the LOD's nearest surface colour.

    The LOD is read back from the glb's bytes by the renderer's reader, so the
    colours are the ones a viewer shows, whatever the layout (a material or
    vertex colours per part).
    """
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.glb"
        path.write_bytes(result.glb)
        model = load_model(path)
    lod = next(x for x in model.lods if x.budget == budget)
    tris = [p.positions[p.faces] for p in lod.parts]
    color = np.concatenate([np.repeat(p.color[None, :3], len(p.faces), 0) for p in lod.parts])
    # the nearest surface point, to within a dense sample of the thumbnail's surface
    tri = np.concatenate(tris).astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(1)
    pick = rng.choice(len(tri), 200_000, p=area / area.sum())
    bary = rng.dirichlet((1.0, 1.0, 1.0), len(pick))
    dense = np.einsum("kj,kjc->kc", bary, tri[pick])
    _, nearest = cKDTree(dense).query(points)
    shown = linear_to_srgb(color[pick[nearest]])
    return float(np.linalg.norm(lab(shown) - lab(srgb), axis=1).mean())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default=str(ROOT.parent / "shared" / "corpus"))
    ap.add_argument("--samples", type=int, default=5000)
    args = ap.parse_args()
    folder = Path(args.corpus) / "real"
    if not folder.is_dir():
        print(f"no real/ corpus at {folder}")
        return 1
    models = sorted(p for p in folder.iterdir() if p.suffix.lower() in FORMATS)
    cols = " ".join(f"{f'src{b}':>7}" for b in LODS)
    print(f"{'model':24} {'pal20':>7} {cols}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in models:
            samples = source_samples(path, args.samples)
            if samples is None:
                continue
            r_src = convert(path, Path(tmp) / "s.glb", lods=LODS)
            opts = Options(write=WriteOptions(colors="parts"))
            r_pal = convert(path, Path(tmp) / "p.glb", lods=LODS, options=opts)
            row = {"palette": thumbnail_delta_e(r_pal, 20, *samples)}
            row.update({b: thumbnail_delta_e(r_src, b, *samples) for b in LODS})
            rows.append(row)
            print(
                f"{path.name:24} {row['palette']:>7.1f} "
                + " ".join(f"{row[b]:>7.1f}" for b in LODS),
                flush=True,
            )
    if rows:
        med = {k: statistics.median(r[k] for r in rows) for k in ["palette", *LODS]}
        print(f"{'median':24} {med['palette']:>7.1f} " + " ".join(f"{med[b]:>7.1f}" for b in LODS))
        print(f"target: median dE <= 15 at LOD 20: {'met' if med[20] <= 15 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
