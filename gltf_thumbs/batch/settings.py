"""What the coordinator and its workers share: the settings of a run, as a plain dict.

``settings_dict(options, render)`` is what is hashed into the incremental
key (``settings_hash``) and what travels to a worker, which rebuilds the
options with ``options_from_dict``: a worker with an older or newer
gltf-thumbs (a cluster mid-upgrade) fills the options it lacks with its
defaults instead of failing on a pickled dataclass of another shape. Imports
no NumPy, so a run with nothing to do starts fast (docs/decisions/batch.md).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

from .. import __version__
from ..options import DESCRIPTOR_VERSION


def settings_dict(options, render: bool) -> dict:
    return {
        "gltf_thumbs": __version__,
        # a new descriptor layout makes the stored glbs unreadable by
        # regenerate/relod: their models are converted again
        "descriptor": DESCRIPTOR_VERSION,
        "options": dataclasses.asdict(options),
        "render": bool(render),
    }


def settings_hash(settings: dict) -> str:
    text = json.dumps(settings, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def options_from_dict(d: dict):
    """The inverse of ``dataclasses.asdict`` for ``Options`` (lists become tuples)."""
    from ..options import Options

    def build(cls, values):
        kwargs = {}
        names = {f.name: f for f in dataclasses.fields(cls)}
        for k, v in values.items():
            if k not in names:
                continue  # an option that no longer exists
            f = names[k]
            default = (
                f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            )
            if dataclasses.is_dataclass(default):
                v = build(type(default), v)
            elif isinstance(v, list):
                v = tuple(v)
            kwargs[k] = v
        return cls(**kwargs)

    return build(Options, d)
