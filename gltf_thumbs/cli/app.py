"""The command line: a thin typer layer over the pipeline and the stages.

Each command maps its flags onto options (gltf_thumbs/options.py) and calls
one function. Errors in the input (``InputError``) print as one line,
``error: FILE: REASON``, and exit with code 2; nothing is left half-written
because every file is written to a temporary name and renamed.
Other command groups register themselves from their own modules
(``cli/render.py`` and so on: ``register(app)``), so this file stays small.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from .. import __version__
from ..errors import InputError
from ..options import PRESETS, GeometryOptions, Options, WriteOptions, parse_lods, with_preset

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Feature-preserving 3D thumbnails: glb LODs of d-cylinders, headless renders.",
    context_settings={"help_option_names": ["-h", "--help"]},
)


def fail(exc: InputError) -> None:
    typer.echo(f"error: {exc.path}: {exc.reason}", err=True)
    raise typer.Exit(exc.exit_code)


def parse_weights(text: str) -> tuple[float, float, float]:
    parts = [p.strip() for p in text.split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError("--weights", f"'{text}' is not three numbers W1,W2,W3") from None
    if len(values) != 3 or any(v < 0 or v != v for v in values) or sum(values) <= 0:
        raise InputError("--weights", f"'{text}' must be three non-negative numbers, not all 0")
    return values  # type: ignore[return-value]


def check_preset(preset: str | None) -> None:
    if preset is not None and preset not in PRESETS:
        raise InputError("--preset", f"unknown preset '{preset}'; choose from {', '.join(PRESETS)}")


def override(
    options: Options, split: bool, nseg: int | None, weights: str | None, preset: str | None,
    quantize: bool | None,
) -> Options:  # fmt: skip
    """``options`` with the flags that were given (None: keep)."""
    if nseg is not None and not 3 <= nseg <= 64:
        raise InputError("--nseg", f"segments around must be 3..64, got {nseg}")
    check_preset(preset)
    if preset is not None:
        options = with_preset(options, preset)
    approx, geom = options.approximate, options.geometry
    if weights is not None:
        approx = dataclasses.replace(approx, weights=parse_weights(weights))
    if nseg is not None:
        geom = dataclasses.replace(geom, nseg=nseg)  # below min_nseg, nseg wins
    if quantize is not None:
        geom = dataclasses.replace(geom, quantize=quantize)
    return dataclasses.replace(
        options, approximate=approx, geometry=geom, write=WriteOptions(split=split)
    )


def build_options(lods: str, split: bool, nseg: int | None, weights: str | None,
                  preset: str | None = None, quantize: bool | None = None) -> Options:  # fmt: skip
    options = Options(lods=parse_lods(lods))
    return override(options, split, nseg, weights, preset or "default", quantize)


@app.command()
def convert(
    inputs: List[Path] = typer.Argument(
        ..., help="Source models (OBJ, OFF, PLY, STL, GLB/glTF, 3MF, DAE)."
    ),
    output: Path = typer.Option(
        ..., "-o", "--output", help="Output .glb (one input) or folder (several)."
    ),
    lods: str = typer.Option(
        "7,20,50", "--lods", help="Budgets: most d-cylinders per LOD, comma separated."
    ),
    split: bool = typer.Option(
        False, "--split", help="Also write one glb per LOD (OUT.lod7.glb, ...)."
    ),
    nseg: Optional[int] = typer.Option(
        None,
        "--nseg",
        help=f"Segments around the widest part's rings (default {GeometryOptions.nseg}; thinner parts get fewer).",
    ),
    weights: Optional[str] = typer.Option(
        None,
        "--weights",
        help="Error weights W1,W2,W3 (surface, location, volume); default 1/3 each.",
    ),
    preset: str = typer.Option(
        "default",
        "--preset",
        help="default, or paper: the paper's exact method (first PCA axis, end-slice rings, no radius clamp).",
    ),
    quantize: bool = typer.Option(
        GeometryOptions.quantize,
        "--quantize/--no-quantize",
        help="KHR_mesh_quantization: int16 positions, int8 normals (half the vertex bytes).",
    ),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Print nothing but errors."),
) -> None:
    """Convert source models into glb thumbnails with several LODs."""
    from ..pipeline import convert as run

    try:
        options = build_options(lods, split, nseg, weights, preset, quantize)
        if len(inputs) > 1 or output.is_dir() or str(output).endswith(("/", "\\")):
            outs = [output / (Path(i).stem + ".glb") for i in inputs]
        else:
            if output.suffix.lower() != ".glb":
                raise InputError(
                    output, "output must end in .glb (or be a folder for several inputs)"
                )
            outs = [output]
    except InputError as exc:
        fail(exc)
    failed = 0
    for i, (src, out) in enumerate(zip(inputs, outs), 1):
        try:
            result = run(src, out, lods=options.lods, options=options)
        except InputError as exc:
            failed += 1
            typer.echo(f"error: {exc.path}: {exc.reason}", err=True)
            continue
        if not quiet:
            counts = ", ".join(
                f"lod{t.budget}: {len(t.cylinders)}" for t in result.geometry.thumbnails
            )
            prefix = f"[{i}/{len(inputs)}] " if len(inputs) > 1 else ""
            typer.echo(
                f"{prefix}{src} -> {out} ({result.size / 1024:.1f} KB, "
                f"{result.descriptor.parts.__len__()} parts; d-cylinders {counts}; "
                f"{result.timings['total']:.2f} s)"
            )
            for t in result.geometry.thumbnails:
                if t.parts_dropped:
                    typer.echo(
                        f"  note: lod{t.budget} shows {len(t.parts_kept)} of "
                        f"{len(t.parts_kept) + len(t.parts_dropped)} parts (budget < parts); "
                        f"left out: {', '.join(f'part{p:02d}' for p in t.parts_dropped)}"
                    )
    if failed:
        if len(inputs) > 1:
            typer.echo(f"{failed} of {len(inputs)} inputs failed", err=True)
        raise typer.Exit(2)


@app.command()
def decompose(
    input: Path = typer.Argument(..., help="Source model."),
    output: Path = typer.Option(
        ..., "-o", "--output", help="Labels file: one part number per face, a line each."
    ),
) -> None:
    """Write the decomposition: one part number per input face (the PSB .seg format)."""
    from ..stages.decompose.core import decompose as run
    from ..gltf.glb import write_atomic
    from ..stages.load import load_mesh

    try:
        mesh = load_mesh(input)
        labels = run(mesh).face_labels
    except InputError as exc:
        fail(exc)
    write_atomic(output, ("\n".join(map(str, labels.tolist())) + "\n").encode())
    typer.echo(f"{input} -> {output} ({len(labels)} faces, {int(labels.max()) + 1} parts)")


@app.command()
def regenerate(
    input: Path = typer.Argument(..., help="A glb written by gltf-thumbs."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .glb."),
    lods: str = typer.Option("7,20,50", "--lods", help="New budgets, comma separated."),
    split: bool = typer.Option(False, "--split", help="Also write one glb per LOD."),
    nseg: Optional[int] = typer.Option(
        None,
        "--nseg",
        help="Segments around the widest part's rings (default: as stored in the glb).",
    ),
    weights: Optional[str] = typer.Option(
        None, "--weights", help="Error weights W1,W2,W3 (default: as stored)."
    ),
    preset: Optional[str] = typer.Option(
        None, "--preset", help="default or paper (default: as stored)."
    ),
    quantize: Optional[bool] = typer.Option(
        None, "--quantize/--no-quantize", help="Quantized vertices (default: as stored)."
    ),
) -> None:
    """New LODs from the parts descriptor stored in a glb, without the source model.

    Settings not given (segments, weights, preset, quantization) are the ones
    the glb was made with, so the same budget reproduces the same LOD.
    """
    from ..pipeline import regenerate as run

    try:
        budgets = parse_lods(lods)
        override(Options(), split, nseg, weights, preset, quantize)  # check the flags first
        result = run(input, output, lods=budgets,
                     overrides=lambda o: override(o, split, nseg, weights, preset, quantize))  # fmt: skip
    except InputError as exc:
        fail(exc)
    counts = ", ".join(f"lod{t.budget}: {len(t.cylinders)}" for t in result.geometry.thumbnails)
    typer.echo(f"{input} -> {output} ({result.size / 1024:.1f} KB; d-cylinders {counts})")


@app.command()
def inspect(
    input: Path = typer.Argument(..., help="A glb written by gltf-thumbs."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """LODs, parts, d-cylinders per LOD, sizes and the descriptor version of a glb."""
    from ..gltf.summary import summary

    try:
        info = summary(input)
    except InputError as exc:
        fail(exc)
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    typer.echo(
        f"{input}: {info['bytes']} bytes, descriptor {info['version']}, source {info['source'].get('name', '?')}"
    )
    if info["parts"]:
        typer.echo(
            f"  parts: {info['parts']}, slices: {info['slices']}, default scene: {info['default_scene']}"
        )
    else:
        typer.echo(
            f"  no parts descriptor (a --split file: geometry and its LOD's descriptor only); default scene: {info['default_scene']}"
        )
    for lod in info["lods"]:
        n_dropped = len(lod["parts_dropped"])
        dropped = f", dropped {n_dropped} part{'s' * (n_dropped != 1)}" if n_dropped else ""
        typer.echo(
            f"  {lod['name']}: {lod['cylinders']} d-cylinders, {len(lod['parts_kept'])} parts{dropped}, "
            f"{lod['vertices']} vertices, {lod['triangles']} triangles, {lod['geometry_bytes']} geometry bytes, "
            f"error {lod['error']:.4g}"
        )


def version_callback(value: bool) -> None:
    if value:
        typer.echo(f"gltf-thumbs {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=version_callback, is_eager=True, help="Print the version."
    ),
) -> None:
    pass


# command groups that live in their own modules; each has register(app)
from . import batch, gallery, render  # noqa: E402

for _mod in (render, batch, gallery):
    _mod.register(app)


def main() -> None:
    try:
        app()
    except InputError as exc:  # a command that let one through
        typer.echo(f"error: {exc.path}: {exc.reason}", err=True)
        sys.exit(exc.exit_code)


if __name__ == "__main__":
    main()
