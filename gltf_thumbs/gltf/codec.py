"""The descriptors' storage encoding in glTF extras (schema version 3.0.0).

Public: ``encode_parts``, ``decode_parts``, ``encode_thumbnail``,
``decode_thumbnail``, ``roundtrip`` and ``Blob`` (the binary builder).
The fields are documented in docs/descriptor.md and checked by
gltf_thumbs/gltf/schema/gltf_thumbs-3.0.0.schema.json.

Small values (source, bounds, seed, settings) are JSON; the tables that grow
with the model are binary in bufferViews. The parts descriptor is one
deflate-compressed table block: per part an int16 frame row (three quaternion
components, translation, extent and the slice columns' range in steps of the
bounds' diagonal), area and counts, then every slice as four uint8 values
quantized per part and column between their min and max (delta coded along
the part), then a bit per slice for the interpolated ones. A LOD's d-cylinders
are one deflated table (uint8 or uint16 columns, float32 errors). The
pipeline approximates from the *decoded* descriptor (``roundtrip``), and
decoding then encoding again gives the same bytes, so ``regenerate`` sees
exactly the numbers ``convert`` used and reproduces its LODs byte for byte.
Measurements and the older layouts: docs/decisions/gltf.md.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..options import DESCRIPTOR_VERSION, EXTRAS_KEY
from ..types import DCylinder, Part, PartsDescriptor, Thumbnail
from .container import BufferBuilder as Blob
from .rotation import quaternion, rotation_matrix

SLICE_COLUMNS = ["cy", "cz", "rw", "rh"]
# per part, int16: rotation (the smallest three of its quaternion), translation
# (from the bounds' centre), x0, x1 = x0 + slices * dx, the slice columns' min
# and max, all lengths in steps of 2 x the bounds' diagonal / FRAME_STEPS
FRAME_COLUMNS = (
    ["q0", "q1", "q2", "tx", "ty", "tz", "x0", "x1"]
    + [f"min_{c}" for c in SLICE_COLUMNS]
    + [f"max_{c}" for c in SLICE_COLUMNS]
)
FRAME_STEPS = 32767
CYLINDER_COLUMNS = ["part", "first", "last"]


def _short(values) -> np.ndarray:
    """Round to 7 significant digits: short JSON, and exact through a JSON round trip."""
    arr = np.asarray(values, dtype=np.float64)
    return np.vectorize(lambda v: float(f"{v:.7g}"), otypes=[np.float64])(arr) if arr.size else arr


def _frame_unit(bounds) -> tuple[np.ndarray, float]:
    """(centre, length unit) of the int16 frames, from the stored (short) bounds."""
    b = _short(bounds).reshape(2, 3)
    diag = float(np.linalg.norm(b[1] - b[0]))
    return (b[0] + b[1]) / 2, 2 * (diag if diag > 0 else 1.0) / FRAME_STEPS


def _encode_rotation(m: np.ndarray) -> tuple[int, np.ndarray]:
    """(index of the largest component, the other three as int16 steps) of ``m``'s quaternion.

    The largest is left out (it is at least 1/2, so recomputing it from the
    others is well conditioned) and made positive; decoding and encoding again
    gives the same numbers (the stored three come back within 1e-11 of a step).
    """
    q = quaternion(m)
    i = int(np.argmax(np.abs(q)))
    q = q if q[i] >= 0 else -q
    return i, np.round(np.delete(q, i) * FRAME_STEPS).astype(np.int64)


def _decode_rotation(i: int, three: np.ndarray) -> np.ndarray:
    rest = np.asarray(three, np.float64) / FRAME_STEPS
    q = np.insert(rest, i, np.sqrt(max(0.0, 1 - float(rest @ rest))))
    return rotation_matrix(q / np.linalg.norm(q))


SLICE_STEPS = 255  # uint8 slices: value = min + q / steps * (max - min), steps <= 255
# a column's steps: one per 1/SLICE_PER_DIAGONAL of the bounds' diagonal of its
# range, at most 255 (0: always 255); a small range (a straight part's centres)
# then takes few steps, and its deltas deflate to less
SLICE_PER_DIAGONAL = 4096


def _slice_steps(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Steps of each slice column from its stored int16 min and max (exact integers)."""
    if not SLICE_PER_DIAGONAL:
        return np.full(len(lo), SLICE_STEPS, np.int64)
    span = (np.asarray(hi) - np.asarray(lo)).astype(np.int64)  # in 2 / FRAME_STEPS diagonals
    return np.clip((span * 2 * SLICE_PER_DIAGONAL + FRAME_STEPS - 1) // FRAME_STEPS, 1, SLICE_STEPS)


def _encode_part(part: Part, centre: np.ndarray, unit: float):
    """(int16 frame row, rotation's left-out axis, (k, 4) uint8 slices) of ``part``.

    The slices are quantized between their own min and max (so q = 0 and the
    column's steps occur and decoding then encoding again gives the same row);
    a column whose stored min and max are the same step is all q = 0.
    """
    axis, three = _encode_rotation(part.rotation)
    values = np.concatenate([part.centers, part.radii], axis=1)  # (k, 4)
    vmin, vmax = values.min(axis=0), values.max(axis=0)
    lo = np.clip(np.round(vmin / unit), -FRAME_STEPS, FRAME_STEPS)
    hi = np.clip(np.round(vmax / unit), -FRAME_STEPS, FRAME_STEPS)
    span = np.where((hi > lo) & (vmax > vmin), vmax - vmin, np.inf)
    steps = _slice_steps(lo, hi)
    q = np.clip(np.round((values - vmin) / span * steps), 0, steps).astype(np.uint8)
    x = np.round(np.array([part.x0, part.x0 + part.n_slices * part.dx]) / unit)
    t = np.round((np.asarray(part.translation) - centre) / unit)
    row = np.concatenate([three, t, x, lo, hi])
    return np.clip(row, -FRAME_STEPS, FRAME_STEPS).astype(np.int64), axis, q


def encode_parts(
    descriptor: PartsDescriptor, blob: Blob, source: dict, settings: dict | None = None
) -> dict:
    """The parts descriptor as a JSON object; its tables go into ``blob`` (one bufferView)."""
    centre, unit = _frame_unit(descriptor.bounds)
    frames, axes, slices = [], [], []
    for part in descriptor.parts:
        row, axis, q = _encode_part(part, centre, unit)
        frames.append(row)
        axes.append(axis)
        slices.append(np.diff(q, axis=0, prepend=np.zeros((1, 4), np.uint8)))  # mod 256
    parts = descriptor.parts
    raw = b"".join([
        np.asarray(frames, "<i2").tobytes(),
        np.asarray(axes, np.uint8).tobytes(),
        np.array([p.area for p in parts], "<f4").tobytes(),
        np.array([p.n_samples for p in parts], "<u4").tobytes(),
        np.array([p.n_slices for p in parts], "<u2").tobytes(),
        np.concatenate(slices).tobytes(),
        np.packbits(np.concatenate([np.asarray(p.filled, bool) for p in parts]),
                    bitorder="little").tobytes(),
    ])  # fmt: skip
    counts = np.array([[p.n_slices] for p in parts], np.int64)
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
    sizes = [n * len(FRAME_COLUMNS) * 2, n, n * 4, n * 4, n * 2, rows * 4, (rows + 7) // 8]
    if len(raw) != sum(sizes):
        raise ValueError(f"the parts tables hold {len(raw)} bytes, not {sum(sizes)}")
    blocks = np.split(np.frombuffer(raw, np.uint8), np.cumsum(sizes)[:-1])
    frames = blocks[0].view("<i2").reshape(n, -1).astype(np.float64)
    axes, area = blocks[1], blocks[2].view("<f4")
    samples, n_slices = blocks[3].view("<u4"), blocks[4].view("<u2").astype(np.int64)
    deltas = blocks[5].reshape(rows, 4)
    filled = np.unpackbits(blocks[6], count=rows, bitorder="little").astype(bool)
    if n_slices.sum() != rows:
        raise ValueError(f"parts hold {n_slices.sum()} slices, the slices table {rows}")
    if (axes > 3).any():
        raise ValueError("a part's rotation names an axis past 3")
    exponents = _exponents_of(obj, view_bytes, rows)
    centre, unit = _frame_unit(obj["bounds"])
    parts, first = [], 0
    for i, (f, k) in enumerate(zip(frames, n_slices)):
        lo, hi = f[8:12] * unit, f[12:16] * unit
        q = np.cumsum(deltas[first : first + k], axis=0, dtype=np.uint8).astype(np.float64)
        values = lo + q / _slice_steps(f[8:12], f[12:16]) * (hi - lo)
        parts.append(
            Part(
                rotation=_decode_rotation(int(axes[i]), f[:3]),
                translation=centre + f[3:6] * unit,
                x0=float(f[6] * unit),
                dx=float((f[7] - f[6]) * unit / max(int(k), 1)),
                centers=values[:, :2].copy(),
                radii=values[:, 2:].copy(),
                filled=filled[first : first + k].copy(),
                area=float(area[i]),
                n_samples=int(samples[i]),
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

    The table, deflated: the columns part, first, last one after another
    (uint8 when every value is below 256, else uint16), then a float32 error each
    (in the source's units: float16 would overflow for a model in millimetres).
    """
    table = np.array([[c.part, c.first, c.last] for c in thumb.cylinders]).reshape(-1, 3)
    width = "u1" if table.max(initial=0) < 256 else "<u2"
    errors = np.array([c.error for c in thumb.cylinders], "<f4")
    raw = table.T.astype(width).tobytes() + errors.tobytes()
    view = blob.add(np.frombuffer(zlib.compress(raw, 9), np.uint8))
    dropped = {"partsDropped": list(thumb.parts_dropped)} if thumb.parts_dropped else {}
    return {
        "version": DESCRIPTOR_VERSION,
        "kind": "thumbnail",
        "budget": thumb.budget,
        "count": len(thumb.cylinders),
        "error": float(_short(thumb.error)),
        "partsKept": list(thumb.parts_kept),
        **dropped,
        "cylinders": {"bufferView": view, "encoding": "deflate"},
    }


def decode_thumbnail(obj: dict, view_bytes) -> Thumbnail:
    n = int(obj["count"])
    try:
        raw = zlib.decompress(view_bytes(obj["cylinders"]["bufferView"]))
    except zlib.error as exc:
        raise ValueError(f"the d-cylinder table does not inflate: {exc}") from None
    if len(raw) not in (7 * n, 10 * n):
        raise ValueError(f"the d-cylinder table holds {len(raw)} bytes, not {7 * n} or {10 * n}")
    width = "u1" if len(raw) == 7 * n else "<u2"
    size = 3 * n * np.dtype(width).itemsize
    table = np.frombuffer(raw[:size], width).reshape(3, n).T
    errors = np.frombuffer(raw[size:], "<f4").astype(np.float64)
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
