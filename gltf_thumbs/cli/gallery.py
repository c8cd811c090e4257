"""The ``gltf-thumbs gallery`` command; cli/app.py calls ``register(app)``.

Thin: flags map onto ``GalleryOptions``; bad input raises ``InputError``
(the app prints ``error: FILE: REASON``, exit 2, and writes nothing).
"""

from __future__ import annotations

from pathlib import Path

import typer

from ..options import GalleryOptions
from . import params

_G = GalleryOptions()


def gallery_command(
    folder: Path = typer.Argument(
        ..., help="a `batch` output folder (index.sqlite) or any folder of gltf-thumbs glbs"
    ),
    output: Path = typer.Option(
        None, "-o", "--output", help="the page to write; default FOLDER/index.html"
    ),
    title: str | None = typer.Option(None, "--title", help="page title; default the folder's name"),
    no_render: bool = typer.Option(False, "--no-render", help="do not render missing posters"),
    cell: int = typer.Option(
        _G.cell, "--cell", min=80, max=1024, help="smallest thumbnail width, CSS pixels"
    ),
    compact: bool = typer.Option(
        False,
        "--compact",
        help="one-line captions, details on hover: with --cell 115, 100 thumbnails fit a 1920x1080 window",
    ),
    sprite: int = typer.Option(
        _G.sprite_size,
        "--strip",
        min=0,
        max=512,
        help="side of a frame of the 2D turntable strip, pixels (0: no strips)",
    ),
    quiet: bool = params.quiet(),
) -> None:
    """Write a static HTML gallery of turnable 3D thumbnails (works from file://)."""
    from ..gallery.page import build_gallery

    out = output if output is not None else folder / "index.html"
    opts = GalleryOptions(title=title, render_missing=not no_render, cell=cell, compact=compact,
                         sprite_size=sprite)  # fmt: skip
    result = build_gallery(folder, out, opts, log=None if quiet else typer.echo)
    if not quiet:
        for path, reason in result.skipped:
            typer.echo(f"skipped {path}: {reason}", err=True)
        typer.echo(
            f"{out}: {result.models} models from {result.source}"
            f" ({result.posters_rendered} posters rendered, {len(result.skipped)} skipped)"
        )


def register(app: typer.Typer) -> None:
    """Add the ``gallery`` command to the gltf-thumbs typer app."""
    app.command("gallery")(gallery_command)
