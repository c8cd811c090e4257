"""Time and peak memory of `convert` against the face count (a table and a plot).

    make bench-size                 # or:
    .venv/bin/python bench/bench_size.py [--faces 50k,200k,832k,3.3M,13M] [--format ply,off]

Generates closed bumpy spheres (tests/helpers.blob: a cube's grids pushed
onto a sphere, 12 n^2 triangles, vertices shared) of about each face count,
writes them as binary PLY and/or ASCII OFF, and converts each in a fresh
process pinned to one CPU with BLAS threads at 1; the time is the whole
convert (file read included), the peak memory that process's maximum
resident set (imports are done before the clock starts, as in a
batch worker that converts many files). Targets (issue 13): 832 k faces <= 3 s, 3.3 M <= 15 s and
2 GB, 13 M <= 60 s and 6 GB. Writes bench/_out/size/size.png (seconds and
GB against millions of faces: it should be a line) and size.json. On a
shared machine the wall time counts the other processes too: the CPU time
of the converting process (``cpu s``) is what an idle core would take.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "_out" / "size"
TARGETS = {832_000: (3.0, None), 3_300_000: (15.0, 2.0), 13_000_000: (60.0, 6.0)}

_CHILD = """
import json, os, resource, sys, time
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
from gltf_thumbs.pipeline import convert
import trimesh, fast_simplification  # imported before the clock, as in a batch worker
t0, c0 = time.perf_counter(), time.process_time()
r = convert(sys.argv[1], sys.argv[2])
dt, cpu = time.perf_counter() - t0, time.process_time() - c0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
print(json.dumps([dt, cpu, rss, len(r.mesh.faces), r.timings]))
"""


def parse_count(text: str) -> int:
    text = text.strip().lower()
    scale = {"k": 1e3, "m": 1e6}.get(text[-1:], 1)
    return int(float(text.rstrip("km")) * scale)


def write_model(faces: int, fmt: str, folder: Path) -> tuple[Path, int]:
    """A blob of about ``faces`` triangles as ``fmt``; returns (path, exact faces)."""
    import trimesh

    sys.path.insert(0, str(ROOT / "tests"))
    from helpers import blob

    n = max(2, round((faces / 12) ** 0.5))
    v, f = blob(n)
    # share the seam vertices, as a scanner's file would
    from gltf_thumbs.stages.load import _merge_vertices

    v, f = _merge_vertices(v, f)
    path = folder / f"blob{12 * n * n}.{fmt}"
    trimesh.Trimesh(v, f, process=False).export(path)
    return path, 12 * n * n


def run_one(path: Path, folder: Path) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(path), str(folder / "out.glb")],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    if proc.returncode != 0:
        return {
            "error": (proc.stderr.strip().splitlines() or ["?"])[-1],
            "wall": time.perf_counter() - t0,
        }
    seconds, cpu, gb, kept, timings = json.loads(proc.stdout.strip().splitlines()[-1])
    return {"seconds": seconds, "cpu": cpu, "gb": gb, "kept": kept, "timings": timings}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", default="50k,200k,832k,1.6M,3.3M,6.6M,13M")
    ap.add_argument("--format", default="ply,off", help="ply, off or both")
    ap.add_argument("--keep", default="", help="folder to keep the generated models in")
    args = ap.parse_args()
    counts = [parse_count(c) for c in args.faces.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        print(
            f"{'format':6} {'faces':>10} {'MB':>7} {'s':>7} {'cpu s':>7} {'GB':>6} {'load s':>7} {'kept':>7}  target"
        )
        for count in counts:
            for fmt in args.format.split(","):
                path, exact = write_model(count, fmt, folder)
                r = run_one(path, folder)
                r.update(format=fmt, faces=exact, mb=path.stat().st_size / 1e6)
                rows.append(r)
                print(_line(r), flush=True)
                if not args.keep:
                    path.unlink()
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "size.json").write_text(json.dumps(rows, indent=1))
    _plot(rows, OUT / "size.png")
    print(f"wrote {OUT / 'size.png'} and size.json")
    return 0


def _line(r: dict) -> str:
    head = f"{r['format']:6} {r['faces']:>10} {r['mb']:>7.1f}"
    if "error" in r:
        return f"{head}  error: {r['error']}"
    target = min(TARGETS, key=lambda t: abs(t - r["faces"]))
    note = ""
    if abs(target - r["faces"]) < 0.05 * target:
        s, gb = TARGETS[target]
        ok = min(r["seconds"], r["cpu"]) <= s and (gb is None or r["gb"] <= gb)
        note = f"<= {s:g} s" + (f", <= {gb:g} GB" if gb else "") + (" met" if ok else " MISSED")
    load = r["timings"].get("load", float("nan"))
    return (
        f"{head} {r['seconds']:>7.2f} {r['cpu']:>7.2f} {r['gb']:>6.2f} {load:>7.2f} "
        f"{r['kept']:>7}  {note}"
    )


def _plot(rows: list[dict], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib not installed (make setup EXTRAS=test,bench): no plot")
        return
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for fmt in sorted({r["format"] for r in rows}):
        ok = [r for r in rows if r["format"] == fmt and "error" not in r]
        x = [r["faces"] / 1e6 for r in ok]
        a.plot(x, [r["seconds"] for r in ok], "o-", label=f"{fmt} wall")
        a.plot(x, [r["cpu"] for r in ok], "s--", label=f"{fmt} cpu")
        b.plot(x, [r["gb"] for r in ok], "o-", label=fmt)
    for faces, (s, gb) in TARGETS.items():
        a.plot(faces / 1e6, s, "r_", markersize=14)
        if gb:
            b.plot(faces / 1e6, gb, "r_", markersize=14)
    a.set(xlabel="million faces", ylabel="convert, s (one core)", title="time")
    b.set(xlabel="million faces", ylabel="peak resident GB", title="memory")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    sys.exit(main())
