"""Shared test helpers: generated models, the corpus, the Khronos validator."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("GLTF_THUMBS_CORPUS", ROOT.parent / "shared" / "corpus"))
VALIDATOR = ROOT / "tools" / "validate.js"


def corpus_or_skip() -> Path:
    if not (CORPUS / "index.json").is_file():
        pytest.skip(f"corpus not found at {CORPUS} (set GLTF_THUMBS_CORPUS)")
    return CORPUS


def corpus_index() -> list[dict]:
    return json.loads((corpus_or_skip() / "index.json").read_text())


def validate(*paths: Path) -> list[dict]:
    """Run the Khronos glTF-Validator on ``paths``; one report dict per file."""
    node = shutil.which("node")
    if node is None or not (ROOT / "tools" / "node_modules" / "gltf-validator").is_dir():
        pytest.fail("glTF-Validator not installed: run `make setup` (needs node and npm)")
    proc = subprocess.run(
        [node, str(VALIDATOR), *map(str, paths)], capture_output=True, text=True, timeout=300
    )
    reports = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    assert len(reports) == len(paths), proc.stderr
    return reports


def assert_valid(*paths: Path) -> None:
    for r in validate(*paths):
        assert r["errors"] == 0 and r["warnings"] == 0, f"{r['file']}: {r['messages']}"


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def elliptic_cylinder(a: float, b: float, length: float, n_around: int = 96, n_along: int = 40):
    """A closed elliptic cylinder along x with semi-axes a (y) and b (z), wound outward."""
    t = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    xs = np.linspace(-length / 2, length / 2, n_along)
    ring = np.stack([np.cos(t) * a, np.sin(t) * b], 1)
    v = np.concatenate([np.column_stack([np.full(n_around, x), ring]) for x in xs])
    v = np.vstack([v, [[-length / 2, 0, 0], [length / 2, 0, 0]]])
    i, j = np.divmod(np.arange((n_along - 1) * n_around), n_around)
    p, q = i * n_around + j, i * n_around + (j + 1) % n_around
    sides = np.stack([q, q + n_around, p, q + n_around, p + n_around, p], 1).reshape(-1, 3)
    j = np.arange(n_around)
    c0, c1, last = len(v) - 2, len(v) - 1, (n_along - 1) * n_around
    ends = [
        np.full(n_around, c0),
        (j + 1) % n_around,
        j,
        np.full(n_around, c1),
        last + j,
        last + (j + 1) % n_around,
    ]
    f = np.concatenate([sides, np.stack(ends, 1).reshape(-1, 3)])
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    assert np.einsum("ij,ij->", v[f[:, 0]], np.cross(e1, e2)) > 0  # positive volume: outward
    return v, f


@lru_cache(maxsize=1)
def figure() -> tuple[np.ndarray, np.ndarray]:
    from gltf_thumbs.example import figure_mesh

    return figure_mesh()


def blob(n: int, bumps: int = 6, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A closed bumpy sphere of 12 n^2 triangles (a cube's six n x n grids
    pushed onto a sphere, radius 1 +- 0.3): a scan-like mesh of any size.

    vertices : (6 (n+1)^2, 3) float64, seams duplicated bit-exactly (a loader
               that merges coincident vertices closes them)
    faces    : (12 n^2, 3) int64, outward
    """
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(bumps, 3))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    t = np.linspace(-1.0, 1.0, n + 1)
    u, w = (a.ravel() for a in np.meshgrid(t, t, indexing="ij"))
    one = np.ones_like(u)
    grids = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            cols = [u, w]
            cols.insert(axis, sign * one)
            g = np.column_stack(cols)
            grids.append(g)
    v = np.concatenate(grids)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v *= (1.0 + 0.3 * np.exp(-6.0 * (1.0 - v @ centres.T)).sum(axis=1))[:, None]
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    a = i * (n + 1) + j
    quad = np.stack([a, a + n + 1, a + n + 2, a + 1], axis=1)
    cell = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    faces = np.concatenate([cell + k * (n + 1) ** 2 for k in range(6)])
    # orient outward: flip the triangles whose normal points at the centre
    tri = v[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = (normal * tri.mean(axis=1)).sum(axis=1) < 0
    faces[inward] = faces[inward][:, ::-1]
    return v, faces.astype(np.int64)
