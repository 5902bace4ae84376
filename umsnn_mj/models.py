"""Where the MJCF files live, from any working directory and any install.

In a wheel the top-level ``models/`` folder is shipped as ``umsnn_mj/models``
(see ``pyproject.toml``); in an editable install or a source checkout it is
found beside the package.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from umsnn_mj.errors import ModelError

_PKG = Path(__file__).resolve().parent
_CANDIDATES = (_PKG / "models", _PKG.parent / "models")


def models_dir() -> Path:
    """The folder that holds the shipped MJCF files."""
    for cand in _CANDIDATES:
        if (cand / "manipulator.xml").is_file():
            return cand
    raise ModelError("MJCF folder not found: looked in " + ", ".join(str(c) for c in _CANDIDATES))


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


def integrator_enum(name: str) -> mujoco.mjtIntegrator:
    """MuJoCo's integrator enum from its lower-case name."""
    from umsnn_mj.errors import ConfigError

    table = dict(
        zip(
            INTEGRATORS,
            (
                mujoco.mjtIntegrator.mjINT_EULER,
                mujoco.mjtIntegrator.mjINT_RK4,
                mujoco.mjtIntegrator.mjINT_IMPLICIT,
                mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
            ),
        )
    )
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


def load_user_model(path, *, timestep=None, integrator=None, motor_limit=True, return_xml=False):
    """A user's MJCF compiled as written, but for the run's sim options (timestep, integrator,
    the motor limit's clamp switch)."""
    spec = load_spec(path)
    if timestep is not None:
        spec.option.timestep = timestep
    if integrator is not None:
        spec.option.integrator = integrator_enum(integrator)
    if not motor_limit:
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    model = compile_spec(spec, path)
    return (model, spec.to_xml()) if return_xml else model


def overwritten_values(before: mujoco.MjModel, after: mujoco.MjModel) -> list[str]:
    """'<element> <field> <old> -> <new>' for every mass, centre of mass, inertia, body position,
    damping, friction loss and the gravity that differ between two compilations of one MJCF."""
    out = []

    def name(kind, i):
        return mujoco.mj_id2name(before, kind, i) or f"#{i}"

    fields = (
        ("body_mass", mujoco.mjtObj.mjOBJ_BODY, "mass"),
        ("body_ipos", mujoco.mjtObj.mjOBJ_BODY, "ipos"),
        ("body_inertia", mujoco.mjtObj.mjOBJ_BODY, "inertia"),
        ("body_pos", mujoco.mjtObj.mjOBJ_BODY, "pos"),
        ("dof_damping", mujoco.mjtObj.mjOBJ_DOF, "damping"),
        ("dof_frictionloss", mujoco.mjtObj.mjOBJ_DOF, "frictionloss"),
    )
    for attr, kind, label in fields:
        a, b = getattr(before, attr), getattr(after, attr)
        if a.shape != b.shape:
            continue
        for i in range(len(a)):
            if not np.allclose(a[i], b[i], rtol=1e-12, atol=0.0):
                if kind == mujoco.mjtObj.mjOBJ_DOF:
                    label_i = mujoco.mj_id2name(before, mujoco.mjtObj.mjOBJ_JOINT, int(before.dof_jntid[i])) or f"#{i}"
                else:
                    label_i = name(kind, i)
                out.append(f"{label_i} {label} {_fmt(a[i])} -> {_fmt(b[i])}")
    if not np.allclose(before.opt.gravity, after.opt.gravity):
        out.append(f"gravity {_fmt(before.opt.gravity)} -> {_fmt(after.opt.gravity)}")
    return out


def _fmt(x) -> str:
    x = np.atleast_1d(x)
    return f"{x[0]:.6g}" if len(x) == 1 else "(" + ", ".join(f"{v:.6g}" for v in x) + ")"


def check_plant_model(model: mujoco.MjModel, plant, where) -> None:
    """The model has the plant's two joints (a hinge where the paper's q is an angle, a slide
    where it is a length) and its actuator; one ModelError line naming what is missing."""
    from umsnn_mj.errors import ModelError

    for jname, unit in zip(plant.joints, plant.units):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)
        if jid < 0:
            raise ModelError(
                f"{where}: no joint named {jname!r} (plant {plant.name} needs joints "
                f"{', '.join(plant.joints)} and actuator {plant.actuator!r})"
            )
        want = mujoco.mjtJoint.mjJNT_HINGE if unit == "rad" else mujoco.mjtJoint.mjJNT_SLIDE
        if model.jnt_type[jid] != want:
            raise ModelError(
                f"{where}: joint {jname!r} must be a {'hinge' if unit == 'rad' else 'slide'} (plant {plant.name})"
            )
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, plant.actuator) < 0:
        raise ModelError(
            f"{where}: no actuator named {plant.actuator!r} (plant {plant.name}): add "
            f'<motor name="{plant.actuator}" joint="{plant.joints[0]}"/> to <actuator>'
        )
    if model.nu != 1:
        raise ModelError(f"{where}: {model.nu} actuators; plant {plant.name} drives one, {plant.actuator!r}")


def extra_joints(model: mujoco.MjModel, plant) -> list[str]:
    """Joints of the model beyond the plant's two (they would be neither controlled nor logged)."""
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or "(unnamed)" for j in range(model.njnt)]
    return [n for n in names if n not in plant.joints]


def file_timestep(path) -> float | None:
    """The timestep an MJCF file sets itself (None: it sets none, or ElementTree cannot read it)."""
    import xml.etree.ElementTree as ET

    try:
        steps = [o.get("timestep") for o in ET.parse(path).getroot().iter("option") if o.get("timestep") is not None]
        return float(steps[-1]) if steps else None
    except (ET.ParseError, OSError, ValueError):
        return None


def check_user_model(model: mujoco.MjModel, plant, path, timestep: float) -> None:
    """A user's MJCF that the run would otherwise misread or change silently is refused in one
    line: the plant's joints and actuator (:func:`check_plant_model`), a joint the plant does not
    have (neither controlled nor logged), a timestep other than the run's."""
    import math

    from umsnn_mj.errors import ConfigError

    check_plant_model(model, plant, f"MJCF {path}")
    extra = extra_joints(model, plant)
    if extra:
        raise ModelError(
            f"MJCF {path} has joints the {plant.name} plant does not have "
            f"({', '.join(extra)}): they would be neither controlled nor logged; remove them"
        )
    dt = file_timestep(path)
    if dt is not None and not math.isclose(dt, timestep, rel_tol=1e-9):
        raise ConfigError(
            f"MJCF {path} sets timestep {dt:g} s but the run uses sim.timestep = "
            f"{timestep:g} s: make them agree (--set sim.timestep={dt:g}, or edit the MJCF)"
        )
