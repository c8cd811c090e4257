"""The descriptors' storage encoding in glTF extras (schema version 2.0.0).

Public: ``encode_parts``, ``decode_parts``, ``encode_thumbnail``,
``decode_thumbnail``, ``roundtrip`` and ``Blob`` (the binary builder).
The fields are documented in docs/descriptor.md and checked by
gltf_thumbs/gltf/schema/gltf_thumbs-2.0.0.schema.json.

Small values (source, bounds, seed, settings) are JSON; the tables that grow
with the model are binary in bufferViews. The parts descriptor is one
deflate-compressed table block: per part a float32 frame row (rotation,
translation, extent, dequantization range, area) and its counts, then every
slice as four uint8 values quantized per part and column between the frame's
min and max (delta coded along the part), then a bit per slice for the
interpolated ones. A LOD's d-cylinders are one uint16 + float32 table. The
pipeline approximates from the *decoded* descriptor (``roundtrip``), so
``regenerate`` sees exactly the numbers ``convert`` used and reproduces its
LODs byte for byte. Measurements and the 1.x layout: docs/decisions/gltf.md.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..options import DESCRIPTOR_VERSION, EXTRAS_KEY
from ..types import DCylinder, Part, PartsDescriptor, Thumbnail
from .container import BufferBuilder as Blob

SLICE_COLUMNS = ["cy", "cz", "rw", "rh"]
FRAME_COLUMNS = (
    [f"r{i}{j}" for i in range(3) for j in range(3)]  # rotation, row-major
    + ["tx", "ty", "tz", "x0", "dx"]
    + [f"min_{c}" for c in SLICE_COLUMNS]
    + [f"max_{c}" for c in SLICE_COLUMNS]
    + ["area"]
)
COUNT_COLUMNS = ["slices", "samples"]
CYLINDER_COLUMNS = ["part", "first", "last"]


def _short(values) -> np.ndarray:
    """Round to 7 significant digits: short JSON, and exact through a JSON round trip."""
    arr = np.asarray(values, dtype=np.float64)
    return np.vectorize(lambda v: float(f"{v:.7g}"), otypes=[np.float64])(arr) if arr.size else arr


SLICE_STEPS = 255  # uint8 slices: value = min + q / 255 * (max - min)


def encode_parts(
    descriptor: PartsDescriptor, blob: Blob, source: dict, settings: dict | None = None
) -> dict:
    """The parts descriptor as a JSON object; its tables go into ``blob`` (one bufferView)."""
    frames, counts, slices, filled = [], [], [], []
    for part in descriptor.parts:
        values = np.concatenate([part.centers, part.radii], axis=1)  # (k, 4)
        lo = values.min(axis=0).astype(np.float32).astype(np.float64)
        hi = values.max(axis=0).astype(np.float32).astype(np.float64)
        span = np.where(hi > lo, hi - lo, 1.0)
        q = np.clip(np.round((values - lo) / span * SLICE_STEPS), 0, SLICE_STEPS).astype(np.uint8)
        slices.append(np.diff(q, axis=0, prepend=np.zeros((1, 4), np.uint8)))  # mod 256
        frames.append(
            np.concatenate(
                [part.rotation.ravel(), part.translation, [part.x0, part.dx], lo, hi, [part.area]]
            )
        )
        counts.append((part.n_slices, part.n_samples))
        filled.append(np.asarray(part.filled, bool))
    counts = np.asarray(counts, np.int64)
    raw = b"".join([
        np.asarray(frames, "<f4").tobytes(),
        counts[:, 1].astype("<u4").tobytes(),
        counts[:, 0].astype("<u2").tobytes(),
        np.concatenate(slices).tobytes(),
        np.packbits(np.concatenate(filled), bitorder="little").tobytes(),
    ])  # fmt: skip
    view = blob.add(np.frombuffer(zlib.compress(raw, 9), np.uint8))
    extra = {"settings": settings} if settings else {}
    if any(part.exponents is not None for part in descriptor.parts):
        rows = zlib.compress(_exponent_rows(descriptor).tobytes(), 9)
        extra["exponents"] = {"bufferView": blob.add(np.frombuffer(rows, np.uint8)),
                              "encoding": "deflate", "scale": EXPONENT_SCALE}  # fmt: skip
    return {
        **extra,
        "version": DESCRIPTOR_VERSION,
        "kind": "parts",
        "source": source,
        "bounds": _short(descriptor.bounds).tolist(),
        "seed": int(descriptor.seed),
        "count": len(descriptor.parts),
        "tables": {"bufferView": view, "encoding": "deflate", "slices": int(counts[:, 0].sum())},
        **_colors_json(descriptor.colors),
    }


# superellipse exponents (stages/man_made.py), one uint8 n / EXPONENT_SCALE per slice
# row (man_made.EXPONENTS are multiples of 0.25); absent: every slice is an ellipse
EXPONENT_SCALE = 0.25


def _exponent_rows(descriptor: PartsDescriptor) -> np.ndarray:
    rows = [
        np.full(p.n_slices, 2.0) if p.exponents is None else p.exponents for p in descriptor.parts
    ]
    return np.clip(np.round(np.concatenate(rows) / EXPONENT_SCALE), 1, 255).astype(np.uint8)


def _exponents_of(obj: dict, view_bytes, rows: int) -> np.ndarray | None:
    """(rows,) float64 exponents of the stored slices, or None (all ellipses)."""
    if "exponents" not in obj:
        return None
    try:
        raw = zlib.decompress(view_bytes(obj["exponents"]["bufferView"]))
    except zlib.error as exc:
        raise ValueError(f"the exponents do not inflate: {exc}") from None
    if len(raw) != rows:
        raise ValueError(f"the exponents hold {len(raw)} slices, the slices table {rows}")
    return np.frombuffer(raw, np.uint8).astype(np.float64) * float(obj["exponents"]["scale"])


def _part_exponents(rows: np.ndarray | None, first: int, n: int) -> np.ndarray | None:
    e = None if rows is None else rows[first : first + n].copy()
    return None if e is None or (e == 2.0).all() else e


def _colors_json(colors) -> dict:
    """``{"colors": [[r, g, b], ...]}``: linear RGB per part, from the source; {} when none."""
    if colors is None:
        return {}
    return {"colors": _short(np.round(np.asarray(colors, np.float64), 4)).tolist()}


def decode_parts(obj: dict, view_bytes) -> PartsDescriptor:
    """Inverse of ``encode_parts``; ``view_bytes(index) -> bytes`` reads a bufferView."""
    n, rows = int(obj["count"]), int(obj["tables"]["slices"])
    try:
        raw = zlib.decompress(view_bytes(obj["tables"]["bufferView"]))
    except zlib.error as exc:
        raise ValueError(f"the parts tables do not inflate: {exc}") from None
    sizes = [n * len(FRAME_COLUMNS) * 4, n * 4, n * 2, rows * 4, (rows + 7) // 8]
    if len(raw) != sum(sizes):
        raise ValueError(f"the parts tables hold {len(raw)} bytes, not {sum(sizes)}")
    ends = np.cumsum(sizes)
    frames = np.frombuffer(raw[: ends[0]], "<f4").reshape(n, -1).astype(np.float64)
    samples = np.frombuffer(raw[ends[0] : ends[1]], "<u4")
    n_slices = np.frombuffer(raw[ends[1] : ends[2]], "<u2").astype(np.int64)
    deltas = np.frombuffer(raw[ends[2] : ends[3]], np.uint8).reshape(rows, 4)
    bits = np.frombuffer(raw[ends[3] :], np.uint8)
    filled = np.unpackbits(bits, count=rows, bitorder="little").astype(bool)
    if n_slices.sum() != rows:
        raise ValueError(f"parts hold {n_slices.sum()} slices, the slices table {rows}")
    exponents = _exponents_of(obj, view_bytes, rows)
    parts, first = [], 0
    for f, k, m in zip(frames, n_slices, samples):
        lo, hi = f[14:18], f[18:22]
        q = np.cumsum(deltas[first : first + k], axis=0, dtype=np.uint8).astype(np.float64)
        values = lo + q / SLICE_STEPS * np.where(hi > lo, hi - lo, 0.0)
        parts.append(
            Part(
                rotation=f[:9].reshape(3, 3).copy(),
                translation=f[9:12].copy(),
                x0=float(f[12]),
                dx=float(f[13]),
                centers=values[:, :2].copy(),
                radii=values[:, 2:].copy(),
                filled=filled[first : first + k].copy(),
                area=float(f[22]),
                n_samples=int(m),
                exponents=_part_exponents(exponents, first, int(k)),
            )
        )
        first += int(k)
    colors = None
    if "colors" in obj:
        colors = np.asarray(obj["colors"], dtype=np.float32)
        if colors.shape != (n, 3) or not np.isfinite(colors).all():
            raise ValueError(f"colors is not {n} RGB triples")
    return PartsDescriptor(
        parts=tuple(parts),
        bounds=np.asarray(obj["bounds"], dtype=np.float64),
        seed=int(obj["seed"]),
        colors=colors,
    )


def encode_thumbnail(thumb: Thumbnail, blob: Blob) -> dict:
    """A LOD's thumbnail descriptor as a JSON object; its d-cylinders go into ``blob``.

    The table: uint16 (part, first, last) per d-cylinder, then a float32 error each.
    """
    table = np.array([[c.part, c.first, c.last] for c in thumb.cylinders], "<u2").reshape(-1, 3)
    errors = np.array([c.error for c in thumb.cylinders], "<f4")
    view = blob.add(np.frombuffer(table.tobytes() + errors.tobytes(), np.uint8))
    return {
        "version": DESCRIPTOR_VERSION,
        "kind": "thumbnail",
        "budget": thumb.budget,
        "count": len(thumb.cylinders),
        "error": float(_short(thumb.error)),
        "partsKept": list(thumb.parts_kept),
        "partsDropped": list(thumb.parts_dropped),
        "cylinders": {"bufferView": view},
    }


def decode_thumbnail(obj: dict, view_bytes) -> Thumbnail:
    n = int(obj["count"])
    raw = view_bytes(obj["cylinders"]["bufferView"])
    if len(raw) != 10 * n:
        raise ValueError(f"the d-cylinder table holds {len(raw)} bytes, not {10 * n}")
    table = np.frombuffer(raw[: 6 * n], "<u2").reshape(n, 3)
    errors = np.frombuffer(raw[6 * n :], "<f4")
    cylinders = tuple(
        DCylinder(int(p), int(f), int(la), float(e)) for (p, f, la), e in zip(table, errors)
    )
    return Thumbnail(
        budget=int(obj["budget"]),
        cylinders=cylinders,
        parts_kept=tuple(obj["partsKept"]),
        parts_dropped=tuple(obj.get("partsDropped", [])),
        error=float(obj["error"]),
    )


def roundtrip(descriptor: PartsDescriptor) -> PartsDescriptor:
    """The descriptor as the glb will store it (quantized), samples kept."""
    blob = Blob()
    obj = encode_parts(descriptor, blob, source={})
    data = blob.padded()

    def view_bytes(i: int) -> bytes:
        v = blob.views[i]
        return data[v["byteOffset"] : v["byteOffset"] + v["byteLength"]]

    decoded = decode_parts(obj, view_bytes)
    return PartsDescriptor(
        parts=decoded.parts,
        bounds=decoded.bounds,
        seed=decoded.seed,
        samples=descriptor.samples,
        colors=decoded.colors,
    )


__all__ = [
    "EXTRAS_KEY",
    "Blob",
    "encode_parts",
    "decode_parts",
    "encode_thumbnail",
    "decode_thumbnail",
    "roundtrip",
]
