"""Batch jobs and the killable worker processes that run them.

A job is a function ``job(payload: dict) -> dict`` (``convert_job``,
``relod_job``) that runs in a *child process* and returns a record: status,
error, stage timings, LOD counts and the bytes of every file it made, named
relative to the output folder. Jobs never write into the output folder; the
coordinator does, so a worker can be on another machine and the SQLite
index has one writer.

Each ``Child`` is a ``python -m gltf_thumbs.batch.worker`` subprocess talking
length-prefixed pickles over its stdin/stdout, with an address-space limit
(``RLIMIT_AS``); past the time limit the parent kills it and starts a fresh
one. The child wraps the stage functions of the pipeline driver with a
one-message notifier, so a timeout names the stage it hung in. Why processes,
and what a child costs: docs/decisions/batch.md.
"""

from __future__ import annotations

import importlib
import os
import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ..options import BatchOptions

CONVERT_JOB = "gltf_thumbs.batch.worker:convert_job"
RELOD_JOB = "gltf_thumbs.batch.worker:relod_job"
DEFAULT_TIME_LIMIT = BatchOptions.time_limit  # seconds per model
DEFAULT_MEMORY_LIMIT = BatchOptions.memory_limit  # bytes of address space per worker process
_HEADER = struct.Struct("<Q")
# an idle child exits after this long (a Dask worker keeps its child between
# batches); the parent replaces a child idle for IDLE_EXIT - 60 s before use
IDLE_EXIT = 600.0

# pipeline function -> stage name (see header)
_STAGE_HOOKS = {"load_mesh": "load", "decompose": "decompose", "describe": "describe",
                "approximate": "approximate", "build_geometry": "geometry", "glb_bytes": "write",
                "read_glb": "read"}  # fmt: skip


def failure(kind: str, reason: str, **extra) -> dict:
    """A failed record: kind is input | timeout | memory | crash | bug | render."""
    return {"status": "failed", "error_kind": kind, "error": " ".join(str(reason).split()), **extra}


# ---- jobs (run inside a child) ----------------------------------------------------


def _collect(tmp: Path, base: str) -> dict[str, bytes]:
    """Every file under tmp, renamed from tmp's layout to OUT-relative paths under base."""
    out = {}
    prefix = base.rsplit("/", 1)[0] + "/" if "/" in base else ""
    for p in sorted(tmp.rglob("*")):
        if p.is_file():
            out[prefix + p.relative_to(tmp).as_posix()] = p.read_bytes()
    return out


def _lod_rows(geometry) -> list[tuple]:
    return [(t.budget, len(t.cylinders), len(t.parts_kept), len(t.parts_dropped), float(t.error))
            for t in geometry.thumbnails]  # fmt: skip


def _render(glb: Path, out_dir: Path) -> None:
    from ..renderer.fallbacks import write_fallbacks

    write_fallbacks(glb, out_dir)


def _run_stages(payload: dict, make: Callable[[Path], object]) -> dict:
    """Run ``make(glb_tmp_path) -> Result`` (and the renders) in a temp dir; the record."""
    from ..errors import InputError

    base = payload["base"]  # OUT-relative output path without suffix, e.g. "sub/model"
    name = base.rsplit("/", 1)[-1]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gltf-thumbs-job-") as tmp:
        tmp = Path(tmp)
        try:
            result = make(tmp / f"{name}.glb")
        except InputError as exc:
            return failure("input", exc.reason)
        timings = dict(result.timings)
        if payload.get("render"):
            r0 = time.perf_counter()
            try:
                _render(tmp / f"{name}.glb", tmp / f"{name}.render")
            except (ImportError, InputError, RuntimeError, OSError) as exc:
                return failure("render", f"render failed: {type(exc).__name__}: {exc}")
            timings["render"] = time.perf_counter() - r0
        files = _collect(tmp, base)
    mesh = result.mesh
    return {
        "status": "done",
        "glb": f"{base}.glb",
        "glb_bytes": result.size,
        "faces": int(len(mesh.faces)) if len(mesh.faces) else None,
        "vertices": int(len(mesh.vertices)) if len(mesh.faces) else None,
        "parts": len(result.descriptor.parts),
        "stages": timings,
        "lods": _lod_rows(result.geometry),
        "files": files,
        "seconds": time.perf_counter() - t0,
    }


def convert_job(payload: dict) -> dict:
    """payload: source (absolute path), base, options (a settings dict), render. The source is hashed here."""
    import hashlib

    from ..pipeline import convert
    from .settings import options_from_dict

    source = payload["source"]
    options = options_from_dict(payload["options"])
    try:
        with open(source, "rb") as fh:
            sha = hashlib.file_digest(fh, "sha256").hexdigest() if hasattr(hashlib, "file_digest") \
                else hashlib.sha256(fh.read()).hexdigest()  # fmt: skip
    except OSError as exc:
        return failure("input", f"cannot read: {exc.strerror or exc}")
    record = _run_stages(payload, lambda out: convert(source, out, options.lods, options))
    record["source_sha256"] = sha
    return record


def relod_job(payload: dict) -> dict:
    """payload: glb (absolute path of the stored glb), base, options, render."""
    from ..pipeline import regenerate
    from .settings import options_from_dict

    options = options_from_dict(payload["options"])
    record = _run_stages(
        payload, lambda out: regenerate(payload["glb"], out, options.lods, options)
    )
    if record["status"] == "done":
        record["stages"] = {"regenerate": record["stages"].pop("total"), **record["stages"]}
        record.pop("faces"), record.pop("vertices")
    return record


def resolve(spec: str) -> Callable[[dict], dict]:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


# ---- the child process -------------------------------------------------------------


def _send(fh, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(_HEADER.pack(len(data)) + data)
    fh.flush()


def _recv(fh):
    head = fh.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (n,) = _HEADER.unpack(head)
    return pickle.loads(fh.read(n))


def _child_main(memory_limit: int) -> None:
    import resource

    try:  # die with the parent (Linux)
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if memory_limit > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))
    # the protocol owns the real stdout; anything a library prints goes to stderr
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    inp = os.fdopen(os.dup(0), "rb")
    from .. import pipeline  # imported once per child, before the first model
    from . import settings  # noqa: F401 (the jobs' options_from_dict)

    try:  # stages/load.py imports trimesh on first use: not on the first model's clock
        import trimesh  # noqa: F401
    except ImportError:
        pass

    def notify(stage, fn):
        def wrapped(*a, **k):
            _send(out, ("stage", stage))
            return fn(*a, **k)

        return wrapped

    for attr, stage in _STAGE_HOOKS.items():
        if callable(getattr(pipeline, attr, None)):
            setattr(pipeline, attr, notify(stage, getattr(pipeline, attr)))
    _send(out, ("ready", os.getpid()))
    while True:
        if not select.select([inp], [], [], IDLE_EXIT)[0]:
            return  # idle: give the memory back
        msg = _recv(inp)
        if msg is None:
            return
        spec, payload = msg
        _send(out, ("started", os.getpid()))  # the parent's time limit starts here
        fatal = False
        try:
            record = resolve(spec)(payload)
        except MemoryError:
            record = failure(
                "memory", f"ran out of memory (limit {memory_limit / 2**30:.1f} GiB per worker)"
            )
            fatal = True
        except Exception as exc:  # a bug in gltf-thumbs; recorded, the batch goes on
            record = failure("bug", f"{type(exc).__name__}: {exc}")
        _send(out, ("result", record, fatal))
        if fatal:
            return


class Child:
    """One worker subprocess, started on first use and replaced after a kill."""

    def __init__(self, memory_limit: int = DEFAULT_MEMORY_LIMIT):
        self.memory_limit = memory_limit
        self.proc: subprocess.Popen | None = None
        self.log = None
        self.buf = b""
        self.last_used = 0.0

    def _start(self) -> None:
        env = dict(os.environ)
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")
        self.log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gltf_thumbs.batch.worker", str(self.memory_limit)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, env=env,
        )  # fmt: skip
        self.buf = b""

    def close(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            for fh in (self.proc.stdin, self.proc.stdout):
                fh.close()
            self.proc = None
        if self.log is not None:
            self.log.close()
            self.log = None

    def _last_stderr(self) -> str:
        self.log.seek(0)
        lines = [ln for ln in self.log.read().decode(errors="replace").splitlines() if ln.strip()]
        return lines[-1].strip()[:300] if lines else ""

    def _read(self, deadline: float):
        """The next message, or 'timeout' / 'eof'."""
        fd = self.proc.stdout.fileno()
        while True:
            if len(self.buf) >= _HEADER.size:
                (n,) = _HEADER.unpack_from(self.buf)
                if len(self.buf) >= _HEADER.size + n:
                    msg = pickle.loads(self.buf[_HEADER.size : _HEADER.size + n])
                    self.buf = self.buf[_HEADER.size + n :]
                    return msg
            left = deadline - time.monotonic()
            if left <= 0:
                return "timeout"
            ready, _, _ = select.select([fd], [], [], left)
            if ready:
                chunk = os.read(fd, 1 << 20)
                if not chunk:
                    return "eof"
                self.buf += chunk

    def run(self, spec: str, payload: dict, time_limit: float) -> dict:
        """Run one job with a time limit; always returns a record."""
        stale = time.monotonic() - self.last_used > IDLE_EXIT - 60
        if self.proc is None or self.proc.poll() is not None or stale:
            self.close()
            self._start()
            if self._read(time.monotonic() + 120) in ("timeout", "eof"):
                reason = self._last_stderr() or "no message"
                self.close()
                return failure("crash", f"worker process did not start: {reason}")
        try:
            self.last_used = time.monotonic()
            _send(self.proc.stdin, (spec, payload))
        except BrokenPipeError:
            self.close()
            return failure("crash", "worker process died before the model was sent")
        # the limit runs from the child's "started" (not from the send: a busy
        # machine may take a while to wake the child); until then, as for "ready"
        started = time.monotonic()
        deadline = started + max(time_limit, 120)
        stage = "start"
        while True:
            msg = self._read(deadline)
            if msg == "timeout":
                self.close()
                return failure("timeout", f"timed out after {time_limit:g} s in stage {stage}",
                               seconds=time.monotonic() - started)  # fmt: skip
            if msg == "eof":
                code = self.proc.wait()
                why = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit code {code}"
                last = self._last_stderr()
                self.close()
                return failure("crash", f"worker process died ({why}) in stage {stage}"
                               + (f"; last message: {last}" if last else ""),
                               seconds=time.monotonic() - started)  # fmt: skip
            if msg[0] == "started":
                started = time.monotonic()
                deadline = started + time_limit
            elif msg[0] == "stage":
                stage = msg[1]
            elif msg[0] == "result":
                record = msg[1]
                record.setdefault("seconds", time.monotonic() - started)
                record["worker"] = f"{socket.gethostname()}:{self.proc.pid}"
                self.last_used = time.monotonic()  # the child's idle clock starts now
                if msg[2]:  # the child exits after this (MemoryError): start afresh next time
                    self.close()
                return record


if __name__ == "__main__":
    _child_main(int(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_MEMORY_LIMIT)
