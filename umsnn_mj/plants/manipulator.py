"""The two-link underactuated manipulator of Sec. 4.1: parameters, analytic model, MJCF loader.

q = [q1, q2]: q1 (driven, collocated) from the +x axis, q2 (passive, non-collocated)
relative to link 1, as in eq (50):

    D(q) qdd + C(q, qd) qd + G(q) + Fv qd + Fc(qd) + tau_d = [tau, 0]

Everything here is a pure function of (q, qd, params); no mujoco import except
in :func:`load_model`.

Choices where the paper is ambiguous (also in docs/deviations.md):
  * Gravity. The text says the arm moves in the horizontal plane, yet G(q)
    contains g. Default ``gravity="horizontal"``: G = 0 (MuJoCo's gravity along
    -z, normal to the arm's plane). ``gravity="printed"`` gives exactly the
    printed G (MuJoCo's gravity turned into the arm's plane, along -y).
  * Inertia. The paper gives I1 = I2 = 0.2528 kg m^2 and also says I = m l^2/12
    (= 0.375 kg m^2). Default 0.2528; ``ManipulatorParams.rod_inertia()`` gives 0.375.
  * Viscous friction fv is not given: default 0 (joint damping in MJCF).
  * The disturbance enters eq (50) on the left-hand side, so MuJoCo receives
    ``qfrc_applied = -tau_d(t)``; tau_d = [a1 sin(w t), a2 sin(w t)] with w = 1 rad/s.
  * The printed regressor Y_c is garbled (dots lost, an overall minus sign).
    :func:`regressor_c` is derived so that Y_c(q, qd, rho, rho_dot) alpha_c equals
    the first row of D rho_dot + C rho + G (eq 22); friction stays outside Y_c,
    because alpha (Sec. 4.1) has no friction parameter.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from umsnn_mj.errors import ConfigError

GravityMode = Literal["horizontal", "printed"]
GRAVITY_MODES = ("horizontal", "printed")

MJCF_FILE = "manipulator.xml"
JOINTS = ("shoulder", "elbow")  # collocated first, then non-collocated
ACTUATOR = "shoulder"


@dataclass(frozen=True)
class ManipulatorParams:
    """Physical parameters of the arm (paper, Sec. 4.1). SI units."""

    m1: float = 2.0  # kg, mass of link 1
    m2: float = 2.0  # kg, mass of link 2
    l1: float = 1.5  # m, length of link 1
    l2: float = 1.5  # m, length of link 2 (enters only the drawing)
    lc1: float = 0.75  # m, joint 1 to COM of link 1
    lc2: float = 0.75  # m, joint 2 to COM of link 2
    I1: float = 0.2528  # kg m^2, link 1 inertia about its COM (axis normal to the plane)
    I2: float = 0.2528  # kg m^2, link 2 inertia about its COM
    fv1: float = 0.0  # N m s/rad, viscous friction, joint 1 (not in the paper)
    fv2: float = 0.0  # N m s/rad, viscous friction, joint 2 (not in the paper)
    c1: float = 0.02  # N m, Coulomb friction, joint 1
    c2: float = 0.02  # N m, Coulomb friction, joint 2
    g: float = 9.81  # m/s^2
    gravity: GravityMode = "horizontal"  # "horizontal": G = 0; "printed": the paper's G(q)
    a1: float = 0.2  # N m, matched disturbance amplitude (joint 1)
    a2: float = 0.2  # N m, mismatched disturbance amplitude (joint 2)
    dist_freq: float = 1.0  # rad/s, disturbance frequency (paper: sin(t))

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2", "g"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"params.{name} = {v!r}: must be a finite number > 0")
        for name in ("fv1", "fv2", "c1", "c2"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"params.{name} = {v!r}: must be a finite number >= 0")
        for name in ("a1", "a2", "dist_freq"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(f"params.{name} must be finite")
        if self.gravity not in GRAVITY_MODES:
            raise ConfigError(f"params.gravity = {self.gravity!r}: allowed {', '.join(GRAVITY_MODES)}")

    @classmethod
    def rod_inertia(cls, **kw) -> ManipulatorParams:
        """The paper's other reading: I_i = m_i l_i^2 / 12 (= 0.375 kg m^2)."""
        base = cls(**kw)
        return dataclasses.replace(base, I1=base.m1 * base.l1**2 / 12.0, I2=base.m2 * base.l2**2 / 12.0)

    @property
    def g_eff(self) -> float:
        """Gravity acting in the arm's plane: 0 for the horizontal plane, g as printed."""
        return self.g if self.gravity == "printed" else 0.0

    def alpha(self) -> np.ndarray:
        """The paper's parameter vector alpha (Sec. 4.1), shape (5,)."""
        return np.array(
            [
                self.m2 * (self.l1**2 + self.lc2**2) + self.m1 * self.lc1**2 + self.I1 + self.I2,
                self.m2 * self.lc2 * self.l1,
                self.I2 + self.m2 * self.lc2**2,
                self.m2 * self.l1 + self.m1 * self.lc1,
                self.m2 * self.lc2,
            ]
        )


def mass_matrix(q, p: ManipulatorParams) -> np.ndarray:
    """D(q) of eq (50)."""
    a = p.alpha()
    c2 = np.cos(q[1])
    d11 = a[0] + 2.0 * a[1] * c2
    d12 = a[1] * c2 + a[2]
    return np.array([[d11, d12], [d12, a[2]]])


def coriolis_matrix(q, qd, p: ManipulatorParams) -> np.ndarray:
    """C(q, qd) of eq (50) (the Christoffel form: D_dot - 2C is skew)."""
    h = p.m2 * p.lc2 * p.l1 * np.sin(q[1])
    return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


def gravity(q, p: ManipulatorParams) -> np.ndarray:
    """G(q) of eq (50); zero in the default horizontal plane."""
    g = p.g_eff
    g12 = p.m2 * p.lc2 * g * np.cos(q[0] + q[1])
    return np.array([(p.m2 * p.l1 + p.m1 * p.lc1) * g * np.cos(q[0]) + g12, g12])


def bias(q, qd, p: ManipulatorParams) -> np.ndarray:
    """C(q, qd) qd + G(q): what MuJoCo calls qfrc_bias."""
    return coriolis_matrix(q, qd, p) @ np.asarray(qd, dtype=float) + gravity(q, p)


def friction(qd, p: ManipulatorParams) -> np.ndarray:
    """Fv qd + Fc(qd) of eq (50): viscous plus Coulomb c_i sgn(qd_i)."""
    return np.array([p.fv1 * qd[0] + p.c1 * np.sign(qd[0]), p.fv2 * qd[1] + p.c2 * np.sign(qd[1])])


def disturbance(t: float, p: ManipulatorParams) -> np.ndarray:
    """tau_d(t) = [a1 sin(w t), a2 sin(w t)]: matched (joint 1), mismatched (joint 2)."""
    s = np.sin(p.dist_freq * t)
    return np.array([p.a1 * s, p.a2 * s])


def forward_dynamics(
    q, qd, tau: float, t: float, p: ManipulatorParams, *, with_friction=True, with_disturbance=True
) -> np.ndarray:
    """qdd from eq (50) with tau on joint 1. Friction as c sgn(qd) (zero at rest)."""
    rhs = np.array([tau, 0.0]) - bias(q, qd, p)
    if with_friction:
        rhs -= friction(qd, p)
    if with_disturbance:
        rhs -= disturbance(t, p)
    return np.linalg.solve(mass_matrix(q, p), rhs)


@numba.njit(cache=True, nogil=True)
def regressor_c_into(q, qd, rho, rho_dot, g, Y):
    """Collocated regressor Y_c (Sec. 4.1, corrected) into Y (5,).

    Y_c(q, qd, rho, rho_dot) @ alpha = [D rho_dot + C rho + G]_1, the first row
    of eq (22) with the dots the typesetting lost. ``g`` is the in-plane gravity
    the controller assumes (0 for the horizontal plane). The one definition: the
    readable and the compiled law both call it.
    """
    s2 = np.sin(q[1])
    c2 = np.cos(q[1])
    Y[0] = rho_dot[0]
    Y[1] = 2.0 * c2 * rho_dot[0] + c2 * rho_dot[1] - s2 * qd[1] * rho[0] - s2 * (qd[0] + qd[1]) * rho[1]
    Y[2] = rho_dot[1]
    Y[3] = g * np.cos(q[0])
    Y[4] = g * np.cos(q[0] + q[1])


def regressor_c(q, qd, rho, rho_dot, g: float) -> np.ndarray:
    """Y_c of :func:`regressor_c_into`, shape (5,)."""
    Y = np.empty(5)
    regressor_c_into(
        np.asarray(q, dtype=float),
        np.asarray(qd, dtype=float),
        np.asarray(rho, dtype=float),
        np.asarray(rho_dot, dtype=float),
        float(g),
        Y,
    )
    return Y


def pack_params(p: ManipulatorParams) -> np.ndarray:
    """The parameters as the compiled functions read them (:func:`chi_packed`, :func:`terms`)."""
    return np.array(
        [p.m1, p.m2, p.l1, p.lc1, p.lc2, p.I1, p.I2, p.fv1, p.fv2, p.c1, p.c2, p.g_eff, p.a1, p.a2, p.dist_freq]
    )


@numba.njit(cache=True, nogil=True)
def chi_packed(q, qd, rho, rho_dot, pk):
    """chi(z) of eq (22), the passive row of D rho_dot + C rho + G + F, on packed parameters
    (tests/test_plants.py checks it against mass_matrix, coriolis_matrix, gravity, friction)."""
    m2, l1, lc2, I2, fv2, c2, g = pk[1], pk[2], pk[4], pk[6], pk[8], pk[10], pk[11]
    a2 = m2 * lc2 * l1
    a3 = I2 + m2 * lc2 * lc2
    d21 = a2 * np.cos(q[1]) + a3
    h = a2 * np.sin(q[1])
    return (
        d21 * rho_dot[0]
        + a3 * rho_dot[1]
        + h * qd[0] * rho[0]
        + m2 * lc2 * g * np.cos(q[0] + q[1])
        + fv2 * qd[1]
        + c2 * np.sign(qd[1])
    )


def chi(q, qd, rho, rho_dot, p: ManipulatorParams) -> np.ndarray:
    """chi(z) of eq (22), shape (1,): computed from the true model, for diagnosis only (the
    /nn log topic)."""
    f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    return np.array([chi_packed(f(q), f(qd), f(rho), f(rho_dot), pack_params(p))])


@numba.njit(cache=True, nogil=True)
def coulomb_passive(pk):
    """The Coulomb friction magnitude on the passive row, as :func:`terms` carries it."""
    return pk[10]  # c2


@numba.njit(cache=True, nogil=True)
def terms(q, qd, pk, out):
    """D (out[0:4]: d11, d12, d21, d22) and h = C qdot + G + F(qdot) (out[4:6]) on packed
    parameters, for laws that use the nominal model (tests/test_plants.py checks them against
    mass_matrix, bias and friction)."""
    m1, m2, l1, lc1, lc2, I1, I2, fv1, fv2, c1, c2, g = (
        pk[0],
        pk[1],
        pk[2],
        pk[3],
        pk[4],
        pk[5],
        pk[6],
        pk[7],
        pk[8],
        pk[9],
        pk[10],
        pk[11],
    )
    a0 = m2 * (l1 * l1 + lc2 * lc2) + m1 * lc1 * lc1 + I1 + I2
    a1 = m2 * lc2 * l1
    a2 = I2 + m2 * lc2 * lc2
    c = np.cos(q[1])
    out[0] = a0 + 2.0 * a1 * c
    out[1] = a1 * c + a2
    out[2] = out[1]
    out[3] = a2
    hh = m2 * lc2 * l1 * np.sin(q[1])
    g12 = m2 * lc2 * g * np.cos(q[0] + q[1])
    out[4] = (
        (-hh * qd[1]) * qd[0]
        + (-hh * (qd[0] + qd[1])) * qd[1]
        + (m2 * l1 + m1 * lc1) * g * np.cos(q[0])
        + g12
        + fv1 * qd[0]
        + c1 * np.sign(qd[0])
    )
    out[5] = (hh * qd[0]) * qd[0] + g12 + fv2 * qd[1] + c2 * np.sign(qd[1])


def passive_reference_accel(
    q1d,
    q1d_dot,
    q1d_ddot,
    q2d,
    q2d_dot,
    t,
    p: ManipulatorParams,
    *,
    with_friction: bool,
    with_disturbance: bool,
    friction_eps: float = 0.0,
) -> float:
    """q2d_ddot from the constraint eq (51): the passive row of eq (50) along the reference,

        D21 q1d_ddot + D22 q2d_ddot + C21 q1d_dot + G2 [+ fv2 q2d_dot + c2 sgn(q2d_dot)] [+ tau_d2] = 0.

    With ``friction_eps`` > 0 the Coulomb term is c2 tanh(q2d_dot / friction_eps) instead of
    c2 sgn(q2d_dot). Scalar arithmetic (it runs once per reference sample and RK4 stage).
    """
    a2 = p.m2 * p.lc2 * p.l1
    a3 = p.I2 + p.m2 * p.lc2**2
    rest = (
        (a2 * math.cos(q2d) + a3) * q1d_ddot
        + a2 * math.sin(q2d) * q1d_dot * q1d_dot
        + p.m2 * p.lc2 * p.g_eff * math.cos(q1d + q2d)
    )
    if with_friction:
        if friction_eps > 0:
            rest += p.fv2 * q2d_dot + p.c2 * math.tanh(q2d_dot / friction_eps)
        else:
            rest += p.fv2 * q2d_dot + p.c2 * (q2d_dot > 0) - p.c2 * (q2d_dot < 0)
    if with_disturbance:
        rest += p.a2 * math.sin(p.dist_freq * t)
    return -rest / a3


def load_model(
    p: ManipulatorParams | None = None,
    *,
    path=None,
    timestep: float | None = None,
    integrator: str | None = None,
    return_xml: bool = False,
    motor_limit: bool = True,
):
    """Compile the MJCF with ``p`` applied through MjSpec (masses, inertias, friction, gravity)."""
    from umsnn_mj.models import compile_spec, find, integrator_enum, load_spec, model_path

    p = p or ManipulatorParams()
    path = path or model_path(MJCF_FILE)
    spec = load_spec(path)
    links = tuple(find(spec.body, n, "body", path) for n in ("link1", "link2"))
    joints = tuple(find(spec.joint, n, "joint", path) for n in JOINTS)
    for body, m, lc, inertia in ((links[0], p.m1, p.lc1, p.I1), (links[1], p.m2, p.lc2, p.I2)):
        body.mass = m
        body.ipos = [lc, 0.0, 0.0]
        body.inertia = [body.inertia[0], inertia, inertia]
    links[1].pos = [p.l1, 0.0, 0.0]
    for joint, fv, c in ((joints[0], p.fv1, p.c1), (joints[1], p.fv2, p.c2)):
        joint.damping = [fv, 0.0, 0.0]
        joint.frictionloss = c
    spec.option.gravity = [0.0, -p.g, 0.0] if p.gravity == "printed" else [0.0, 0.0, -p.g]
    if timestep is not None:
        spec.option.timestep = timestep
    if integrator is not None:
        spec.option.integrator = integrator_enum(integrator)
    if not motor_limit:  # the paper's unlimited motor: MuJoCo does not clamp ctrl to ctrlrange
        import mujoco

        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    model = compile_spec(spec, path)
    return (model, spec.to_xml()) if return_xml else model
