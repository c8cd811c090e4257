"""The ``gltf-thumbs batch`` and ``relod`` commands; cli.py calls ``register(app)``.

Thin: flags map onto ``Options`` (through cli.build_options, the same as
``convert``) and onto ``batch.run_batch`` / ``batch.run_relod`` arguments.
The progress bar (rich, which typer brings) shows count, rate and time left
on a terminal; elsewhere (CI logs) a status line is printed every 10 s.
Each failure prints one line as it happens; a summary ends the run. Exit
code 0 when nothing failed, 1 when some models failed (they are in the
index), 2 for bad arguments, 130 when interrupted.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import InputError


def _memory(text: str) -> int:
    t = text.strip().upper().removesuffix("B")
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    try:
        if t in ("0", "NONE", "OFF"):
            return 0
        return int(float(t[:-1]) * scale[t[-1]]) if t and t[-1] in scale else int(t)
    except (ValueError, IndexError):
        raise InputError(
            "--memory", f"'{text}' is not a size like 4G or 512M (0: no limit)"
        ) from None


def build_options(lods: str, split: bool, nseg: int | None, weights: str | None,
                  preset: str | None = None, quantize: bool | None = None):  # fmt: skip
    """The same options as ``convert``'s flags (``cli.build_options``).

    cli and options import no NumPy or trimesh, so a batch with nothing to do
    still starts fast (module header of batch.py).
    """
    from .app import build_options as build

    return build(lods, split, nseg, weights, preset, quantize)


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


class _Reporter:
    def __init__(self, quiet: bool, verb: str):
        self.quiet = quiet
        self.verb = verb
        self.progress = None
        self.task = None
        self.last = 0.0
        self.t0 = time.perf_counter()
        self.todo = 0

    def plan(self, total: int, todo: int) -> None:
        self.todo = todo
        if self.quiet:
            return
        typer.echo(f"{total} models, {todo} to {self.verb}, {total - todo} up to date", err=True)
        if todo and sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,  # fmt: skip
                TimeRemainingColumn,
            )

            self.progress = Progress(
                TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("elapsed,"),
                TimeRemainingColumn(), TextColumn("left"), console=Console(stderr=True),
            )  # fmt: skip
            self.task = self.progress.add_task(self.verb, total=todo, rate="")
            self.progress.start()

    def result(self, source: str, record: dict, summary) -> None:
        n = summary.converted + summary.failed
        rate = n / max(time.perf_counter() - self.t0, 1e-9)
        if record["status"] != "done":
            line = f"failed: {source}: {record['error']}"
            if self.progress is not None:
                self.progress.console.print(line, markup=False, highlight=False)
            else:
                typer.echo(line, err=True)
        if self.progress is not None:
            self.progress.update(self.task, completed=n, rate=f"{rate:.2f} models/s")
        elif not self.quiet and time.perf_counter() - self.last > 10:
            self.last = time.perf_counter()
            left = (self.todo - n) / rate if rate > 0 else 0
            typer.echo(f"[{n}/{self.todo}] {rate:.2f} models/s, {left:.0f} s left", err=True)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()


def _finish(summary, quiet: bool, out: Path, verb: str) -> None:
    if not quiet:
        skipped = f", skipped {summary.skipped}" if verb == "converted" else ""
        if summary.skipped_failed:
            skipped += f" ({summary.skipped_failed} failed before; --retry-failed redoes them)"
        typer.echo(
            f"{verb} {summary.converted}{skipped}, failed {summary.failed} of {summary.total} models "
            f"in {summary.seconds:.2f} s; wrote {_mb(summary.bytes_written)}, library "
            f"{_mb(summary.library_bytes)}; index {out / 'index.sqlite'}"
        )
    if summary.gone and not quiet:
        typer.echo(f"note: {summary.gone} models in the index are no longer in the source "
                   "(their rows and files are kept)", err=True)  # fmt: skip
    if summary.interrupted:
        typer.echo("interrupted: finished models are kept; run again to continue", err=True)
        raise typer.Exit(130)
    if summary.failed:
        raise typer.Exit(1)


def batch_command(
    src: Path = typer.Argument(
        ...,
        help="A folder of models (searched recursively) or a text file listing one path a line.",
    ),
    output: Path = typer.Option(
        ..., "-o", "--output", help="Output folder: mirrors the source tree, holds index.sqlite."
    ),
    lods: str = typer.Option(
        "7,20,50", "--lods", help="Budgets: most d-cylinders per LOD, comma separated."
    ),
    workers: int = typer.Option(
        0, "--workers", "-j", help="Local worker processes (0: one per CPU core)."
    ),
    scheduler: Optional[str] = typer.Option(
        None, "--scheduler", help="Run on a Dask cluster: tcp://HOST:PORT of its scheduler."
    ),
    render: bool = typer.Option(
        False, "--render", help="Also render poster, contact sheet and turntable per model."
    ),
    split: bool = typer.Option(False, "--split", help="Also write one glb per LOD."),
    nseg: Optional[int] = typer.Option(
        None, "--nseg", help="Segments around the widest part's rings (default 12)."
    ),
    preset: str = typer.Option(
        "default", "--preset", help="default, or paper: the paper's exact method."
    ),
    quantize: Optional[bool] = typer.Option(
        None, "--quantize/--no-quantize", help="KHR_mesh_quantization (default: as convert)."
    ),
    weights: Optional[str] = typer.Option(None, "--weights", help="Error weights W1,W2,W3."),
    timeout: float = typer.Option(300.0, "--timeout", help="Per-model time limit, seconds."),
    memory: str = typer.Option(
        "4G", "--memory", help="Address-space limit per worker process (0: none)."
    ),
    force: bool = typer.Option(False, "--force", help="Convert everything again."),
    retry_failed: bool = typer.Option(
        False, "--retry-failed", help="Convert models that failed before again."
    ),
    rehash: bool = typer.Option(
        False, "--rehash", help="Hash every source, even those whose size and mtime did not change."
    ),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Print nothing but failures."),
) -> None:
    """Convert a whole library in parallel, incrementally, with an SQLite index."""
    import os

    from ..batch.coordinator import run_batch

    if timeout <= 0:
        raise InputError("--timeout", f"must be positive, got {timeout:g}")
    if workers < 0:
        raise InputError("--workers", f"must be 0 (one per core) or more, got {workers}")
    options = build_options(lods, split, nseg, weights, preset, quantize)
    reporter = _Reporter(quiet, "convert")
    try:
        summary = run_batch(src, output, options, render=render, workers=workers or os.cpu_count() or 1,
                            scheduler=scheduler, time_limit=timeout, memory_limit=_memory(memory),
                            force=force, retry_failed=retry_failed, rehash=rehash,
                            on_plan=reporter.plan, on_result=reporter.result)  # fmt: skip
    finally:
        reporter.close()
    _finish(summary, quiet, output, "converted")


def relod_command(
    library: Path = typer.Argument(
        ..., help="An output folder of `gltf-thumbs batch` (holds index.sqlite)."
    ),
    lods: str = typer.Option(..., "--lods", help="New budgets, comma separated."),
    workers: int = typer.Option(
        0, "--workers", "-j", help="Local worker processes (0: one per CPU core)."
    ),
    scheduler: Optional[str] = typer.Option(
        None, "--scheduler", help="Run on a Dask cluster: tcp://HOST:PORT."
    ),
    split: bool = typer.Option(False, "--split", help="Also write one glb per LOD."),
    nseg: Optional[int] = typer.Option(
        None, "--nseg", help="Segments around the widest part's rings (default 12)."
    ),
    preset: str = typer.Option(
        "default", "--preset", help="default, or paper: the paper's exact method."
    ),
    quantize: Optional[bool] = typer.Option(
        None, "--quantize/--no-quantize", help="KHR_mesh_quantization (default: as convert)."
    ),
    weights: Optional[str] = typer.Option(None, "--weights", help="Error weights W1,W2,W3."),
    render: Optional[bool] = typer.Option(
        None, "--render/--no-render", help="Render again (default: as the batch did)."
    ),
    timeout: float = typer.Option(300.0, "--timeout", help="Per-model time limit, seconds."),
    memory: str = typer.Option(
        "4G", "--memory", help="Address-space limit per worker process (0: none)."
    ),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Print nothing but failures."),
) -> None:
    """New LODs for a whole converted library from its stored parts descriptors (no sources)."""
    import os

    from ..batch.coordinator import run_relod

    options = build_options(lods, split, nseg, weights, preset, quantize)
    reporter = _Reporter(quiet, "relod")
    try:
        summary = run_relod(library, options, workers=workers or os.cpu_count() or 1, scheduler=scheduler,
                            time_limit=timeout, memory_limit=_memory(memory), render=render,
                            on_plan=reporter.plan, on_result=reporter.result)  # fmt: skip
    finally:
        reporter.close()
    _finish(summary, quiet, library, "regenerated")


def register(app: typer.Typer) -> None:
    """Add the ``batch`` and ``relod`` commands to the gltf-thumbs typer app."""
    app.command("batch")(batch_command)
    app.command("relod")(relod_command)
