"""Batch conversion of whole asset libraries, incremental, with an index.

``run_batch(src, out, options)`` converts every model under a folder
(recursively, by the extensions ``load`` reads) or listed in a text file
(one path a line, ``#`` comments, relative to the list's folder) into
``out``, mirroring the source tree: ``SRC/sub/model.obj`` becomes
``OUT/sub/model.glb`` (``model.lod7.glb`` ... with split, renders in
``OUT/sub/model.render/``). Two sources that would map to one output
(``a.obj`` and ``a.off``) keep their extension: ``a.obj.glb``.
``run_relod(out, options)`` regenerates the LODs of a converted library from
its stored glbs. Both plan their jobs, then share one execution path
(``_execute``): engine, run row, results stored as they come. The index
(``index.py``) records everything.

Incremental key (``skip_rule``): a model is skipped when its row has the same
source SHA-256 and settings hash (``settings.settings_hash``: every option,
the render flag, the version) and is ``done`` with its glb still there, or
failed for a reason a rerun would repeat (``FINAL_FAILURES``) unless
``retry_failed``. A source whose size and mtime did not change is not read
again. Measurements and design notes: docs/decisions/batch.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import os
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError
from .index import FILENAME, Index, Row, file_kind
from .settings import options_from_dict, settings_dict, settings_hash

__all__ = ["discover", "file_sha256", "options_from_dict", "run_batch", "run_relod",
           "settings_dict", "settings_hash", "skip_rule"]  # fmt: skip

# the formats stages/load.py reads (tests check this equals load.FORMATS); kept here so a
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

    files = record.pop("files", {}) if record["status"] == "done" else {}
    for rel, data in files.items():
        write_atomic(out / rel, data)
    listed = [(rel, file_kind(rel), len(data)) for rel, data in files.items()]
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


# ---- planning: what to run -----------------------------------------------------------


def skip_rule(old: Row, sha: str, digest: str, out: Path, retry_failed: bool = False) -> str | None:
    """Why a model with row ``old`` and source hash ``sha`` is skipped under
    settings ``digest``: "done", "failed", or None (convert it)."""
    if sha != old.source_sha256 or old.settings != digest:
        return None
    if old.status == "done" and old.glb and (out / old.glb).is_file():
        return "done"
    if old.error_kind in FINAL_FAILURES and not retry_failed:
        return "failed"
    return None


def _plan_batch(index: Index, sources: list[Source], out: Path, settings: dict, render: bool,
                summary: Summary, force: bool, retry_failed: bool, rehash: bool) -> list:  # fmt: skip
    """(payload, row) per model to convert; counts the skipped ones in ``summary``."""
    digest = settings_hash(settings)
    rows = index.rows()
    summary.gone = len(set(rows) - {s.rel for s in sources})
    jobs, restat = [], []
    for s in sources:
        st = s.path.stat() if s.path.is_file() else None
        old = rows.get(s.rel)
        row = {"source": s.rel, "source_path": str(s.path), "settings": digest,
               "source_bytes": st.st_size if st else None,
               "source_mtime_ns": st.st_mtime_ns if st else None}  # fmt: skip
        if old is not None and st is not None and not force:
            same_stat = (old.source_bytes, old.source_mtime_ns) == (st.st_size, st.st_mtime_ns)
            sha = old.source_sha256 if same_stat and not rehash else file_sha256(s.path)
            if sha == old.source_sha256 and not same_stat:
                restat.append((st.st_size, st.st_mtime_ns, s.rel))  # touched, not changed
            why = skip_rule(old, sha, digest, out, retry_failed)
            if why is not None:
                summary.skipped += 1
                summary.skipped_failed += why == "failed"
                continue
        payload = {"source": str(s.path), "base": s.base, "options": settings["options"],
                   "render": render}  # fmt: skip
        jobs.append((payload, row))
    index.update_stats(restat)
    jobs.sort(key=lambda j: -(j[1]["source_bytes"] or 0))  # largest first
    return jobs


def _plan_relod(index: Index, out: Path, options, render: bool | None) -> tuple[list, dict]:
    """(payload, row) per done model, and the new settings by hash (see ``run_relod``)."""
    jobs, new_settings = [], {}
    sources = index.source_columns()
    for r in (r for r in index.rows().values() if r.status == "done"):
        old = index.settings_json(r.settings) or {"options": {}, "render": False}
        merged = dataclasses.replace(options_from_dict(old["options"]), lods=options.lods,
                                     approximate=options.approximate, geometry=options.geometry,
                                     write=options.write, instanced=options.instanced)  # fmt: skip
        rend = old.get("render", False) if render is None else render
        settings = settings_dict(merged, rend)
        digest = settings_hash(settings)
        new_settings[digest] = settings
        payload = {"glb": str(out / r.glb), "base": r.glb[: -len(".glb")],
                   "options": settings["options"], "render": rend}  # fmt: skip
        # relod keeps each row's source columns
        jobs.append((payload, {**sources[r.source], "source": r.source, "settings": digest}))
    return jobs, new_settings


# ---- execution: one path for batch and relod -----------------------------------------


@dataclass(frozen=True)
class _Run:
    """What ``_execute`` needs besides the jobs: the run row and the engine."""

    command: str  # "batch" or "relod"
    source_root: str | None
    digest: str | None
    spec: str  # "module:function" of the job
    workers: int
    scheduler: str | None
    time_limit: float | None
    memory_limit: int | None
    keep_stages: bool = False  # relod: a failed model keeps its old row


def _execute(out: Path, index: Index, run: _Run, jobs: list, settings: dict[str, dict],
             summary: Summary, t_start: float, on_plan, on_result) -> None:  # fmt: skip
    """Run ``jobs`` on an engine, storing each result as it comes; fills ``summary``."""
    from .engines import make_engine
    from .worker import DEFAULT_MEMORY_LIMIT, DEFAULT_TIME_LIMIT

    if on_plan:
        on_plan(summary.total, len(jobs))
    if jobs:
        for digest, s in settings.items():
            index.add_settings(digest, s)
        engine = make_engine(run.workers, run.scheduler, run.time_limit or DEFAULT_TIME_LIMIT,
                             DEFAULT_MEMORY_LIMIT if run.memory_limit is None else run.memory_limit)  # fmt: skip
        row = index.start_run(run.command, run.source_root, run.digest, engine.name,
                              engine.workers, summary.total)  # fmt: skip
        try:
            _drive(out, index, row, engine, run.spec, jobs, summary, on_result, run.keep_stages)
        finally:
            if hasattr(engine, "close"):
                engine.close()
            summary.seconds = time.perf_counter() - t_start
            index.finish_run(row, summary.converted, summary.skipped, summary.failed,
                             summary.seconds, summary.interrupted)  # fmt: skip
    summary.library_bytes = index.totals()["bytes"]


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


@contextlib.contextmanager
def _locked(out: Path, remove_if_new: bool = False):
    """Hold OUT's lock; with ``remove_if_new``, an InputError removes an OUT made here."""
    existed = out.exists()
    lock = _Lock(out)
    try:
        yield
    except InputError:  # e.g. no scheduler: leave nothing behind in a new folder
        if remove_if_new and not existed:
            lock.release()
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        lock.release()


# ---- the entry points ------------------------------------------------------------------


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
    from .worker import CONVERT_JOB

    options = options or Options()
    out = Path(out)
    t_start = time.perf_counter()
    root, sources = discover(src, out)
    with _locked(out, remove_if_new=True), Index(out) as index:
        _clean_temp(out)
        settings = settings_dict(options, render)
        digest = settings_hash(settings)
        summary = Summary(total=len(sources))
        jobs = _plan_batch(index, sources, out, settings, render, summary, force, retry_failed,
                           rehash)  # fmt: skip
        run = _Run("batch", str(root), digest, job or CONVERT_JOB, workers, scheduler, time_limit,
                   memory_limit)  # fmt: skip
        _execute(out, index, run, jobs, {digest: settings}, summary, t_start, on_plan, on_result)
    summary.seconds = time.perf_counter() - t_start
    return summary


def run_relod(out, options, *, workers: int = 1, scheduler: str | None = None,
              time_limit: float | None = None, memory_limit: int | None = None,
              render: bool | None = None, on_plan: Callable | None = None,
              on_result: Callable | None = None) -> Summary:  # fmt: skip
    """New LODs for every converted model of ``out`` from its stored glb.

    ``options`` gives the LODs and the approximate/geometry/write/instanced options; the
    load/decompose/describe options of each row's settings are kept (they are
    baked into its parts descriptor), so the row's new settings hash is the
    one a ``batch`` with the same options would compute, and that batch skips.
    render None: re-render the models that were rendered.
    """
    from .worker import RELOD_JOB

    out = Path(out)
    if not (out / FILENAME).is_file():
        raise InputError(out, f"has no {FILENAME}: not a library written by `gltf-thumbs batch`")
    t_start = time.perf_counter()
    with _locked(out), Index(out) as index:
        jobs, new_settings = _plan_relod(index, out, options, render)
        summary = Summary(total=len(jobs))
        run = _Run("relod", None, None, RELOD_JOB, workers, scheduler, time_limit, memory_limit,
                   keep_stages=True)  # fmt: skip
        _execute(out, index, run, jobs, new_settings, summary, t_start, on_plan, on_result)
    summary.seconds = time.perf_counter() - t_start
    return summary
