"""Batch conversion of whole asset libraries, incremental, with an index.

``run_batch(src, out, options)`` converts every model under a folder
(recursively, by the extensions ``load`` reads) or listed in a text file
(one path a line, ``#`` comments, relative to the list's folder) into
``out``, mirroring the source tree: ``SRC/sub/model.obj`` becomes
``OUT/sub/model.glb`` (``model.lod7.glb`` ... with split, and renders in
``OUT/sub/model.render/`` with render). Two sources that would map to one
output (``a.obj`` and ``a.off``) keep their extension: ``a.obj.glb``.
``run_relod(out, options)`` regenerates the LODs of a converted library from
its stored glbs. The index (``index.py``) records everything.

Incremental key: a model is skipped when its row is ``done`` (its glb still
exists) or failed for a reason a rerun would repeat (``FINAL_FAILURES``), with the same source SHA-256 and the same settings
hash (``settings_hash``: every option, the render flag and the gltf-thumbs
version). ``--retry-failed`` redoes failed ones, ``--force`` everything.

Design:
- Hashing: the source's size and mtime_ns are stored with its hash; a file
  whose stat did not change is not read again (as git and make do), a file
  whose stat changed is hashed and only converted if its content changed.
  ``--rehash`` reads everything. Measured over the corpus (54 models,
  43 MB): walking the tree 17 ms, stat 0.4 ms, hashing everything 125 ms;
  a studio library is TBs, where only the stat check keeps a no-op run cheap.
- Options travel to workers as the plain dict that is hashed (``settings``),
  rebuilt there by ``options_from_dict``: a worker with an older or newer
  gltf-thumbs (a cluster mid-upgrade) fills options it lacks with its
  defaults instead of failing on a pickled dataclass of another shape.
- A run that has nothing to do imports neither NumPy nor trimesh nor Dask
  and starts no worker: discovery, stat and one SQLite read (this is why
  batch_cli parses --lods itself: ``pipeline.parse_lods`` would import every
  stage, 1.1 s). Measured on the corpus with 2 workers: first run 32.4 s,
  second run 0.36 s wall (1.1%), most of it the interpreter and typer.
- Order: models are converted largest file first, so a big model does not
  start last and leave the other workers idle at the end.
- Crash safety: the coordinator writes each file through a temp file and a
  rename, then commits the model's row (one transaction per model), then
  deletes files the previous row listed that the new one does not. Temp
  files of a killed run (``.NAME.*.tmp``) are removed at the start of the
  next. A lock file (``OUT/.gltf-thumbs.lock``, flock) refuses a second
  batch on the same folder.
"""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import os
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import InputError
from .index import FILENAME, Index

# the formats load.py reads (tests check this equals load.FORMATS); kept here so a
# run with nothing to do does not import trimesh
EXTENSIONS = (".obj", ".off", ".ply", ".stl", ".glb", ".gltf", ".3mf", ".dae")
LOCK = ".gltf-thumbs.lock"
# failures that the same source, settings and limits would repeat; the others
# (crash, bug, render) may be the machine's or the code's, and are tried again
FINAL_FAILURES = ("input", "timeout", "memory")
_TMP = re.compile(r"^\..+\.[A-Za-z0-9_]{6,}\.tmp$")  # glb.write_atomic's temp names


@dataclass(frozen=True)
class Source:
    rel: str  # relative to the source root, '/' separated; the index key
    path: Path  # absolute
    base: str = ""  # output path relative to OUT without suffix


@dataclass
class Summary:
    total: int = 0
    converted: int = 0
    skipped: int = 0
    skipped_failed: int = 0  # of the skipped, models that failed before
    failed: int = 0
    seconds: float = 0.0
    bytes_written: int = 0
    library_bytes: int = 0
    interrupted: bool = False
    gone: int = 0  # rows of the index whose source is no longer under SRC (kept)
    failures: list[tuple[str, str]] = field(default_factory=list)


# ---- discovery ---------------------------------------------------------------------


def discover(src: str | Path, out: str | Path | None = None) -> tuple[Path, list[Source]]:
    """(source root, sources sorted by rel) of a folder or a list file."""
    src = Path(src)
    if src.is_dir():
        root = src.resolve()
        skip = Path(out).resolve() if out is not None else None
        found = []
        for dirpath, dirnames, filenames in os.walk(root):
            here = Path(dirpath)
            dirnames[:] = sorted(d for d in dirnames if not d.startswith(".") and here / d != skip)
            for name in filenames:
                if not name.startswith(".") and name.lower().endswith(EXTENSIONS):
                    found.append(here / name)
    elif src.is_file():
        found = []
        for line in src.read_text(errors="replace").splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                p = Path(line).expanduser()
                found.append((p if p.is_absolute() else src.parent / p).resolve())
        if not found:
            raise InputError(src, "the list names no model")
        root = Path(os.path.commonpath([p.parent for p in found]))
    else:
        raise InputError(src, "no such folder or list file")
    sources = sorted({p.relative_to(root).as_posix(): p for p in found}.items())
    # output names: the stem, or the whole name when two sources share a stem
    stems: dict[str, int] = {}
    for rel, _ in sources:
        key = rel.rsplit(".", 1)[0]
        stems[key] = stems.get(key, 0) + 1
    out_list = []
    for rel, p in sources:
        key = rel.rsplit(".", 1)[0]
        out_list.append(Source(rel, p, key if stems[key] == 1 else rel))
    return root, out_list


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ---- settings ----------------------------------------------------------------------


def settings_dict(options, render: bool) -> dict:
    return {
        "gltf_thumbs": __version__,
        "options": dataclasses.asdict(options),
        "render": bool(render),
    }


def settings_hash(settings: dict) -> str:
    text = json.dumps(settings, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def options_from_dict(d: dict):
    """The inverse of ``dataclasses.asdict`` for ``Options`` (lists become tuples)."""
    from ..options import Options

    def build(cls, values):
        kwargs = {}
        names = {f.name: f for f in dataclasses.fields(cls)}
        for k, v in values.items():
            if k not in names:
                continue  # an option that no longer exists
            f = names[k]
            default = (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            )
            if dataclasses.is_dataclass(default):
                v = build(type(default), v)
            elif isinstance(v, list):
                v = tuple(v)
            kwargs[k] = v
        return cls(**kwargs)

    return build(Options, d)


# ---- the coordinator ---------------------------------------------------------------


class _Lock:
    def __init__(self, out: Path):
        out.mkdir(parents=True, exist_ok=True)
        self.fh = open(out / LOCK, "w")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.fh.close()
            raise InputError(out, "another gltf-thumbs batch is writing into this folder") from None

    def release(self) -> None:
        self.fh.close()


def _clean_temp(out: Path) -> int:
    n = 0
    for dirpath, _, filenames in os.walk(out):
        for name in filenames:
            if _TMP.match(name):
                os.unlink(os.path.join(dirpath, name))
                n += 1
    return n


def _store(
    out: Path, index: Index, run: int, row: dict, record: dict, keep_stages: bool = False
) -> int:
    """Write a finished model's files, then commit its row; returns bytes written."""
    from ..gltf.glb import write_atomic
    from .worker import _file_kind

    files = record.pop("files", {}) if record["status"] == "done" else {}
    for rel, data in files.items():
        write_atomic(out / rel, data)
    listed = [(rel, _file_kind(rel), len(data)) for rel, data in files.items()]
    keys = ("status", "error", "error_kind", "glb", "glb_bytes", "faces", "vertices", "parts",
            "seconds", "worker")  # fmt: skip
    model = {**row, **{k: record[k] for k in keys if k in record}}
    if record.get("source_sha256"):
        model["source_sha256"] = record["source_sha256"]
    elif not keep_stages and model.get("source_bytes") is not None:
        # killed workers (timeout, memory, crash) report no hash: the row needs one to
        # know next time whether the same source would fail the same way
        try:
            model["source_sha256"] = file_sha256(Path(model["source_path"]))
        except OSError:
            pass
    if record["status"] != "done" and keep_stages:  # a failed relod keeps the old glb row
        return 0
    stale = index.record(
        run, model, record.get("stages", {}), record.get("lods", []), listed, keep_stages
    )
    for rel in stale:
        p = out / rel
        p.unlink(missing_ok=True)
        for parent in p.parents:  # drop folders the stale files leave empty
            if parent == out or not parent.is_relative_to(out):
                break
            try:
                parent.rmdir()
            except OSError:
                break
    return sum(len(d) for d in files.values())


def _drive(out: Path, index: Index, run: int, engine, spec: str, jobs: list[tuple[dict, dict]],
           summary: Summary, on_result: Callable | None, keep_stages: bool = False) -> None:  # fmt: skip
    t0 = time.perf_counter()
    try:
        for i, record in engine.map(spec, [p for p, _ in jobs]):
            row = jobs[i][1]
            summary.bytes_written += _store(out, index, run, row, record, keep_stages)
            if record["status"] == "done":
                summary.converted += 1
            else:
                summary.failed += 1
                summary.failures.append((row["source"], record["error"]))
            if on_result:
                on_result(row["source"], record, summary)
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        summary.seconds += time.perf_counter() - t0


def run_batch(src, out, options=None, *, render: bool = False, workers: int = 1,
              scheduler: str | None = None, time_limit: float | None = None,
              memory_limit: int | None = None, force: bool = False, retry_failed: bool = False,
              rehash: bool = False, job: str | None = None,
              on_plan: Callable | None = None, on_result: Callable | None = None) -> Summary:  # fmt: skip
    """Convert every model of ``src`` into ``out``; see the module header.

    on_plan(total, todo)              : called once the work is known
    on_result(source, record, summary): called as each model finishes
    job : "module:function" run per model in the workers (tests use their own)
    """
    from ..options import Options
    from .engines import make_engine
    from .worker import CONVERT_JOB, DEFAULT_MEMORY_LIMIT, DEFAULT_TIME_LIMIT

    options = options or Options()
    out = Path(out)
    t_start = time.perf_counter()
    root, sources = discover(src, out)
    existed = out.exists()
    lock = _Lock(out)
    try:
        _clean_temp(out)
        settings = settings_dict(options, render)
        digest = settings_hash(settings)
        with Index(out) as index:
            rows = index.rows()
            summary = Summary(total=len(sources))
            summary.gone = len(set(rows) - {s.rel for s in sources})
            jobs, restat = [], []
            for s in sources:
                st = s.path.stat() if s.path.is_file() else None
                old = rows.get(s.rel)
                row = {"source": s.rel, "source_path": str(s.path), "settings": digest,
                       "source_bytes": st.st_size if st else None,
                       "source_mtime_ns": st.st_mtime_ns if st else None}  # fmt: skip
                if old is not None and st is not None and not force:
                    same_stat = (old.source_bytes, old.source_mtime_ns) == (
                        st.st_size,
                        st.st_mtime_ns,
                    )
                    sha = old.source_sha256 if same_stat and not rehash else file_sha256(s.path)
                    fresh = sha == old.source_sha256 and old.settings == digest
                    if sha == old.source_sha256 and not same_stat:
                        restat.append((st.st_size, st.st_mtime_ns, s.rel))  # touched, not changed
                    if fresh and old.status == "done" and old.glb and (out / old.glb).is_file():
                        summary.skipped += 1
                        continue
                    if fresh and old.error_kind in FINAL_FAILURES and not retry_failed:
                        summary.skipped += 1
                        summary.skipped_failed += 1
                        continue
                payload = {
                    "source": str(s.path),
                    "base": s.base,
                    "options": settings["options"],
                    "render": render,
                }
                jobs.append((payload, row))
            index.update_stats(restat)
            jobs.sort(key=lambda j: -(j[1]["source_bytes"] or 0))  # largest first
            if on_plan:
                on_plan(len(sources), len(jobs))
            if jobs:
                index.add_settings(digest, settings)
                engine = make_engine(workers, scheduler, time_limit or DEFAULT_TIME_LIMIT,
                                     DEFAULT_MEMORY_LIMIT if memory_limit is None else memory_limit)  # fmt: skip
                run = index.start_run(
                    "batch", str(root), digest, engine.name, engine.workers, len(sources)
                )
                try:
                    _drive(out, index, run, engine, job or CONVERT_JOB, jobs, summary, on_result)
                finally:
                    if hasattr(engine, "close"):
                        engine.close()
                    summary.seconds = time.perf_counter() - t_start
                    index.finish_run(run, summary.converted, summary.skipped, summary.failed,
                                     summary.seconds, summary.interrupted)  # fmt: skip
            summary.library_bytes = index.totals()["bytes"]
    except InputError:  # e.g. no scheduler: leave nothing behind in a new folder
        if not existed:
            lock.release()
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        lock.release()
    summary.seconds = time.perf_counter() - t_start
    return summary


def run_relod(out, options, *, workers: int = 1, scheduler: str | None = None,
              time_limit: float | None = None, memory_limit: int | None = None,
              render: bool | None = None, on_plan: Callable | None = None,
              on_result: Callable | None = None) -> Summary:  # fmt: skip
    """New LODs for every converted model of ``out`` from its stored glb.

    ``options`` gives the LODs and the approximate/geometry/write options; the
    load/decompose/describe options of each row's settings are kept (they are
    baked into its parts descriptor), so the row's new settings hash is the
    one a ``batch`` with the same options would compute, and that batch skips.
    render None: re-render the models that were rendered.
    """
    from .engines import make_engine
    from .worker import DEFAULT_MEMORY_LIMIT, DEFAULT_TIME_LIMIT, RELOD_JOB

    out = Path(out)
    if not (out / FILENAME).is_file():
        raise InputError(out, f"has no {FILENAME}: not a library written by `gltf-thumbs batch`")
    t_start = time.perf_counter()
    lock = _Lock(out)
    try:
        with Index(out) as index:
            rows = [r for r in index.rows().values() if r.status == "done"]
            summary = Summary(total=len(rows))
            jobs, new_settings = [], {}
            for r in rows:
                old = index.settings_json(r.settings) or {"options": {}, "render": False}
                stored = options_from_dict(old["options"])
                merged = dataclasses.replace(stored, lods=options.lods, approximate=options.approximate,
                                             geometry=options.geometry, write=options.write)  # fmt: skip
                rend = old.get("render", False) if render is None else render
                settings = settings_dict(merged, rend)
                digest = settings_hash(settings)
                new_settings[digest] = settings
                base = r.glb[: -len(".glb")]
                payload = {
                    "glb": str(out / r.glb),
                    "base": base,
                    "options": settings["options"],
                    "render": rend,
                }
                jobs.append((payload, {"source": r.source, "settings": digest}))
            if on_plan:
                on_plan(len(rows), len(jobs))
            if jobs:
                for digest, settings in new_settings.items():
                    index.add_settings(digest, settings)
                # relod keeps each row's source columns: fill them from the current row
                full = {r["source"]: r for r in _source_columns(index)}
                for _, row in jobs:
                    row.update({k: v for k, v in full[row["source"]].items() if k not in row})
                engine = make_engine(workers, scheduler, time_limit or DEFAULT_TIME_LIMIT,
                                     DEFAULT_MEMORY_LIMIT if memory_limit is None else memory_limit)  # fmt: skip
                run = index.start_run("relod", None, None, engine.name, engine.workers, len(rows))
                try:
                    _drive(
                        out,
                        index,
                        run,
                        engine,
                        RELOD_JOB,
                        jobs,
                        summary,
                        on_result,
                        keep_stages=True,
                    )
                finally:
                    if hasattr(engine, "close"):
                        engine.close()
                    summary.seconds = time.perf_counter() - t_start
                    index.finish_run(run, summary.converted, 0, summary.failed, summary.seconds,
                                     summary.interrupted)  # fmt: skip
            summary.library_bytes = index.totals()["bytes"]
    finally:
        lock.release()
    summary.seconds = time.perf_counter() - t_start
    return summary


def _source_columns(index: Index) -> list[dict]:
    cols = (
        "source",
        "source_path",
        "source_bytes",
        "source_mtime_ns",
        "source_sha256",
        "faces",
        "vertices",
    )
    return [dict(zip(cols, r)) for r in index.db.execute(f"SELECT {', '.join(cols)} FROM models")]
