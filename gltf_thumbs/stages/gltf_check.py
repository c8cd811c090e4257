"""Check a glTF's JSON before trimesh reads it, so a refusal names the field.

Public: ``check_gltf_structure(path, gltf, bin_length)``.

trimesh trusts the JSON: a string where an object belongs, an index past
its array or an accessor longer than its buffer surface as "'str' object
has no attribute 'get'", "list index out of range" or "cannot reshape
array". This walks the fields trimesh reads to build triangles (scenes,
nodes, meshes, accessors, buffer views, buffers) and raises an InputError
naming the first bad one by its JSON path (``meshes[0].primitives[0]
.attributes.POSITION``) and what it should be; a buffer file that is not
there is named by its file name. Materials and images are not checked:
a bad one costs colour, not the thumbnail. Decisions: docs/decisions/load.md.
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import unquote

from ..errors import InputError

_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_ARRAYS = ("scenes", "nodes", "meshes", "accessors", "bufferViews", "buffers", "materials",
           "textures", "images")  # fmt: skip
_NODE_VECTORS = {"matrix": 16, "translation": 3, "rotation": 4, "scale": 3}


class _Bad(Exception):
    pass


def check_gltf_structure(path: Path, gltf: object, bin_length: int | None = None) -> None:
    """Raise InputError naming the first malformed field; ``bin_length``: GLB BIN chunk."""
    try:
        _check(path, gltf, bin_length)
    except _Bad as exc:
        raise InputError(path, f"is not valid glTF: {exc}") from None


def _check(path: Path, gltf: object, bin_length: int | None) -> None:
    if not isinstance(gltf, dict):
        raise _Bad("the top level is not a JSON object")
    arrays = {}
    for name in _ARRAYS:
        items = gltf.get(name, [])
        if not isinstance(items, list):
            raise _Bad(f"'{name}' is {_kind(items)}, not an array")
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise _Bad(f"{name}[{i}] is {_kind(item)}, not an object")
        arrays[name] = items
    if "scene" in gltf:
        _index(gltf["scene"], "scene", arrays["scenes"], "scenes")
    for i, scene in enumerate(arrays["scenes"]):
        _indices(scene.get("nodes", []), f"scenes[{i}].nodes", arrays["nodes"], "nodes")
    for i, node in enumerate(arrays["nodes"]):
        _check_node(node, i, arrays)
    for i, mesh in enumerate(arrays["meshes"]):
        prims = mesh.get("primitives")
        if not isinstance(prims, list):
            raise _Bad(f"meshes[{i}].primitives is {_kind(prims)}, not an array")
        for j, prim in enumerate(prims):
            _check_primitive(prim, f"meshes[{i}].primitives[{j}]", arrays)
    for i, material in enumerate(arrays["materials"]):
        _check_material(material, f"materials[{i}]", arrays["textures"])
    for i, texture in enumerate(arrays["textures"]):
        if "source" in texture:
            _index(texture["source"], f"textures[{i}].source", arrays["images"], "images")
    lengths = [_check_buffer(path, b, i, bin_length) for i, b in enumerate(arrays["buffers"])]
    views = [
        _check_view(view, i, lengths) for i, view in enumerate(arrays["bufferViews"])
    ]  # (byteLength, byteStride) per view
    for i, acc in enumerate(arrays["accessors"]):
        _check_accessor(acc, i, views)


def _check_node(node: dict, i: int, arrays: dict) -> None:
    where = f"nodes[{i}]"
    if "mesh" in node:
        _index(node["mesh"], f"{where}.mesh", arrays["meshes"], "meshes")
    _indices(node.get("children", []), f"{where}.children", arrays["nodes"], "nodes")
    for key, width in _NODE_VECTORS.items():
        if key in node:
            value = node[key]
            if not (
                isinstance(value, list) and len(value) == width and all(map(_is_number, value))
            ):
                raise _Bad(f"{where}.{key} is {_kind(value)}, not {width} numbers")


def _check_primitive(prim: object, where: str, arrays: dict) -> None:
    accessors = arrays["accessors"]
    if not isinstance(prim, dict):
        raise _Bad(f"{where} is {_kind(prim)}, not an object")
    attrs = prim.get("attributes")
    if not isinstance(attrs, dict):
        raise _Bad(f"{where}.attributes is {_kind(attrs)}, not an object")
    for name, index in attrs.items():
        _index(index, f"{where}.attributes.{name}", accessors, "accessors")
    if "indices" in prim:
        _index(prim["indices"], f"{where}.indices", accessors, "accessors")
    if "material" in prim:
        _index(prim["material"], f"{where}.material", arrays["materials"], "materials")
    mode = prim.get("mode", 4)
    if not (isinstance(mode, int) and 0 <= mode <= 6):
        raise _Bad(f"{where}.mode is {_kind(mode)}, not a primitive mode 0..6")


def _check_material(material: dict, where: str, textures: list) -> None:
    pbr = material.get("pbrMetallicRoughness", {})
    if not isinstance(pbr, dict):
        raise _Bad(f"{where}.pbrMetallicRoughness is {_kind(pbr)}, not an object")
    factor = pbr.get("baseColorFactor", [1, 1, 1, 1])
    if not (isinstance(factor, list) and len(factor) == 4 and all(map(_is_number, factor))):
        raise _Bad(
            f"{where}.pbrMetallicRoughness.baseColorFactor is {_kind(factor)}, not 4 numbers"
        )
    for key, info in (("baseColorTexture", pbr.get("baseColorTexture")),) + tuple(
        (k, material.get(k)) for k in ("normalTexture", "emissiveTexture", "occlusionTexture")
    ):
        if info is None:
            continue
        at = f"{where}.{'pbrMetallicRoughness.' * (key == 'baseColorTexture')}{key}"
        if not isinstance(info, dict):
            raise _Bad(f"{at} is {_kind(info)}, not an object")
        _index(info.get("index"), f"{at}.index", textures, "textures")


def _check_buffer(path: Path, buf: dict, i: int, bin_length: int | None) -> int:
    """The bytes buffer i holds (its declared byteLength once it is there)."""
    length = _count(buf.get("byteLength"), f"buffers[{i}].byteLength", minimum=1)
    uri = buf.get("uri")
    if uri is None:
        have = bin_length if i == 0 else None
        if have is None:
            raise _Bad(f"buffers[{i}] has no uri and there is no GLB binary chunk for it")
    elif not isinstance(uri, str):
        raise _Bad(f"buffers[{i}].uri is {_kind(uri)}, not a string")
    elif uri.startswith("data:"):
        return length  # trimesh decodes it; a bad one fails there with its own reason
    else:
        file = path.resolve().parent / unquote(uri)
        if not file.is_file():
            raise _Bad(f"buffers[{i}] file '{unquote(uri)}' is missing (next to {path.name})")
        have = file.stat().st_size
    if have < length:
        raise _Bad(f"buffers[{i}] holds {have} bytes, less than its byteLength {length}")
    return length


def _check_view(view: dict, i: int, lengths: list[int]) -> tuple[int, int]:
    where = f"bufferViews[{i}]"
    buf = _index(view.get("buffer"), f"{where}.buffer", lengths, "buffers")
    offset = _count(view.get("byteOffset", 0), f"{where}.byteOffset")
    length = _count(view.get("byteLength"), f"{where}.byteLength", minimum=1)
    stride = _count(view.get("byteStride", 0), f"{where}.byteStride")
    if offset + length > lengths[buf]:
        raise _Bad(
            f"{where} spans bytes {offset}..{offset + length} of buffers[{buf}], "
            f"which has {lengths[buf]}"
        )
    return length, stride


def _check_accessor(acc: dict, i: int, views: list[tuple[int, int]]) -> None:
    where = f"accessors[{i}]"
    ctype = acc.get("componentType")
    if ctype not in _COMPONENT_BYTES:
        raise _Bad(f"{where}.componentType is {ctype!r}, not a glTF component type")
    kind = acc.get("type")
    if kind not in _TYPE_WIDTH:
        raise _Bad(f"{where}.type is {kind!r}, not SCALAR, VEC2..4 or MAT2..4")
    count = _count(acc.get("count"), f"{where}.count", minimum=1)
    if "bufferView" not in acc:
        return  # all zeros (sparse accessors are read by trimesh as it can)
    v = _index(acc["bufferView"], f"{where}.bufferView", views, "bufferViews")
    offset = _count(acc.get("byteOffset", 0), f"{where}.byteOffset")
    element = _COMPONENT_BYTES[ctype] * _TYPE_WIDTH[kind]
    length, stride = views[v]
    need = offset + (count - 1) * max(stride, element) + element
    if need > length:
        raise _Bad(
            f"{where} needs {need} bytes ({count} x {kind}) of bufferViews[{v}], which has {length}"
        )


def _index(value: object, where: str, target: list, name: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise _Bad(f"{where} is {_kind(value)}, not an index into {name}")
    if not 0 <= value < len(target):
        raise _Bad(f"{where} is {value}, but {name} has {len(target)} entries")
    return value


def _indices(values: object, where: str, target: list, name: str) -> None:
    if not isinstance(values, list):
        raise _Bad(f"{where} is {_kind(values)}, not an array of indices into {name}")
    for k, value in enumerate(values):
        _index(value, f"{where}[{k}]", target, name)


def _count(value: object, where: str, minimum: int = 0) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise _Bad(f"{where} is {_kind(value)}, not a whole number >= {minimum}")
    return value


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _kind(value: object) -> str:
    """How a JSON value reads in a message: 'the string "abc"', 'an object'."""
    if isinstance(value, str):
        return f'the string "{value[:40]}"'
    if isinstance(value, bool) or value is None:
        return f"{str(value).lower() if value is not None else 'null'}"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__
