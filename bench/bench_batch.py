"""Batch throughput: models per second for 1, 2 and N local workers and on Dask.

    python bench/bench_batch.py [--corpus ../shared/corpus] [--subset psb|all]
                                [--workers 1,2,N] [--dask-workers 2] [--repeat 1]

Each row converts the same models into a fresh output folder with
``gltf-thumbs batch`` semantics (``batch.run_batch``), worker start-up
included, so the numbers are what a user sees. The Dask row starts a
``dask scheduler`` and ``dask worker --nworkers K --nthreads 1`` on
127.0.0.1 (not timed) and converts through it. The last row is the
incremental no-op: the same batch again, with everything skipped.
Repeats are interleaved (1, 2, N, dask, 1, 2, ...) and each Dask run gets a
fresh cluster, so its workers start cold like the local ones. Without
the corpus it uses generated models. The machine is shared and noisy:
compare the rows of one run, quote medians over ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gltf_thumbs.batch.coordinator import run_batch  # noqa: E402
from gltf_thumbs.options import Options  # noqa: E402


def _generated(folder: Path, n: int = 24) -> Path:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from helpers import elliptic_cylinder, write_obj

    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        v, f = elliptic_cylinder(0.2 + 0.01 * i, 0.15, 1.0 + 0.1 * i, n_around=64, n_along=30)
        write_obj(folder / f"m{i:02d}.obj", v, f)
    return folder


def _source(args, tmp: Path) -> tuple[Path, str]:
    corpus = Path(args.corpus)
    if not corpus.is_dir():
        return _generated(tmp / "gen"), "24 generated cylinders (no corpus)"
    if args.subset == "all":
        return corpus, f"all of {corpus}"
    listing = tmp / "psb.txt"
    listing.write_text("\n".join(str(p) for p in sorted((corpus / "psb" / "off").glob("*.off"))))
    return listing, f"{corpus}/psb/off"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _timed(src, out: Path, **kw) -> tuple[float, object]:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    summary = run_batch(src, out, Options(), **kw)
    seconds = time.perf_counter() - t0
    with sqlite3.connect(out / "index.sqlite") as db:  # time inside the workers, per model
        summary.busy = db.execute("SELECT sum(seconds) FROM models").fetchone()[0]
    return seconds, summary


class LoopbackCluster:
    def __init__(self, workers: int):
        bindir = Path(sys.executable).parent
        port = _free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        self.log = open(os.devnull, "w")
        self.procs = [subprocess.Popen([bindir / "dask", "scheduler", "--host", "127.0.0.1", "--port",
                                        str(port), "--no-dashboard"], stdout=self.log, stderr=self.log)]  # fmt: skip
        self.procs.append(subprocess.Popen(
            [bindir / "dask", "worker", self.address, "--nworkers", str(workers), "--nthreads", "1",
             "--host", "127.0.0.1", "--no-dashboard", "--memory-limit", "0"],
            stdout=self.log, stderr=self.log))  # fmt: skip
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(workers, timeout=90)

    def close(self) -> None:
        for p in reversed(self.procs):
            p.terminate()
            p.wait(timeout=30)
        self.log.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--corpus", default=str(Path(__file__).resolve().parents[2] / "shared" / "corpus")
    )
    ap.add_argument("--subset", choices=("psb", "all"), default="psb")
    ncpu = os.cpu_count() or 1
    ap.add_argument("--workers", default=",".join(str(w) for w in sorted({1, 2, ncpu})))
    ap.add_argument("--dask-workers", type=int, default=min(2, ncpu))
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        src, label = _source(args, tmp)
        configs = [("local", int(w), None) for w in args.workers.split(",")]
        configs.append(("dask loopback", args.dask_workers, "dask"))
        times: dict[int, list[float]] = {k: [] for k in range(len(configs))}
        summaries = {}
        busy: dict[int, list[float]] = {k: [] for k in range(len(configs))}
        # interleaved repeats: the machine's noise hits every configuration alike
        for _ in range(args.repeat):
            for k, (_, workers, kind) in enumerate(configs):
                cluster = LoopbackCluster(workers) if kind == "dask" else None  # cold, like local
                try:
                    kw = {"scheduler": cluster.address} if cluster else {}
                    seconds, summaries[k] = _timed(src, tmp / "out", workers=workers, **kw)
                finally:
                    if cluster:
                        cluster.close()
                times[k].append(seconds)
                busy[k].append(summaries[k].busy / summaries[k].total)
        rows = [(engine, w, summaries[k].total, summaries[k].converted, summaries[k].failed,
                 statistics.median(times[k]), times[k], statistics.median(busy[k]))
                for k, (engine, w, _) in enumerate(configs)]  # fmt: skip
        t0 = time.perf_counter()
        again = run_batch(src, tmp / "out", Options(), workers=1)
        noop = time.perf_counter() - t0
        base = rows[0][5]
        print(f"batch throughput over {label} ({os.cpu_count()} cores; median of {args.repeat}; "
              f"worker start-up included)")  # fmt: skip
        print(f"{'engine':<15}{'workers':>8}{'models':>8}{'done':>6}{'failed':>7}{'seconds':>9}"
              f"{'models/s':>10}{'speed-up':>10}{'s/model':>9}  every run, s")  # fmt: skip
        for engine, w, total, done, failed, seconds, each, per in rows:
            print(f"{engine:<15}{w:>8}{total:>8}{done:>6}{failed:>7}{seconds:>9.2f}"
                  f"{total / seconds:>10.2f}{base / seconds:>9.2f}x{per:>9.2f}  "
                  f"{' '.join(f'{t:.1f}' for t in each)}")  # fmt: skip
        print(
            "s/model: median wall time of one model inside a worker; when it grows with the "
            "workers, the CPUs are saturated (by them or by other users of the machine)"
        )
        print(f"{'no-op rerun':<15}{1:>8}{again.total:>8}{again.converted:>6}{again.failed:>7}"
              f"{noop:>9.3f}{'':>10}{'':>10}  ({100 * noop / rows[-1][5]:.1f}% of the dask run, "
              f"{again.skipped} skipped)")  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
