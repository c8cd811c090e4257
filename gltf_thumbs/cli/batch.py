"""The ``gltf-thumbs batch`` and ``relod`` commands; cli/app.py calls ``register(app)``.

Thin: flags map onto ``Options`` (through params.build_options, the same as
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
from functools import partial
from pathlib import Path
from typing import Optional

import typer

from . import params


def build_options(lods: str, split: bool, nseg: int | None, weights: str | None,
                  preset: str | None = None, quantize: bool | None = None,
                  instanced: bool | None = None, strict_budget: bool | None = None,
                  colors: str | None = None):  # fmt: skip
    """The same options as ``convert``'s flags (``params.build_options``)."""
    return params.build_options(lods, split, nseg, weights, preset, quantize, instanced,
                                strict_budget, colors)  # fmt: skip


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


@params.with_lod_flags()
def batch_command(
    src: Path = typer.Argument(
        ...,
        help="A folder of models (searched recursively) or a text file listing one path a line.",
    ),
    output: Path = typer.Option(
        ..., "-o", "--output", help="Output folder: mirrors the source tree, holds index.sqlite."
    ),
    lods: str = params.lods(),
    workers: int = params.workers(),
    scheduler: Optional[str] = params.scheduler(),
    render: bool = typer.Option(
        False, "--render", help="Also render poster, contact sheet and turntable per model."
    ),
    flags: params.LodFlags = None,
    timeout: float = params.timeout(),
    memory: str = params.memory(),
    force: bool = typer.Option(False, "--force", help="Convert everything again."),
    retry_failed: bool = typer.Option(
        False, "--retry-failed", help="Convert models that failed before again."
    ),
    rehash: bool = typer.Option(
        False, "--rehash", help="Hash every source, even those whose size and mtime did not change."
    ),
    quiet: bool = params.quiet("failures"),
) -> None:
    """Convert a whole library in parallel, incrementally, with an SQLite index."""
    from ..batch.coordinator import run_batch

    run = partial(run_batch, src, output, render=render, force=force, retry_failed=retry_failed,
                  rehash=rehash)  # fmt: skip
    _execute(run, (lods, *flags), workers, scheduler, timeout, memory, quiet, output, "convert")


@params.with_lod_flags()
def relod_command(
    library: Path = typer.Argument(
        ..., help="An output folder of `gltf-thumbs batch` (holds index.sqlite)."
    ),
    lods: str = params.lods(required=True, new=True),
    workers: int = params.workers(),
    scheduler: Optional[str] = params.scheduler(),
    flags: params.LodFlags = None,
    render: Optional[bool] = typer.Option(
        None, "--render/--no-render", help="Render again (default: as the batch did)."
    ),
    timeout: float = params.timeout(),
    memory: str = params.memory(),
    quiet: bool = params.quiet("failures"),
) -> None:
    """New LODs for a whole converted library from its stored parts descriptors (no sources)."""
    from ..batch.coordinator import run_relod

    run = partial(run_relod, library, render=render)
    _execute(run, (lods, *flags), workers, scheduler, timeout, memory, quiet, library, "relod")


def _execute(run, flags: tuple, workers: int, scheduler: str | None, timeout: float, memory: str,
             quiet: bool, out: Path, verb: str) -> None:  # fmt: skip
    """Check the flags, call ``run(options, **engine arguments)`` with a progress
    reporter, print the summary and exit with the run's code."""
    import os

    params.check_limits(timeout, workers)
    options = build_options(*flags)
    memory_limit = params.parse_memory(memory)
    reporter = _Reporter(quiet, verb)
    try:
        summary = run(options, workers=workers or os.cpu_count() or 1, scheduler=scheduler,
                      time_limit=timeout, memory_limit=memory_limit, on_plan=reporter.plan,
                      on_result=reporter.result)  # fmt: skip
    finally:
        reporter.close()
    _finish(summary, quiet, out, "converted" if verb == "convert" else "regenerated")


def register(app: typer.Typer) -> None:
    """Add the ``batch`` and ``relod`` commands to the gltf-thumbs typer app."""
    app.command("batch")(batch_command)
    app.command("relod")(relod_command)
