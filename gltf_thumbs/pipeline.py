"""The pipeline driver: load, decompose, describe, approximate, build, write.

``convert`` reads like the paper's offline process; it only calls stages, in
order, and times each one. ``regenerate`` is the online re-LOD: it starts
from the parts descriptor stored in a glb, with no source model.
"""

from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import InputError
from .gltf import codec
from .gltf.glb import glb_bytes, read_glb, write_atomic
from .gltf.instanced import instanced_files
from .options import DEFAULT_LODS, EXTRAS_KEY, Options, apply_settings, parse_lods, settings_of  # noqa: F401 (parse_lods: API)
from .stages.approximate import approximate
from .stages.colors import part_colors
from .stages.decompose.core import decompose
from .stages.describe import describe
from .stages.geometry import build_geometry
from .stages.load import load_mesh
from .types import Decomposition, Geometry, Mesh, PartsDescriptor


@dataclass
class Result:
    """What one conversion made, and how long each stage took (seconds)."""

    source: str
    output: str | None
    mesh: Mesh
    decomposition: Decomposition | None
    descriptor: PartsDescriptor
    geometry: Geometry
    glb: bytes
    timings: dict[str, float] = field(default_factory=dict)
    split_outputs: dict[int, str] = field(default_factory=dict)

    @property
    def size(self) -> int:
        return len(self.glb)


def convert(
    path: str | os.PathLike,
    out: str | os.PathLike | None = None,
    lods=DEFAULT_LODS,
    options: Options | None = None,
) -> Result:
    """Convert one source model into a glb of d-cylinder LODs.

    Writes ``out`` (and, with ``options.write.split``, ``out.lod<N>.glb``)
    when given; always returns the glb bytes in ``Result.glb``.
    """
    options = options or Options()
    budgets = parse_lods(lods)
    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[stage] = now - clock
        clock = now

    mesh = load_mesh(path, options.load)
    lap("load")
    decomposition = decompose(mesh, options.decompose)
    lap("decompose")
    descriptor = describe(mesh, decomposition, options.describe)
    descriptor = _with_colors(descriptor, part_colors(mesh, decomposition), options)
    # Approximate from the descriptor as the glb stores it (quantized), so that
    # `regenerate` from the file alone reproduces these LODs exactly.
    descriptor = codec.roundtrip(descriptor)
    lap("describe")
    thumbnails = [approximate(descriptor, b, options.approximate) for b in budgets]
    lap("approximate")
    geometry = build_geometry(descriptor, thumbnails, options.geometry)
    lap("geometry")
    source = source_info(path, mesh)
    data = glb_bytes(descriptor, geometry, source, quantize=options.geometry.quantize,
                     settings=settings_of(options), colors=descriptor.colors)  # fmt: skip
    split = _write_outputs(out, data, geometry, source, options, descriptor)
    lap("write")
    timings["total"] = sum(timings.values())
    return Result(
        str(path),
        str(out) if out else None,
        mesh,
        decomposition,
        descriptor,
        geometry,
        data,
        timings,
        split,
    )


def regenerate(
    path: str | os.PathLike,
    out: str | os.PathLike | None = None,
    lods=DEFAULT_LODS,
    options: Options | None = None,
    overrides=None,
) -> Result:
    """New LODs from the parts descriptor stored in a glb, without the source.

    ``options`` None: the approximation and geometry settings stored in the
    glb by ``convert`` (so the same budget gives the same LOD, byte for byte).
    ``overrides``: options changed on top of the stored ones, e.g.
    ``lambda o: dataclasses.replace(o, ...)`` from the CLI flags.
    """
    budgets = parse_lods(lods)
    t0 = time.perf_counter()
    contents = read_glb(path)
    descriptor = contents.descriptor
    if options is None:
        stored = (contents.gltf.get("extras") or {}).get(EXTRAS_KEY, {}).get("settings")
        options = apply_settings(Options(), stored)
    if overrides is not None:
        options = overrides(options)
    thumbnails = [approximate(descriptor, b, options.approximate) for b in budgets]
    geometry = build_geometry(descriptor, thumbnails, options.geometry)
    descriptor = _with_colors(descriptor, descriptor.colors, options)
    data = glb_bytes(descriptor, geometry, contents.source, quantize=options.geometry.quantize,
                     settings=settings_of(options), colors=descriptor.colors)  # fmt: skip
    split = _write_outputs(out, data, geometry, contents.source, options, descriptor)
    mesh = Mesh(descriptor.bounds, _empty_faces(), str(path))
    return Result(
        str(path),
        str(out) if out else None,
        mesh,
        None,
        descriptor,
        geometry,
        data,
        {"total": time.perf_counter() - t0},
        split,
    )


def split_path(out: str | os.PathLike, budget: int) -> Path:
    """``out.glb`` -> ``out.lod<budget>.glb``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.lod{budget}{out.suffix or '.glb'}")


def source_info(path: str | os.PathLike, mesh: Mesh) -> dict:
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    info = {
        "name": Path(path).name,
        "sha256": digest,
        "faces": int(len(mesh.faces)),
        "vertices": int(len(mesh.vertices)),
    }
    if mesh.notes:  # what loading changed (a flat model thickened, a huge one simplified)
        info["notes"] = list(mesh.notes)
    return info


def _with_colors(descriptor: PartsDescriptor, colors, options: Options) -> PartsDescriptor:
    """The descriptor with the part colours the outputs show: the source's
    (``--colors source``, where it has any), or none (the palette)."""
    if options.write.colors not in ("source", "parts"):
        raise InputError("--colors", f"is {options.write.colors!r}; choose source or parts")
    return replace(descriptor, colors=colors if options.write.colors == "source" else None)


def _write_outputs(out, data, geometry, source, options: Options, descriptor) -> dict[int, str]:
    if out is None:
        return {}
    # build every file first, then write: a failure leaves nothing behind
    split = options.write.split
    files = {Path(out): data}
    if split:
        for t in geometry.thumbnails:
            files[split_path(out, t.budget)] = glb_bytes(
                None,
                geometry,
                source,
                [t.budget],
                quantize=options.geometry.quantize,
                colors=descriptor.colors,
            )
    if options.instanced.enabled:  # OUT.instanced.glb (and its --split files)
        files.update(instanced_files(out, descriptor, geometry.thumbnails, source, options,
                                     settings_of(options), split_path))  # fmt: skip
    written = []
    try:
        for p, d in files.items():
            write_atomic(p, d)
            written.append(p)
    except BaseException:
        for p in written:
            p.unlink(missing_ok=True)
        raise
    return {t.budget: str(split_path(out, t.budget)) for t in geometry.thumbnails} if split else {}


def _empty_faces():
    import numpy as np

    return np.zeros((0, 3), dtype=np.int64)
