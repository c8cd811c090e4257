"""The flags the commands share, declared once, and the checks of their values.

Each function returns the ``typer.Option`` of one flag, its default and help
text taken from gltf_thumbs/options.py, so ``convert``, ``regenerate``,
``batch`` and ``relod`` spell a flag the same way. ``stored=True`` gives the
variant of a command that reads a glb (``regenerate``, ``relod``): no default,
the glb's stored setting applies. ``with_lod_flags`` gives a command the whole
set of LOD flags as one ``LodFlags`` argument. ``build_options`` turns the flag values into
``Options``; the checks raise ``InputError`` naming the flag, so the stages
take option objects and never need to know a flag's name. Imports neither
NumPy nor trimesh, so a batch with nothing to do starts fast.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from typing import NamedTuple, Optional, get_type_hints

import typer

from ..errors import InputError
from ..options import (
    DEFAULT_LODS,
    PRESETS,
    ApproximateOptions,
    BatchOptions,
    GeometryOptions,
    InstancedOptions,
    Options,
    WriteOptions,
    parse_lods,
    with_preset,
)

NSEG_RANGE = (3, 64)
LODS = ",".join(map(str, DEFAULT_LODS))
_STORED = "default: as stored in the glb"
_SIZES = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def size_text(n: int) -> str:
    """4294967296 -> '4G' (the largest unit that divides ``n``; '0' for no limit)."""
    for unit, scale in sorted(_SIZES.items(), key=lambda kv: -kv[1]):
        if n and n % scale == 0:
            return f"{n // scale}{unit}"
    return str(n)


def _weights_text(w: tuple[float, ...]) -> str:
    return "1/3 each" if len(set(w)) == 1 else ",".join(f"{x:g}" for x in w)


# ---- the declarations ----------------------------------------------------------------


def lods(required: bool = False, new: bool = False):
    what = "New budgets" if new else "Budgets: most d-cylinders per LOD"
    return typer.Option(... if required else LODS, "--lods", help=f"{what}, comma separated.")


def split():
    return typer.Option(False, "--split", help="Also write one glb per LOD (OUT.lod7.glb, ...).")


def nseg(stored: bool = False):
    default = _STORED if stored else f"default {GeometryOptions.nseg}; thinner parts get fewer"
    return typer.Option(
        None, "--nseg", help=f"Segments around the widest part's rings ({default})."
    )


def weights(stored: bool = False):
    default = _STORED if stored else f"default {_weights_text(ApproximateOptions.weights)}"
    return typer.Option(
        None, "--weights", help=f"Error weights W1,W2,W3 (surface, location, volume; {default})."
    )


def preset(stored: bool = False):
    return typer.Option(
        None if stored else Options.preset,
        "--preset",
        help=f"One of {', '.join(PRESETS)}; paper is the paper's exact method (first PCA axis, "
        f"end-slice rings, no radius clamp){f'; {_STORED}' if stored else ''}.",
    )


def quantize(stored: bool = False):
    return typer.Option(
        None if stored else GeometryOptions.quantize,
        "--quantize/--no-quantize",
        help="KHR_mesh_quantization: int16 positions, int8 normals (half the vertex bytes)"
        + (f"; {_STORED}." if stored else "."),
    )


def instanced(stored: bool = False):
    return typer.Option(
        None if stored else InstancedOptions.enabled,
        "--instanced/--no-instanced" if stored else "--instanced",
        help="Also write OUT.instanced.glb (and its --split files): each d-cylinder one "
        "EXT_mesh_gpu_instancing instance, for three.js and the gallery"
        + (f"; {_STORED}." if stored else "."),
    )


def strict_budget(stored: bool = False):
    """None unless given: the preset's (paper: strict) or the glb's stored rule applies."""
    return typer.Option(
        None,
        "--strict-budget/--no-strict-budget" if stored else "--strict-budget",
        help="A budget is a hard limit: parts beyond it are left out (default: every significant "
        f"part keeps a d-cylinder, even past the budget){f'; {_STORED}' if stored else ''}.",
    )


class LodFlags(NamedTuple):
    """The flags that shape the LODs, in ``override``'s order (None: not given)."""

    split: bool
    nseg: Optional[int]
    weights: Optional[str]
    preset: Optional[str]
    quantize: Optional[bool]
    instanced: Optional[bool]
    strict_budget: Optional[bool]
    colors: Optional[str] = None


def with_lod_flags(stored: bool = False):
    """Decorator: the command's ``flags: LodFlags`` parameter becomes the LOD flags
    (``--split`` ... ``--strict-budget``), declared here once; the command gets them
    back as one ``LodFlags``."""
    declared = {"split": split(), "nseg": nseg(stored), "weights": weights(stored),
                "preset": preset(stored), "quantize": quantize(stored),
                "instanced": instanced(stored), "strict_budget": strict_budget(stored),
                "colors": colors(stored)}  # fmt: skip
    kind, types = inspect.Parameter.KEYWORD_ONLY, get_type_hints(LodFlags)
    added = [inspect.Parameter(name, kind, default=declared[name], annotation=types[name])
             for name in LodFlags._fields]  # fmt: skip

    def wrap(command):
        sig = inspect.signature(command)
        names = list(sig.parameters)
        at = names.index("flags")
        before = [sig.parameters[n] for n in names[:at]]
        after = [sig.parameters[n] for n in names[at + 1 :]]

        @functools.wraps(command)
        def run(*args, **kwargs):
            flags = LodFlags(*(kwargs.pop(name) for name in LodFlags._fields))
            return command(*args, flags=flags, **kwargs)

        kw = [p.replace(kind=kind) for p in after]
        run.__signature__ = sig.replace(parameters=[*before, *added, *kw])
        run.__annotations__ = {k: v for k, v in command.__annotations__.items() if k != "flags"}
        run.__annotations__.update({p.name: p.annotation for p in added})
        return run

    return wrap


def colors(stored: bool = False):
    return typer.Option(
        None if stored else WriteOptions.colors,
        "--colors",
        help="source: each part in the source's colour (materials, textures, vertex colours) "
        "where it has any, else the palette; parts: the palette"
        + (" (default: source)." if stored else "."),
    )


def workers():
    return typer.Option(
        BatchOptions.workers,
        "--workers",
        "-j",
        help="Local worker processes (0: one per CPU core).",
    )


def scheduler():
    return typer.Option(
        None, "--scheduler", help="Run on a Dask cluster: tcp://HOST:PORT of its scheduler."
    )


def timeout():
    return typer.Option(BatchOptions.time_limit, "--timeout", help="Per-model time limit, seconds.")


def memory():
    return typer.Option(
        size_text(BatchOptions.memory_limit),
        "--memory",
        help="Address-space limit per worker process, like 4G or 512M (0: none).",
    )


def quiet(what: str = "errors"):
    return typer.Option(False, "-q", "--quiet", help=f"Print nothing but {what}.")


# ---- the checks ----------------------------------------------------------------------


def parse_budgets(text: str) -> tuple[int, ...]:
    """``--lods`` as budgets; InputError naming the flag."""
    try:
        return parse_lods(text)
    except InputError as exc:
        raise InputError("--lods", exc.reason) from None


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


def parse_memory(text: str) -> int:
    """``--memory`` in bytes: '4G', '512M', '1.5G', a byte count, or 0 / none / off."""
    t = text.strip().upper().removesuffix("B")
    try:
        if t in ("0", "NONE", "OFF"):
            return 0
        return int(float(t[:-1]) * _SIZES[t[-1]]) if t and t[-1] in _SIZES else int(t)
    except (ValueError, IndexError):
        raise InputError(
            "--memory", f"'{text}' is not a size like 4G or 512M (0: no limit)"
        ) from None


def check_limits(timeout: float, workers: int) -> None:
    if timeout <= 0:
        raise InputError("--timeout", f"must be positive, got {timeout:g}")
    if workers < 0:
        raise InputError("--workers", f"must be 0 (one per core) or more, got {workers}")


def override(
    options: Options, split: bool, nseg: int | None, weights: str | None, preset: str | None,
    quantize: bool | None, instanced: bool | None = None, strict_budget: bool | None = None,
    colors: str | None = None,
) -> Options:  # fmt: skip
    """``options`` with the flags that were given (None: keep)."""
    if colors is not None and colors not in ("source", "parts"):
        raise InputError("--colors", f"must be source or parts, got {colors!r}")
    if nseg is not None and not NSEG_RANGE[0] <= nseg <= NSEG_RANGE[1]:
        raise InputError(
            "--nseg", f"segments around must be {NSEG_RANGE[0]}..{NSEG_RANGE[1]}, got {nseg}"
        )
    check_preset(preset)
    if preset is not None:
        options = with_preset(options, preset)
    approx, geom = options.approximate, options.geometry
    if weights is not None:
        approx = dataclasses.replace(approx, weights=parse_weights(weights))
    if strict_budget is not None:
        approx = dataclasses.replace(approx, strict_budget=strict_budget)
    if nseg is not None:
        geom = dataclasses.replace(geom, nseg=nseg)  # below min_nseg, nseg wins
    if quantize is not None:
        geom = dataclasses.replace(geom, quantize=quantize)
    if instanced is not None:
        options = dataclasses.replace(
            options, instanced=dataclasses.replace(options.instanced, enabled=instanced)
        )
    write = dataclasses.replace(options.write, split=split, colors=colors or options.write.colors)
    return dataclasses.replace(options, approximate=approx, geometry=geom, write=write)


def build_options(lods: str, split: bool, nseg: int | None, weights: str | None,
                  preset: str | None = None, quantize: bool | None = None,
                  instanced: bool | None = None, strict_budget: bool | None = None,
                  colors: str | None = None) -> Options:  # fmt: skip
    """``Options`` of ``convert``'s (and ``batch``'s) flags."""
    options = Options(lods=parse_budgets(lods))
    return override(options, split, nseg, weights, preset or Options.preset, quantize, instanced,
                    strict_budget, colors)  # fmt: skip
