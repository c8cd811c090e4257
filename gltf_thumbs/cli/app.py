"""The command line: a thin typer layer over the pipeline and the stages.

Each command maps its flags onto options (gltf_thumbs/options.py) and calls
one function. Errors in the input (``InputError``) print as one line,
``error: FILE: REASON``, and exit with code 2; nothing is left half-written
because every file is written to a temporary name and renamed.
Other command groups register themselves from their own modules
(``cli/render.py`` and so on: ``register(app)``), so this file stays small.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List

import typer

from .. import __version__
from ..errors import InputError
from ..options import Options
from . import params
from .params import build_options  # noqa: F401 (cli.app.build_options, as cli.batch has it)

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Feature-preserving 3D thumbnails: glb LODs of d-cylinders, headless renders.",
    context_settings={"help_option_names": ["-h", "--help"]},
)


def fail(exc: InputError) -> None:
    typer.echo(f"error: {exc.path}: {exc.reason}", err=True)
    raise typer.Exit(exc.exit_code)


@app.command()
@params.with_lod_flags()
def convert(
    inputs: List[Path] = typer.Argument(
        ..., help="Source models (OBJ, OFF, PLY, STL, GLB/glTF, 3MF, DAE)."
    ),
    output: Path = typer.Option(
        ..., "-o", "--output", help="Output .glb (one input) or folder (several)."
    ),
    lods: str = params.lods(),
    flags: params.LodFlags = None,
    quiet: bool = params.quiet(),
) -> None:
    """Convert source models into glb thumbnails with several LODs."""
    from ..pipeline import convert as run

    try:
        options = params.build_options(lods, *flags)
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
            for note in result.mesh.notes:
                typer.echo(f"  note: {note}")
            for t in result.geometry.thumbnails:
                if t.parts_dropped:
                    total = len(t.parts_kept) + len(t.parts_dropped)
                    why = "budget < parts" if t.budget < total else "hidden by the others"
                    typer.echo(
                        f"  note: lod{t.budget} shows {len(t.parts_kept)} of {total} parts ({why}); "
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
    from ..gltf.glb import write_atomic
    from ..options import LoadOptions
    from ..stages.decompose.core import decompose as run
    from ..stages.load import load_mesh

    try:  # neither simplified nor thickened: one label per face of the source, in order
        mesh = load_mesh(input, LoadOptions(simplify_above=0, flat_thickness=0.0))
        labels = run(mesh).face_labels
    except InputError as exc:
        fail(exc)
    write_atomic(output, ("\n".join(map(str, labels.tolist())) + "\n").encode())
    typer.echo(f"{input} -> {output} ({len(labels)} faces, {int(labels.max()) + 1} parts)")


@app.command()
@params.with_lod_flags(stored=True)
def regenerate(
    input: Path = typer.Argument(..., help="A glb written by gltf-thumbs."),
    output: Path = typer.Option(..., "-o", "--output", help="Output .glb."),
    lods: str = params.lods(new=True),
    flags: params.LodFlags = None,
) -> None:
    """New LODs from the parts descriptor stored in a glb, without the source model.

    Settings not given (segments, weights, preset, quantization) are the ones
    the glb was made with, so the same budget reproduces the same LOD.
    """
    from ..pipeline import regenerate as run

    try:
        budgets = params.parse_budgets(lods)
        params.override(Options(), *flags)  # check the flags first
        result = run(input, output, lods=budgets, overrides=lambda o: params.override(o, *flags))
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
    if info.get("instanced"):
        typer.echo(
            "  instanced (EXT_mesh_gpu_instancing): one instance of a unit frustum per d-cylinder"
        )
    for note in info["source"].get("notes", []):
        typer.echo(f"  note: {note}")
    for lod in info["lods"]:
        n_dropped = len(lod["parts_dropped"])
        dropped = f", dropped {n_dropped} part{'s' * (n_dropped != 1)}" if n_dropped else ""
        over = lod["budget"] is not None and (lod["cylinders"] or 0) > lod["budget"]
        budget = f" (budget {lod['budget']}: one per significant part)" if over else ""
        typer.echo(
            f"  {lod['name']}: {lod['cylinders']} d-cylinders{budget}, {len(lod['parts_kept'])} parts{dropped}, "
            + (f"{lod['instances']} instances, " if lod.get("instances") else "")
            + f"{lod['vertices']} vertices, {lod['triangles']} triangles, {lod['geometry_bytes']} geometry bytes, "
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
