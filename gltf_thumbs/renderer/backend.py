"""OpenGL backend for the headless renderer: OSMesa by default, EGL on request.

PyOpenGL picks its platform once, from ``PYOPENGL_PLATFORM``, when ``OpenGL``
is first imported, so the backend is chosen once per process: ``"osmesa"``
(Debian's libosmesa6, Mesa llvmpipe, no framebuffer objects), ``"egl"``
(libegl1 + libegl-mesa0, llvmpipe without a GPU, the GPU with one), or
``"auto"`` (the platform already in ``PYOPENGL_PLATFORM``, else OSMesa when
found, else EGL). A machine with neither, or pyrender's pinned PyOpenGL 3.1.0,
gets a ``BackendError`` that says what to install. ``_StableProgramCache``
keys pyrender's shader programs by shader names and defines, not by the
context pointer (new on every call under OSMesa, so every draw compiled its
shaders again): docs/decisions/renderer.md has the timings.
"""

from __future__ import annotations

import ctypes.util
import os

BACKENDS = ("auto", "osmesa", "egl")

_INSTALL = (
    "install Debian's libosmesa6 (apt-get install libosmesa6) for OSMesa, or "
    "libegl1 and libegl-mesa0 for EGL, and PyOpenGL 3.1.10 after pyrender "
    "(pip install PyOpenGL==3.1.10); scripts/setup.sh does all of it"
)


class BackendError(RuntimeError):
    """No usable OpenGL backend; the message says what to install."""

    exit_code = 3


def _have(lib: str) -> bool:
    return ctypes.util.find_library(lib) is not None


def choose(backend: str = "auto") -> str:
    """Resolve 'auto' and set PYOPENGL_PLATFORM; returns 'osmesa' or 'egl'."""
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}: use one of {', '.join(BACKENDS)}")
    current = os.environ.get("PYOPENGL_PLATFORM")
    if backend == "auto":
        if current in ("osmesa", "egl"):
            backend = current
        elif _have("OSMesa"):
            backend = "osmesa"
        elif _have("EGL"):
            backend = "egl"
        else:
            raise BackendError(
                f"no OpenGL backend found (neither libOSMesa nor libEGL): {_INSTALL}"
            )
    import sys

    if "OpenGL" in sys.modules and current != backend:
        raise BackendError(
            f"PyOpenGL is already loaded for platform {current!r} in this process; "
            f"{backend!r} needs a new process (set PYOPENGL_PLATFORM={backend} before starting)"
        )
    os.environ["PYOPENGL_PLATFORM"] = backend
    return backend


class Context:
    """One offscreen GL context of a fixed size, reused for every frame."""

    def __init__(self, backend: str, width: int, height: int):
        self.backend = choose(backend)
        lib = {"osmesa": "OSMesa", "egl": "EGL"}[self.backend]
        if not _have(lib):
            raise BackendError(f"{self.backend}: lib{lib} not found: {_INSTALL}")
        try:
            import pyrender

            self.renderer = pyrender.OffscreenRenderer(width, height)
            self.renderer._renderer._program_cache = _stable_program_cache()
        except ImportError as exc:
            hint = ""
            if "OSMesaCreateContextAttribs" in str(exc):
                hint = " (pyrender pinned PyOpenGL 3.1.0, which lacks it)"
            raise BackendError(f"{self.backend}: {exc}{hint}: {_INSTALL}") from None
        except Exception as exc:  # context creation fails with GL/EGL error types
            raise BackendError(
                f"{self.backend}: cannot create a context: {exc}: {_INSTALL}"
            ) from None
        self.width, self.height = width, height

    def render(self, scene, flags: int = 0, seg_node_map=None, depth: bool = True):
        """(color (h, w, 3) uint8, depth (h, w) float32 with 0 = background, or
        None when ``depth`` is False)."""
        r = self.renderer
        if depth or r._platform.supports_framebuffers():
            return r.render(scene, flags=flags, seg_node_map=seg_node_map)
        # OSMesa: OffscreenRenderer.render always reads the depth back too (a float
        # read of every pixel and its linearisation, ~3 ms at 512 px); read the colour only
        r._platform.make_current()
        r._renderer.render(scene, flags, seg_node_map)
        return r._renderer.read_color_buf(), None

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.delete()
            self.renderer = None


def _stable_program_cache():
    """A pyrender ShaderProgramCache keyed without the context pointer (see header)."""
    from pyrender.shader_program import ShaderProgram, ShaderProgramCache

    class _StableProgramCache(ShaderProgramCache):
        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            defines = defines or {}
            key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted(defines.items())))
            if key not in self._program_cache:
                vs, fs, gs = (None if fn is None else os.path.join(self.shader_dir, fn)
                              for fn in (vertex_shader, fragment_shader, geometry_shader))  # fmt: skip
                self._program_cache[key] = ShaderProgram(
                    vertex_shader=vs, fragment_shader=fs, geometry_shader=gs, defines=defines
                )
            return self._program_cache[key]

    return _StableProgramCache()


_CACHE: dict[tuple[str, int, int], Context] = {}


def context(backend: str, width: int, height: int) -> Context:
    """A cached context: creating one costs ~15 ms, importing pyrender ~1.3 s."""
    resolved = choose(backend)
    key = (resolved, width, height)
    if key not in _CACHE:
        _CACHE[key] = Context(resolved, width, height)
    return _CACHE[key]
