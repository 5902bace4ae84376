"""Where the MJCF files live, from any working directory and any install.

In a wheel the top-level ``models/`` folder is shipped as ``umsnn_mj/models``
(see ``pyproject.toml``); in an editable install or a source checkout it is
found beside the package.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from umsnn_mj.errors import ModelError

_PKG = Path(__file__).resolve().parent
_CANDIDATES = (_PKG / "models", _PKG.parent / "models")


def models_dir() -> Path:
    """The folder that holds the shipped MJCF files."""
    for cand in _CANDIDATES:
        if (cand / "manipulator.xml").is_file():
            return cand
    raise ModelError(
        "MJCF folder not found: looked in " + ", ".join(str(c) for c in _CANDIDATES)
    )


def model_path(filename: str) -> Path:
    """Path of one shipped MJCF file, e.g. ``model_path("manipulator.xml")``."""
    path = models_dir() / filename
    if not path.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    return path


def load_spec(path: str | Path) -> mujoco.MjSpec:
    """Parse an MJCF file into an MjSpec, turning parse errors into a one-line ModelError."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"MJCF file not found: {path}")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"malformed MJCF {path}: {first}") from None


def compile_spec(spec: mujoco.MjSpec, path: str | Path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"MJCF {path} does not compile: {first}") from None


INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")


def integrator_enum(name: str) -> "mujoco.mjtIntegrator":
    """MuJoCo's integrator enum from its lower-case name."""
    from umsnn_mj.errors import ConfigError

    table = dict(zip(INTEGRATORS, (
        mujoco.mjtIntegrator.mjINT_EULER,
        mujoco.mjtIntegrator.mjINT_RK4,
        mujoco.mjtIntegrator.mjINT_IMPLICIT,
        mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    )))
    try:
        return table[name.lower()]
    except KeyError:
        raise ConfigError(f"integrator {name!r}: allowed {', '.join(INTEGRATORS)}") from None


def find(spec_get, name: str, kind: str, path) -> object:
    """``spec.body(name)`` etc., raising a one-line ModelError when the element is missing."""
    try:
        el = spec_get(name)
    except Exception:
        el = None
    if el is None:
        raise ModelError(f"MJCF {path}: no {kind} named {name!r}")
    return el
