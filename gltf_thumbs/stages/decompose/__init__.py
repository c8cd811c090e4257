"""Stage 2: the mesh into a main body and its protruding parts (``decompose``).

``core`` is the driver; ``prepare`` cleans the mesh, ``refine`` splits the
long edges of low-poly models, ``patches`` cuts the surface into patches and
builds their graph, ``thickness`` measures each patch, ``merge`` merges
patches and regions, ``bend`` splits a part where it bends. See
``docs/decisions/decompose.md``.
"""

from .core import decompose

__all__ = ["decompose"]
