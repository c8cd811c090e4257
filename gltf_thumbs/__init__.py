"""gltf-thumbs: feature-preserving 3D thumbnails as glb LODs of d-cylinders.

Python API (see README.md):

    import gltf_thumbs
    result = gltf_thumbs.convert("model.obj", "model.glb", lods=(7, 20, 50))
    images = gltf_thumbs.render("model.glb", lod=20)

The stage functions are here too (``gltf_thumbs.decompose(mesh, options)``
and so on; their modules are in ``gltf_thumbs.stages``). Options are in
``gltf_thumbs.options``.
"""

__version__ = "0.1.0"

_LAZY = {
    "convert": "pipeline",
    "regenerate": "pipeline",
    "parse_lods": "options",
    "load_mesh": "stages.load",
    "decompose": "stages.decompose",
    "describe": "stages.describe",
    "approximate": "stages.approximate",
    "build_geometry": "stages.geometry",
    "write_glb": "gltf.glb",
    "read_glb": "gltf.glb",
    "render": "renderer",
    "Options": "options",
    "InputError": "errors",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module = importlib.import_module(f".{_LAZY[name]}", __name__)
        return getattr(module, name)
    raise AttributeError(f"module 'gltf_thumbs' has no attribute {name!r}")
