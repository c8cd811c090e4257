"""The descriptors' storage encoding in glTF extras (schema version 1.0.0).

Public: ``encode_parts``, ``decode_parts``, ``encode_thumbnail``,
``decode_thumbnail``, ``roundtrip`` and ``Blob`` (the binary builder).
The fields are documented in docs/descriptor.md and checked by
gltf_thumbs/gltf/schema/gltf_thumbs-1.0.0.schema.json.

Design:
- Small values (frames, extents, counts) are JSON numbers; arrays that grow
  with the model (the slices, the d-cylinders) are binary buffer data in
  bufferViews referenced from extras.
- Slices are stored as uint16, quantized per part and per column between a
  stored min and max: 8 bytes a slice instead of 32 as float64, with a step
  of 1/65535 of the part's range (far below a pixel of any thumbnail).
- A part's frame, extent, dequantization range and area are one float32 row
  of the ``frames`` table (92 bytes); as JSON numbers they took ~470 bytes a
  part, 3.8 KB of a median 31.8 KB glb over the Princeton models. float32
  keeps positions to 6e-8 of the coordinates' magnitude.
- The pipeline approximates from the *decoded* descriptor (``roundtrip``), so
  ``regenerate`` on a glb sees exactly the numbers ``convert`` used and
  reproduces its LODs bit for bit.
- Surface samples are not stored: re-LOD needs only the slices, and the
  samples (6000 points, 72 KB as float32) would be 3x the whole glb.
"""

from __future__ import annotations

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


def encode_parts(
    descriptor: PartsDescriptor, blob: Blob, source: dict, settings: dict | None = None
) -> dict:
    """The parts descriptor as a JSON object; its per-part and per-slice tables go into ``blob``."""
    rows, frames, counts, filled = [], [], [], []
    first_row = 0
    for part in descriptor.parts:
        values = np.concatenate([part.centers, part.radii], axis=1)  # (k, 4)
        lo = values.min(axis=0).astype(np.float32).astype(np.float64)
        hi = values.max(axis=0).astype(np.float32).astype(np.float64)
        span = np.where(hi > lo, hi - lo, 1.0)
        q = np.clip(np.round((values - lo) / span * 65535), 0, 65535).astype(np.uint16)
        rows.append(q)
        frames.append(
            np.concatenate(
                [part.rotation.ravel(), part.translation, [part.x0, part.dx], lo, hi, [part.area]]
            )
        )
        counts.append((part.n_slices, part.n_samples))
        filled.extend((first_row + np.flatnonzero(part.filled)).tolist())
        first_row += part.n_slices
    view = blob.add(np.concatenate(rows))
    frame_view = blob.add(np.asarray(frames, dtype="<f4"))
    count_view = blob.add(np.asarray(counts, dtype="<u4"))
    extra = {"settings": settings} if settings else {}
    out = {
        **extra,
        "version": DESCRIPTOR_VERSION,
        "kind": "parts",
        "source": source,
        "bounds": _short(descriptor.bounds).tolist(),
        "seed": int(descriptor.seed),
        "count": len(descriptor.parts),
        "frames": {"bufferView": frame_view, "componentType": "float32", "columns": FRAME_COLUMNS},
        "counts": {"bufferView": count_view, "componentType": "uint32", "columns": COUNT_COLUMNS},
        "slices": {
            "bufferView": view,
            "componentType": "uint16",
            "columns": SLICE_COLUMNS,
            "rows": first_row,
        },
    }
    if filled:  # rows (of the slices table) that were interpolated
        out["filled"] = filled
    return out


def decode_parts(obj: dict, view_bytes) -> PartsDescriptor:
    """Inverse of ``encode_parts``; ``view_bytes(index) -> bytes`` reads a bufferView."""
    n = int(obj["count"])
    table = np.frombuffer(view_bytes(obj["slices"]["bufferView"]), dtype="<u2")
    table = table.reshape(-1, len(SLICE_COLUMNS)).astype(np.float64)
    frames = np.frombuffer(view_bytes(obj["frames"]["bufferView"]), dtype="<f4")
    frames = frames.reshape(n, len(FRAME_COLUMNS)).astype(np.float64)
    counts = np.frombuffer(view_bytes(obj["counts"]["bufferView"]), dtype="<u4").reshape(n, 2)
    filled_rows = np.zeros(len(table), bool)
    filled_rows[np.asarray(obj.get("filled", []), dtype=int)] = True  # re-savers drop empty lists
    parts, first = [], 0
    for f, (n_slices, n_samples) in zip(frames, counts):
        lo, hi = f[14:18], f[18:22]
        q = table[first : first + n_slices]
        values = lo + q / 65535 * np.where(hi > lo, hi - lo, 0.0)
        parts.append(
            Part(
                rotation=f[:9].reshape(3, 3).copy(),
                translation=f[9:12].copy(),
                x0=float(f[12]),
                dx=float(f[13]),
                centers=values[:, :2].copy(),
                radii=values[:, 2:].copy(),
                filled=filled_rows[first : first + n_slices].copy(),
                area=float(f[22]),
                n_samples=int(n_samples),
            )
        )
        first += int(n_slices)
    if first != len(table):
        raise ValueError(f"parts hold {first} slices, the slices table {len(table)}")
    return PartsDescriptor(
        parts=tuple(parts),
        bounds=np.asarray(obj["bounds"], dtype=np.float64),
        seed=int(obj["seed"]),
    )


def encode_thumbnail(thumb: Thumbnail, blob: Blob) -> dict:
    """A LOD's thumbnail descriptor as a JSON object; its d-cylinders go into ``blob``."""
    table = np.array([[c.part, c.first, c.last] for c in thumb.cylinders], dtype=np.uint16)
    errors = np.array([c.error for c in thumb.cylinders], dtype=np.float32)
    return {
        "version": DESCRIPTOR_VERSION,
        "kind": "thumbnail",
        "budget": thumb.budget,
        "count": len(thumb.cylinders),
        "error": float(_short(thumb.error)),
        "partsKept": list(thumb.parts_kept),
        "partsDropped": list(thumb.parts_dropped),
        "cylinders": {
            "bufferView": blob.add(table.reshape(-1, 3)),
            "componentType": "uint16",
            "columns": CYLINDER_COLUMNS,
        },
        "cylinderErrors": {"bufferView": blob.add(errors), "componentType": "float32"},
    }


def decode_thumbnail(obj: dict, view_bytes) -> Thumbnail:
    table = np.frombuffer(view_bytes(obj["cylinders"]["bufferView"]), dtype="<u2").reshape(-1, 3)
    errors = np.frombuffer(view_bytes(obj["cylinderErrors"]["bufferView"]), dtype="<f4")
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
        parts=decoded.parts, bounds=decoded.bounds, seed=decoded.seed, samples=descriptor.samples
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
