import os
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import pytest  # noqa: E402
from helpers import figure, write_obj  # noqa: E402  (tests/ is on pytest's pythonpath)


@pytest.fixture(scope="session")
def figure_obj(tmp_path_factory) -> Path:
    """The bundled example figure as an OBJ file."""
    path = tmp_path_factory.mktemp("figure") / "figure.obj"
    v, f = figure()
    return write_obj(path, v, f)
