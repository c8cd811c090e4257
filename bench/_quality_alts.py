"""The alternatives bench_quality.py compares the thumbnails with.

Each returns a triangle mesh (vertices (n, 3) float64, faces (m, 3) int64)
in the source frame and the bytes of the glb a user would ship for it:
- ``qem``: fast-simplification (quadric error metrics) to a triangle count,
  written as a plain glb (float32 positions and smooth normals, uint16/32
  triangle-list indices; ``plain_glb``);
- ``gltfpack``: npm gltfpack ``-si R -sa`` on a plain glb of the source (with
  normals), quantized (its default); read back through the node transforms;
- ``coacd``: convex hulls, ``max_convex_hull`` = budget (cached: ~13 s a run);
- ``boxes`` / ``cylinders``: one PCA-aligned box / one circular cylinder per
  part of our decomposition (the paper's Fig. 2), for the parts a LOD keeps.
``at_bytes`` finds the triangle count at which a method's glb is about a
given size (secant steps on bytes(count), a few runs).
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from gltf_thumbs.gltf.glb import pack_glb

ROOT = Path(__file__).resolve().parents[1]
GLTFPACK = ROOT / "tools" / "node_modules" / "gltfpack" / "cli.js"


def plain_glb(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A minimal glb of one indexed triangle mesh (float32 POSITION/NORMAL)."""
    m = trimesh.Trimesh(vertices, faces, process=False)
    pos = np.asarray(m.vertices, np.float32)
    nrm = np.asarray(m.vertex_normals, np.float32)
    big = len(pos) >= 65536
    idx = np.asarray(faces, np.uint32 if big else np.uint16).ravel()
    ib = idx.tobytes() + b"\0" * (-idx.nbytes % 4)
    vb = np.concatenate([pos, nrm], 1).tobytes()
    gltf = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}]}],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": len(pos),
                "type": "VEC3",
                "min": pos.min(0).tolist(),
                "max": pos.max(0).tolist(),
            },
            {
                "bufferView": 0,
                "byteOffset": 12,
                "componentType": 5126,
                "count": len(pos),
                "type": "VEC3",
            },
            {
                "bufferView": 1,
                "componentType": 5125 if big else 5123,
                "count": len(idx),
                "type": "SCALAR",
            },
        ],  # fmt: skip
        "bufferViews": [
            {"buffer": 0, "byteLength": len(vb), "byteStride": 24, "target": 34962},
            {"buffer": 0, "byteOffset": len(vb), "byteLength": idx.nbytes, "target": 34963},
        ],
        "buffers": [{"byteLength": len(vb) + len(ib)}],
    }
    return pack_glb(gltf, vb + ib)


def qem(vertices, faces, triangles: int):
    import fast_simplification

    ratio = float(np.clip(1 - triangles / len(faces), 0.0, 0.999))
    v, f = fast_simplification.simplify(np.asarray(vertices, np.float32), np.asarray(faces), ratio)
    v = np.asarray(v, np.float64)
    return v, np.asarray(f, np.int64), len(plain_glb(v, f))


def load_glb_mesh(data: bytes):
    """Vertices and faces of every mesh of a glb, node transforms applied."""
    scene = trimesh.load(trimesh.util.wrap_as_stream(data), file_type="glb", force="scene")
    meshes = scene.dump() if hasattr(scene, "dump") else [scene]
    meshes = [m for m in meshes if isinstance(m, trimesh.Trimesh) and len(m.faces)]
    if not meshes:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    m = trimesh.util.concatenate(meshes)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


class Gltfpack:
    """gltfpack runs on one source, cached on disk by (source, ratio)."""

    def __init__(self, vertices, faces, cache: Path, key: str):
        self.vertices, self.faces = vertices, faces
        self.cache = cache / "gltfpack"
        self.cache.mkdir(parents=True, exist_ok=True)
        self.key = key
        self.src = self.cache / f"{key}.src.glb"
        if not self.src.exists():
            self.src.write_bytes(plain_glb(vertices, faces))

    def run(self, triangles: int):
        ratio = float(np.clip(triangles / len(self.faces), 1e-5, 1.0))
        out = self.cache / f"{self.key}.{ratio:.6f}.glb"
        if not out.exists():
            with tempfile.TemporaryDirectory() as tmp:
                tmp_out = Path(tmp) / "out.glb"
                cmd = ["node", str(GLTFPACK), "-i", str(self.src), "-o", str(tmp_out),
                       "-si", f"{ratio:.6f}", "-sa"]  # fmt: skip
                subprocess.run(cmd, check=True, capture_output=True, timeout=120)
                out.write_bytes(tmp_out.read_bytes())
        data = out.read_bytes()
        v, f = load_glb_mesh(data)
        return v, f, len(data)


def at_bytes(method, target: int, start: int, lo: int = 4, hi: int = 10**7, steps: int = 5):
    """Run ``method(triangles) -> (v, f, bytes)`` near ``target`` bytes; the closest run not over it if any."""
    runs = {}

    def run(n):
        n = int(np.clip(n, lo, hi))
        if n not in runs:
            runs[n] = method(n)
        return n, runs[n]

    n0, r0 = run(start)
    n1, r1 = run(max(lo, int(n0 * target / max(r0[2], 1))))
    for _ in range(steps):
        if r1[2] == r0[2] or n1 == n0:
            break
        slope = (r1[2] - r0[2]) / (n1 - n0)
        if slope <= 0:
            break
        n2 = int(n1 + (target - r1[2]) / slope)
        if n2 in runs:
            break
        (n0, r0), (n1, r1) = (n1, r1), run(n2)
    under = [(n, r) for n, r in runs.items() if r[2] <= target]
    best = max(under, key=lambda x: x[1][2]) if under else min(runs.items(), key=lambda x: x[1][2])
    return best[1]


def coacd_hulls(vertices, faces, budget: int, cache: Path, key: str):
    cache = cache / "coacd"
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{key}.hulls{budget}.npz"
    if not path.exists():
        import coacd

        coacd.set_log_level("error")
        parts = coacd.run_coacd(coacd.Mesh(np.asarray(vertices), np.asarray(faces)),
                                max_convex_hull=budget, seed=0)  # fmt: skip
        vs, fs, off = [], [], 0
        for v, f in parts:
            vs.append(np.asarray(v))
            fs.append(np.asarray(f) + off)
            off += len(v)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, v=np.vstack(vs), f=np.vstack(fs), n=len(parts))
        tmp.replace(path)  # a killed run leaves no half-written cache
    z = np.load(path)
    v, f = z["v"].astype(np.float64), z["f"].astype(np.int64)
    return v, f, len(plain_glb(v, f))


def primitives(descriptor, samples, parts: tuple[int, ...], kind: str, sections: int = 12):
    """One box or one cylinder per part in ``parts``, from the part's PCA frame."""
    meshes = []
    for p in parts:
        part = descriptor.parts[p]
        local = (samples[p] - part.translation) @ part.rotation
        lo, hi = local.min(0), local.max(0)
        if kind == "boxes":
            m = trimesh.creation.box(extents=hi - lo)
            m.apply_translation((hi + lo) / 2)
        else:
            r = float(np.mean(np.sqrt(np.prod(part.radii, axis=1))))
            x0, x1 = part.x0, part.x0 + part.length
            m = trimesh.creation.cylinder(radius=r, height=x1 - x0, sections=sections)
            m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
            c = part.centers.mean(0)
            m.apply_translation([(x0 + x1) / 2, c[0], c[1]])
        tf = np.eye(4)
        tf[:3, :3] = part.rotation
        tf[:3, 3] = part.translation
        m.apply_transform(tf)
        meshes.append(m)
    m = trimesh.util.concatenate(meshes)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    return v, f, len(plain_glb(v, f))


def file_key(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def dump_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=1))
