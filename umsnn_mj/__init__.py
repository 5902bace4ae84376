"""umsnn-mj: the adaptive NN tracking controller for underactuated systems, in MuJoCo.

Reproduces "Adaptive neural network tracking control for underactuated systems
with matched and mismatched disturbances" (Nonlinear Dynamics, 2019) on two
MJCF plants: a two-link arm with a passive elbow (Sec. 4.1) and a
pendulum-driven cart on a floor with Coulomb friction (Sec. 4.2).
"""

__version__ = "0.2.0"
_gl_default = None  # the MUJOCO_GL value set by _default_gl (None: the user's own, or unset)


def _default_gl() -> None:
    """Headless OpenGL by default: MuJoCo and dm_control read MUJOCO_GL once, at import,
    so it is set here, before either is imported: EGL, else OSMesa where EGL is missing.
    An existing MUJOCO_GL is kept; :func:`umsnn_mj.viz.gl.select_backend` does the full
    check (and the one-line error naming what to install) when something renders."""
    import os
    import sys

    if "MUJOCO_GL" in os.environ or not sys.platform.startswith("linux") or "mujoco" in sys.modules:
        return
    from umsnn_mj.viz.gl import CANDIDATES, _library_present

    for name in CANDIDATES:
        if _library_present(name):
            global _gl_default
            os.environ["MUJOCO_GL"] = _gl_default = name
            return


_default_gl()

# The public face, imported on first use (``import umsnn_mj`` stays light for the CLI):
# simulate (the Python API), Controller and Reference (the law interface), check_controller
# (is my law consistent?), resolve_law (the law registry), NominalModel, get_plant, read_log.
_PUBLIC = {
    "simulate": "umsnn_mj.api",
    "Result": "umsnn_mj.api",
    "make_config": "umsnn_mj.api",
    "Controller": "umsnn_mj.control.base",
    "Reference": "umsnn_mj.control.base",
    "check_controller": "umsnn_mj.control.base",
    "resolve_law": "umsnn_mj.control.registry",
    "NominalModel": "umsnn_mj.plants",
    "get_plant": "umsnn_mj.plants",
    "read_log": "umsnn_mj.log",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    if name in _PUBLIC:
        import importlib

        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'umsnn_mj' has no attribute {name!r}")
