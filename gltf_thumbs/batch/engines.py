"""Where batch jobs run: a local pool of worker processes, or a Dask cluster.

Both engines drive ``worker.Child`` processes (see that module for the time
and memory limits) and yield ``(index, record)`` as models finish. Local:
one thread per child in the parent, waiting on pipes. Dask: one task per
model; each Dask worker thread drives its own persistent child with the same
limits, so a hostile model fails alone there too. On a cluster the sources
must be mounted at the same path on every worker; outputs travel back as
bytes. Measurements: docs/decisions/batch.md.
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Iterator

from .worker import DEFAULT_MEMORY_LIMIT, DEFAULT_TIME_LIMIT, Child, failure


class LocalEngine:
    """N worker processes on this machine."""

    def __init__(self, workers: int, time_limit: float = DEFAULT_TIME_LIMIT,
                 memory_limit: int = DEFAULT_MEMORY_LIMIT):  # fmt: skip
        self.workers = max(1, workers)
        self.time_limit = time_limit
        self.memory_limit = memory_limit
        self.name = "local"

    def map(self, spec: str, payloads: list[dict]) -> Iterator[tuple[int, dict]]:
        """Yield (index, record) as models finish."""
        if not payloads:
            return
        todo: queue.Queue = queue.Queue()
        for item in enumerate(payloads):
            todo.put(item)
        done: queue.Queue = queue.Queue()
        stop = threading.Event()
        children = [Child(self.memory_limit) for _ in range(min(self.workers, len(payloads)))]

        def work(child: Child) -> None:
            try:
                while not stop.is_set():
                    try:
                        i, payload = todo.get_nowait()
                    except queue.Empty:
                        return
                    try:
                        record = child.run(spec, payload, self.time_limit)
                    except Exception as exc:  # never leave the coordinator waiting
                        child.close()
                        record = failure("bug", f"{type(exc).__name__}: {exc}")
                    done.put((i, record))
            finally:
                child.close()

        threads = [threading.Thread(target=work, args=(c,), daemon=True) for c in children]
        for t in threads:
            t.start()
        try:
            for _ in range(len(payloads)):
                yield done.get()
        finally:
            stop.set()
            for c in children:  # kill what is still running (interrupted run)
                if c.proc is not None and c.proc.poll() is None:
                    c.proc.kill()
            for t in threads:
                t.join(timeout=5)


_local = threading.local()


def run_on_dask_worker(spec: str, payload: dict, time_limit: float, memory_limit: int) -> dict:
    """The Dask task: run the job in this worker thread's own child process."""
    child = getattr(_local, "child", None)
    if child is None or child.memory_limit != memory_limit:
        child = _local.child = Child(memory_limit)
    return child.run(spec, payload, time_limit)


class DaskEngine:
    """The same jobs on a Dask distributed cluster (``tcp://HOST:PORT``)."""

    def __init__(self, scheduler: str, time_limit: float = DEFAULT_TIME_LIMIT,
                 memory_limit: int = DEFAULT_MEMORY_LIMIT, connect_timeout: float = 20):  # fmt: skip
        from distributed import Client

        from ..errors import InputError

        try:
            self.client = Client(scheduler, timeout=f"{connect_timeout}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(scheduler, f"cannot reach the Dask scheduler: {exc}") from None
        info = self.client.scheduler_info()
        self.workers = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        self.time_limit = time_limit
        self.memory_limit = memory_limit
        self.name = f"dask {scheduler}"

    def map(self, spec: str, payloads: list[dict]) -> Iterator[tuple[int, dict]]:
        from distributed import as_completed

        if not payloads:
            return
        futures = [self.client.submit(run_on_dask_worker, spec, p, self.time_limit, self.memory_limit,
                                      pure=False, key=f"gltf-thumbs-{i}-{os.urandom(4).hex()}")
                   for i, p in enumerate(payloads)]  # fmt: skip
        where = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                i = where[fut.key]
                try:
                    record = fut.result()
                except Exception as exc:  # KilledWorker and the like: that model fails alone
                    record = failure("crash", f"Dask task failed: {type(exc).__name__}: {exc}")
                fut.release()
                yield i, record
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        self.client.close()


def make_engine(workers: int, scheduler: str | None, time_limit: float, memory_limit: int):
    if scheduler:
        return DaskEngine(scheduler, time_limit, memory_limit)
    return LocalEngine(workers, time_limit, memory_limit)
