"""The ``gltf-thumbs render`` command; cli/app.py calls ``register(app)``.

Thin: each flag maps onto a ``RenderOptions`` field or a ``write_fallbacks``
argument. Bad input raises ``InputError`` (the app prints one line, exit 2);
a missing OpenGL backend prints one line and exits 3.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from ..errors import InputError
from ..options import RenderOptions

_R = RenderOptions()


def render_command(
    path: Path = typer.Argument(
        ..., help="a glb written by `convert`, or a source model (OBJ, OFF, PLY, ...)"
    ),
    out: Path = typer.Option(..., "-o", "--out", help="output folder"),
    lod: str = typer.Option(
        None,
        "--lod",
        help="LOD budget (e.g. 20) for frames, poster and animation; default: every LOD, poster of the finest",
    ),
    frames: int = typer.Option(
        _R.frames, "--frames", min=1, max=360, help="views around the vertical (+Y) axis"
    ),
    size: int = typer.Option(
        _R.size, "--size", min=16, max=2048, help="image width and height, pixels"
    ),
    elevation: float = typer.Option(
        _R.elevation, "--elevation", min=-89.0, max=89.0, help="camera elevation, degrees"
    ),
    azimuth: float = typer.Option(
        _R.azimuth, "--azimuth", help="azimuth of frame 0, degrees (0 = from +Z)"
    ),
    up: str = typer.Option(
        _R.up, "--up", help="the model's vertical axis: +y (glTF) | +z | -z | +x | -x | -y"
    ),
    background: str = typer.Option(_R.background, "--background", help="white | transparent"),
    compare: Path = typer.Option(
        None, "--compare", help="a source model to render beside the thumbnail with the same camera"
    ),
    animation: str = typer.Option("webp", "--animation", help="webp | gif"),
    backend: str = typer.Option(_R.backend, "--backend", help="auto | osmesa | egl"),
) -> None:
    """Render turntable PNGs, a poster, a contact sheet and an animation (headless)."""
    from ..renderer import backend as render_backend
    from ..renderer.fallbacks import write_fallbacks

    try:
        _check_choices(background, animation, backend, up)
        opts = replace(_R, frames=frames, size=size, elevation=elevation,
                       azimuth=azimuth, background=background, backend=backend, up=up)  # fmt: skip
        which = int(lod) if lod is not None and lod.isdigit() else lod
        result = write_fallbacks(
            path, out, lod=which, opts=opts, compare=compare, animation=animation
        )
    except render_backend.BackendError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(exc.exit_code) from None
    except InputError as exc:
        _fail(exc)
    except OSError as exc:
        _fail(InputError(out, f"cannot write: {exc.strerror or exc}"))
    n = sum(len(v) for v in result.frames.values())
    typer.echo(f"wrote {n} frames ({', '.join(result.frames)}) to {out}")
    typer.echo(f"poster {result.poster} (frame {result.poster_frame}), contact sheet {result.contact}, "
               f"animation {result.animation}" + (f", comparison {result.compare}" if result.compare else ""))  # fmt: skip


def _check_choices(background: str, animation: str, backend: str, up: str) -> None:
    from ..renderer import backend as render_backend
    from ..renderer.draw import BACKGROUNDS, UP_AXES
    from ..renderer.fallbacks import ANIMATIONS

    for flag, value, choices in (("--background", background, BACKGROUNDS),
                                 ("--animation", animation, ANIMATIONS),
                                 ("--backend", backend, render_backend.BACKENDS),
                                 ("--up", up, tuple(UP_AXES))):  # fmt: skip
        if value not in choices:
            raise InputError(flag, f"{value!r}: use one of {', '.join(choices)}")


def _fail(exc: InputError) -> None:
    """One line on stderr, exit 2 (the same as cli.app.fail)."""
    typer.echo(f"error: {exc.path}: {exc.reason}", err=True)
    raise typer.Exit(exc.exit_code) from None


def register(app: typer.Typer) -> None:
    """Add the ``render`` command to the gltf-thumbs typer app."""
    app.command("render")(render_command)
