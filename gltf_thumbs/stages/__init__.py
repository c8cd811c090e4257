"""The offline stages, in pipeline order: load, decompose, describe, approximate, geometry.

Each is one function over the frozen dataclasses of ``gltf_thumbs.types``
(``load_mesh``, ``decompose``, ``describe``, ``approximate``,
``build_geometry``); ``gltf_thumbs.pipeline`` calls them in order.
"""
