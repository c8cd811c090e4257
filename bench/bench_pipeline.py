"""Time each stage of `convert` and size each glb over the corpus (a table).

    make bench                      # or:
    .venv/bin/python bench/bench_pipeline.py --corpus ../shared/corpus [--repeat 3]

Runs on one core (BLAS threads pinned to 1, process pinned to one CPU where
the OS allows), converts every model of the corpus index with LODs 7,20,50,
checks every glb with the Khronos validator, and prints per-model stage
times (the best of --repeat runs, to damp the noise of a shared machine),
sizes, and the medians over the Princeton models and over all models.
Models that fail print their one-line reason.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STAGES = ["load", "decompose", "describe", "approximate", "geometry", "write", "total"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corpus", default=str(ROOT.parent / "shared" / "corpus"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--lods", default="7,20,50")
    ap.add_argument("--only", default="", help="substring filter on model paths")
    args = ap.parse_args()
    corpus = Path(args.corpus)
    if not (corpus / "index.json").is_file():
        print(f"corpus not found at {corpus}; nothing to measure", file=sys.stderr)
        return 0
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass
    from gltf_thumbs.errors import InputError
    from gltf_thumbs.pipeline import convert

    entries = [e for e in json.loads((corpus / "index.json").read_text()) if args.only in e["path"]]
    rows, failed = [], []
    out_dir = Path(tempfile.mkdtemp(prefix="bench-pipeline-"))
    for e in entries:
        path = corpus / e["path"]
        best: dict[str, float] = {}
        try:
            for _ in range(max(1, args.repeat)):
                out = out_dir / (path.stem + ".glb")
                r = convert(path, out, lods=args.lods)
                for k in STAGES:
                    best[k] = min(best.get(k, 1e9), r.timings[k])
        except InputError as exc:
            failed.append((e["path"], exc.reason))
            continue
        rows.append(
            {
                "model": e["path"],
                "psb": e["path"].startswith("psb/"),
                "faces": len(r.mesh.faces),
                "parts": len(r.descriptor.parts),
                "kb": r.size / 1024,
                "glb": out,
                **best,
            }
        )
    head = (
        f"{'model':<24}{'faces':>7}{'parts':>6}" + "".join(f"{s:>9}" for s in STAGES) + f"{'KB':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['model']:<24}{r['faces']:>7}{r['parts']:>6}"
            + "".join(f"{r[s] * 1000:>7.0f}ms" for s in STAGES)
            + f"{r['kb']:>7.1f}"
        )
    for label, sel in (("median Princeton", [r for r in rows if r["psb"]]), ("median all", rows)):
        if sel:
            print(
                f"{label:<37}"
                + "".join(f"{statistics.median(r[s] for r in sel) * 1000:>7.0f}ms" for s in STAGES)
                + f"{statistics.median(r['kb'] for r in sel):>7.1f}"
            )
    for model, reason in failed:
        print(f"FAILED {model}: {reason}")
    node = subprocess.run(
        ["node", str(ROOT / "tools" / "validate.js"), *[str(r["glb"]) for r in rows]],
        capture_output=True,
        text=True,
    )
    reports = [json.loads(line) for line in node.stdout.splitlines() if line.startswith("{")]
    clean = sum(1 for x in reports if x["errors"] == 0 and x["warnings"] == 0)
    print(f"validator: {clean}/{len(rows)} glb files with 0 errors and 0 warnings")
    print(
        f"converted {len(rows)}, failed {len(failed)}; targets: total <= 300 ms and <= 24 KB (medians, Princeton)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
