"""Pick a headless OpenGL backend for MuJoCo before ``mujoco`` is imported.

MuJoCo's Python bindings read ``MUJOCO_GL`` once, when ``mujoco`` is first
imported, and bind ``GLContext`` to EGL, OSMesa or GLFW accordingly. So
:func:`select_backend` must run first: the CLI calls it before any command that
renders, and :mod:`umsnn_mj.viz.video` calls it before its lazy ``import mujoco``.

Order: an existing ``MUJOCO_GL`` is respected as is; otherwise EGL, then OSMesa.
A candidate counts only if its shared library is present (a ``ctypes`` load,
microseconds) and, with ``probe=True``, a 1x1 context can really be made in a
subprocess (about 0.3 s, once per process: the choice is written to
``MUJOCO_GL`` so child processes inherit it). Where nothing works,
:class:`GLBackendError` says in one line what to install.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import platform
import subprocess
import sys

from umsnn_mj.errors import UmsnnError

CANDIDATES = ("egl", "osmesa")

# Shared libraries each backend loads (Debian/Ubuntu package in the hint below).
_LIBRARIES = {
    "egl": ("libEGL.so.1", "libEGL.so"),
    "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"),
}

INSTALL_HINT = (
    "no headless OpenGL: install libegl1 or libosmesa6 (Debian/Ubuntu: apt-get install "
    "libegl1 libosmesa6; Fedora: mesa-libEGL mesa-libOSMesa), or set MUJOCO_GL"
)

_PROBE_CODE = "import mujoco\nctx = mujoco.GLContext(1, 1)\nctx.make_current()\nctx.free()\n"

_chosen: str | None = None


class GLBackendError(UmsnnError):
    """No OpenGL backend can render offscreen on this machine."""


def _library_present(name: str) -> bool:
    for lib in _LIBRARIES[name]:
        try:
            ctypes.CDLL(lib)
            return True
        except OSError:
            continue
    return False


def _probe(name: str, timeout: float = 60.0) -> bool:
    """True if a subprocess with ``MUJOCO_GL=name`` can create and make current a GL context."""
    env = dict(os.environ, MUJOCO_GL=name)
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        res = subprocess.run(
            [sys.executable, "-c", _PROBE_CODE],
            env=env,
            timeout=timeout,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0


def _rebind(name: str) -> None:
    """``mujoco`` was imported before a backend was chosen: point its GLContext at ``name``.

    ``mujoco.Renderer`` looks ``GLContext`` up in ``mujoco.rendering.classic.gl_context``
    each time it is constructed, so rebinding there (and ``mujoco.GLContext``) is enough.
    """
    import mujoco  # already imported

    if name == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # older layouts
        from mujoco import gl_context  # type: ignore[no-redef]
    gl_context.GLContext = GLContext
    mujoco.GLContext = GLContext


def select_backend(*, probe: bool = True) -> str:
    """Choose ``MUJOCO_GL`` (respecting one already set) and return it, e.g. ``"egl"``.

    Call before ``import mujoco``. Raises :class:`GLBackendError` (one line, naming
    what to install) when neither EGL nor OSMesa works. On macOS and Windows the
    platform's own context (CGL / WGL through GLFW) is used and ``""`` is returned.
    """
    global _chosen
    if _chosen is not None:
        return _chosen
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    import umsnn_mj

    if env and env != umsnn_mj._gl_default:  # the user's choice; ours is checked below
        _chosen = env
        return env
    if platform.system() != "Linux":
        _chosen = ""
        return ""
    if importlib.util.find_spec("OpenGL") is None:
        raise GLBackendError("no headless OpenGL: PyOpenGL is missing (pip install PyOpenGL)")
    for name in CANDIDATES:
        if not _library_present(name):
            continue
        if probe and not _probe(name):
            continue
        os.environ["MUJOCO_GL"] = name
        if "mujoco" in sys.modules:
            _rebind(name)
        _chosen = name
        return name
    raise GLBackendError(INSTALL_HINT)


def backend_available(*, probe: bool = True) -> str | None:
    """The backend :func:`select_backend` chooses if it can render, else None (for test skips).

    Unlike :func:`select_backend`, a ``MUJOCO_GL`` set by the user is probed too
    (``probe=True``), so a forced backend that cannot work counts as none.
    """
    try:
        name = select_backend(probe=probe)
    except GLBackendError:
        return None
    if probe and name in CANDIDATES and "mujoco" not in sys.modules and not _probe(name):
        return None
    return name


def import_mujoco():
    """``select_backend()`` then ``import mujoco``; a backend that breaks the import -> GLBackendError.

    (With ``MUJOCO_GL=osmesa`` and no libOSMesa, ``import mujoco`` itself fails
    inside PyOpenGL with an AttributeError.)
    """
    backend = select_backend()
    try:
        import mujoco
    except Exception as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise GLBackendError(
            f"import mujoco failed with MUJOCO_GL={backend!r} ({type(exc).__name__}: {first}); " + INSTALL_HINT
        ) from None
    return mujoco


def make_renderer(model, *, height: int, width: int):
    """``mujoco.Renderer(model, height, width)`` with GL failures turned into GLBackendError."""
    backend = select_backend()
    mujoco = import_mujoco()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except ValueError:
        raise  # size larger than the offscreen buffer: a caller bug, keep mujoco's message
    except Exception as exc:  # ImportError / RuntimeError / GLError from the backend
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        if "framebuffer is not complete" in first.lower():  # the GL works; the size does not
            raise UmsnnError(
                f"a {width} x {height} frame is larger than this OpenGL's offscreen framebuffer "
                f"allows ({first}); use a smaller --width/--height (e.g. 1920 x 1080)"
            ) from None
        raise GLBackendError(
            f"cannot create an OpenGL context with MUJOCO_GL={backend or 'default'!r} ({first}); " + INSTALL_HINT
        ) from None
