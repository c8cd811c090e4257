"""The glTF container and its accessors: the one place every reader and writer uses.

Public: ``pack_glb(gltf, data)``, ``unpack_glb(raw)``, ``read_gltf(path)``,
``Accessors`` (decodes an accessor into a NumPy array), ``triangles(idx, mode)``
and ``strip_to_triangles(strip)``; the component-type table ``COMPONENT_DTYPE``
and ``TYPE_WIDTH``; ``BufferBuilder`` (aligned bufferViews of one buffer).

A GLB is a 12-byte header, a JSON chunk (space padded) and an optional BIN
chunk (zero padded), every chunk 4-byte aligned. Accessors are dense (sparse
ones are refused); a normalized integer decodes to ``q / max`` clamped at -1,
as the glTF spec says for signed types. Strips flip the winding of every odd
triangle and their degenerate triangles (the joins) are dropped. See
docs/decisions/gltf.md.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from ..errors import InputError

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
BYTE, UBYTE, SHORT, USHORT, UINT, FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
# accessor componentType -> NumPy dtype, and accessor type -> components
COMPONENT_DTYPE = {BYTE: "i1", UBYTE: "u1", SHORT: "<i2", USHORT: "<u2", UINT: "<u4", FLOAT: "<f4"}
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942


class BufferBuilder:
    """Binary buffer under construction: aligned bufferViews appended in order."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict] = []

    def add(self, array: np.ndarray, target: int | None = None) -> int:
        """Append ``array``'s bytes as a new bufferView; returns its index."""
        while len(self.data) % 4:
            self.data.append(0)
        raw = np.ascontiguousarray(array).tobytes()
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.data.extend(raw)
        self.views.append(view)
        return len(self.views) - 1

    def padded(self) -> bytes:
        while len(self.data) % 4:
            self.data.append(0)
        return bytes(self.data)


def pack_glb(gltf: dict, data: bytes) -> bytes:
    """GLB container: header, JSON chunk (space padded), BIN chunk (zero padded)."""
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    data = data + b"\x00" * (-len(data) % 4)
    total = 12 + 8 + len(js) + (8 + len(data) if data else 0)
    out = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<II", len(js), JSON_CHUNK) + js
    if data:
        out += struct.pack("<II", len(data), BIN_CHUNK) + data
    return out


def unpack_glb(raw: bytes) -> tuple[dict, bytes | None]:
    """(glTF JSON, BIN chunk or None) of GLB bytes; ValueError says what is wrong."""
    if raw[:4] != b"glTF":
        raise ValueError("not a glb file (no glTF magic bytes)")
    if len(raw) < 20:
        raise ValueError("truncated GLB header")
    version, length = struct.unpack_from("<II", raw, 4)
    if version != 2:
        raise ValueError(f"GLB version {version}, only 2 is supported")
    pos, doc, blob = 12, None, None
    while pos + 8 <= min(length, len(raw)):
        size, kind = struct.unpack_from("<II", raw, pos)
        chunk = raw[pos + 8 : pos + 8 + size]
        if len(chunk) < size:
            raise ValueError("truncated GLB chunk")
        if pos == 12 and kind != JSON_CHUNK:
            raise ValueError("the first chunk is not JSON")
        if kind == JSON_CHUNK and doc is None:
            doc = json.loads(chunk.decode("utf-8"))
        elif kind == BIN_CHUNK and blob is None:
            blob = bytes(chunk)
        pos += 8 + size + (-size % 4)
    if not isinstance(doc, dict):
        raise ValueError("no JSON chunk holding an object")
    return doc, blob


def read_gltf(path: str | Path) -> tuple[dict, bytes | None]:
    """The glTF JSON and BIN chunk of a .glb, or the JSON of a .gltf (BIN None).

    InputError for a file that is neither.
    """
    path = Path(path)
    raw = path.read_bytes()
    try:
        if raw[:4] != b"glTF" and path.suffix.lower() != ".glb":
            doc = json.loads(raw.decode("utf-8"))
            if not isinstance(doc, dict):
                raise ValueError("the JSON is not an object")
            return doc, None
        return unpack_glb(raw)
    except (ValueError, UnicodeDecodeError, struct.error) as exc:
        raise InputError(path, f"cannot read as glTF: {exc}") from None


class Accessors:
    """Decode accessors (dense only) of ``gltf`` from the GLB ``blob`` or its buffer URIs.

    Relative buffer URIs (a .gltf) resolve beside ``path``; errors are
    InputErrors naming ``path``.
    """

    def __init__(self, gltf: dict, blob: bytes | None, path: str | Path = "<glb>"):
        self.gltf, self.path = gltf, Path(path)
        self._blob = blob
        self._buffers: dict[int, bytes] = {}

    def _buffer(self, i: int) -> bytes:
        if i not in self._buffers:
            uri = self.gltf["buffers"][i].get("uri")
            if uri is None:
                data = self._blob
            elif uri.startswith("data:"):
                data = base64.b64decode(uri.split(",", 1)[1])
            else:
                data = (self.path.parent / uri).read_bytes()
            if data is None:
                raise InputError(self.path, f"buffer {i} has no data")
            self._buffers[i] = data
        return self._buffers[i]

    def read(self, index: int) -> np.ndarray:
        """(count, width) array of accessor ``index``, (count,) for SCALAR.

        Normalized integers come back as float32 in [-1, 1] (or [0, 1]).
        """
        try:
            acc = self.gltf["accessors"][index]
            dtype = np.dtype(COMPONENT_DTYPE[acc["componentType"]])
            width = TYPE_WIDTH[acc["type"]]
            count = int(acc["count"])
        except (KeyError, IndexError, TypeError):
            raise InputError(self.path, f"accessor {index} is missing or malformed") from None
        if "sparse" in acc:
            raise InputError(self.path, f"accessor {index}: sparse accessors are not supported")
        if acc.get("bufferView") is None:
            out = np.zeros((count, width), dtype)
        else:
            out = self._dense(index, acc, dtype, width, count)
        if acc.get("normalized") and dtype.kind in "iu":  # KHR_mesh_quantization
            out = np.maximum(out.astype(np.float32) / np.iinfo(dtype).max, -1.0)
        return out[:, 0].copy() if width == 1 else out

    def _dense(self, index: int, acc: dict, dtype: np.dtype, width: int, count: int):
        try:
            view = self.gltf["bufferViews"][acc["bufferView"]]
            data = self._buffer(view.get("buffer", 0))
        except (KeyError, IndexError, TypeError):
            raise InputError(self.path, f"accessor {index}: its bufferView is missing") from None
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride") or dtype.itemsize * width
        need = start + stride * (count - 1) + dtype.itemsize * width
        end = view.get("byteOffset", 0) + view.get("byteLength", len(data))
        if count and (need > len(data) or need > end):
            raise InputError(self.path, f"accessor {index} reads past the end of its buffer")
        if count == 0:
            return np.zeros((0, width), dtype)
        rows = np.lib.stride_tricks.as_strided(
            np.frombuffer(data, np.uint8, count=len(data) - start, offset=start),
            shape=(count, width * dtype.itemsize),
            strides=(stride, 1),
        )
        return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def triangles(idx: np.ndarray, mode: int = 4) -> np.ndarray:
    """(m, 3) triangles of a TRIANGLES (4), TRIANGLE_STRIP (5) or FAN (6) index list.

    Strips flip the winding of every odd triangle; degenerate triangles (the
    usual way to join strips) are dropped from strips and fans.
    """
    idx = np.asarray(idx).ravel()
    if mode == 4:
        return idx[: len(idx) - len(idx) % 3].reshape(-1, 3)
    if len(idx) < 3:
        return np.zeros((0, 3), idx.dtype)
    if mode == 5:
        tri = np.stack([idx[:-2], idx[1:-1], idx[2:]], axis=1)
        odd = np.arange(len(tri)) % 2 == 1
        tri[odd] = tri[odd][:, [1, 0, 2]]
    else:
        tri = np.stack([np.full(len(idx) - 2, idx[0]), idx[1:-1], idx[2:]], axis=1)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return np.ascontiguousarray(tri[keep])


def strip_to_triangles(strip: np.ndarray) -> np.ndarray:
    """(t, 3) triangles of a glTF triangle strip, degenerate ones dropped."""
    return triangles(strip, 5)
