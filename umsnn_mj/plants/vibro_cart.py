"""The pendulum-driven (vibro-driven) cart of Sec. 4.2: parameters, analytic model, MJCF loader.

q = [theta, x]: theta (driven, collocated) is the pendulum angle from the upward
vertical, x (passive, non-collocated) the cart position. Eq (52):

    D(q) qdd + C(q, qd) qd + K q + G(q) + F + tau_d = [tau, 0]

    D = [[m l^2, -m l cos(theta)], [-m l cos(theta), M + m]]
    C = [[0, 0], [m l sin(theta) theta_dot, 0]]
    K = diag(k, 0),  G = [-m g l sin(theta), 0],  F = [c theta_dot, f]

Choices where the paper is ambiguous (also in docs/deviations.md):
  * The cart friction f. The paper gives "mu = 0.01 N/ms" (a viscous unit) but
    the cart moves by stick-slip, which needs dry friction. Default: Coulomb
    friction with coefficient mu = 0.01 through real floor contact in MuJoCo
    (normal force N(t) varies with the pendulum's motion). ``friction_model=
    "coulomb"`` selects the variant MJCF with a constant Coulomb force
    mu (M + m) g, which the analytic model here reproduces exactly. A viscous
    cart friction ``fv_cart`` (N s/m, default 0) is available as well.
  * k and c are not given: default 0 (hinge stiffness and damping in MJCF).
  * The disturbance enters eq (52) on the left-hand side: MuJoCo receives
    ``qfrc_applied = -tau_d(t)``, tau_d = [a1 sin(w t), a2 sin(w t)].
  * The paper gives no alpha for the cart. We take alpha_c = [m l^2, m l, k, c]
    and Y_c = [rho_dot_th, -cos(theta) rho_dot_x - g sin(theta), theta, theta_dot],
    so that Y_c alpha_c = [D rho_dot + C rho + G + K q + c theta_dot]_1 (eq 22).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from umsnn_mj.errors import ConfigError

FrictionModel = Literal["contact", "coulomb"]
FRICTION_MODELS = ("contact", "coulomb")

MJCF_FILES = {"contact": "vibro_cart.xml", "coulomb": "vibro_cart_coulomb.xml"}
JOINTS = ("pendulum", "cart_x")  # collocated first, then non-collocated
ACTUATOR = "pendulum"


@dataclass(frozen=True)
class VibroCartParams:
    """Physical parameters of the vibro-driven cart (paper, Sec. 4.2). SI units."""

    M: float = 0.5  # kg, cart mass
    m: float = 0.138  # kg, pendulum bob (point mass)
    l: float = 0.3  # m, rod length
    g: float = 9.81  # m/s^2
    mu: float = 0.01  # 1, Coulomb friction coefficient cart/floor
    k: float = 0.0  # N m/rad, hinge stiffness (not in the paper)
    c: float = 0.0  # N m s/rad, hinge damping (not in the paper)
    fv_cart: float = 0.0  # N s/m, viscous cart friction (not in the paper)
    friction_model: FrictionModel = "contact"  # "contact": floor contact; "coulomb": constant force
    a1: float = 0.2  # N m, matched disturbance amplitude (pendulum)
    a2: float = 0.2  # N, mismatched disturbance amplitude (cart)
    dist_freq: float = 1.0  # rad/s

    def __post_init__(self) -> None:
        for name in ("M", "m", "l", "g"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"params.{name} = {v!r}: must be a finite number > 0")
        for name in ("mu", "k", "c", "fv_cart"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"params.{name} = {v!r}: must be a finite number >= 0")
        for name in ("a1", "a2", "dist_freq"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(f"params.{name} must be finite")
        if self.friction_model not in FRICTION_MODELS:
            raise ConfigError(f"params.friction_model = {self.friction_model!r}: allowed {', '.join(FRICTION_MODELS)}")

    @property
    def coulomb_force(self) -> float:
        """The constant Coulomb force of the ``coulomb`` variant: mu (M + m) g, in N."""
        return self.mu * (self.M + self.m) * self.g

    def alpha(self) -> np.ndarray:
        """Our collocated parameter vector alpha_c = [m l^2, m l, k, c]."""
        return np.array([self.m * self.l**2, self.m * self.l, self.k, self.c])


def mass_matrix(q, p: VibroCartParams) -> np.ndarray:
    """D(q) of eq (52)."""
    off = -p.m * p.l * np.cos(q[0])
    return np.array([[p.m * p.l**2, off], [off, p.M + p.m]])


def coriolis_matrix(q, qd, p: VibroCartParams) -> np.ndarray:
    """C(q, qd) of eq (52)."""
    return np.array([[0.0, 0.0], [p.m * p.l * np.sin(q[0]) * qd[0], 0.0]])


def gravity(q, p: VibroCartParams) -> np.ndarray:
    """G(q) of eq (52), theta from the upward vertical."""
    return np.array([-p.m * p.g * p.l * np.sin(q[0]), 0.0])


def stiffness(q, p: VibroCartParams) -> np.ndarray:
    """K q of eq (52)."""
    return np.array([p.k * q[0], 0.0])


def bias(q, qd, p: VibroCartParams) -> np.ndarray:
    """C(q, qd) qd + G(q): what MuJoCo calls qfrc_bias (stiffness is passive force there)."""
    return coriolis_matrix(q, qd, p) @ np.asarray(qd, dtype=float) + gravity(q, p)


def friction(qd, p: VibroCartParams, *, coulomb: bool = True) -> np.ndarray:
    """F of eq (52): [c theta_dot, fv_cart x_dot + mu (M + m) g sgn(x_dot)].

    The Coulomb part uses the static normal force (the ``coulomb`` variant);
    the contact model's mu N(t) with stiction, under a prescribed theta(t), is
    :mod:`umsnn_mj.plants.stick_slip` (x_d and the cross-check).
    """
    f = p.fv_cart * qd[1] + (p.coulomb_force * np.sign(qd[1]) if coulomb else 0.0)
    return np.array([p.c * qd[0], f])


def disturbance(t: float, p: VibroCartParams) -> np.ndarray:
    """tau_d(t) = [a1 sin(w t), a2 sin(w t)]: matched (pendulum), mismatched (cart)."""
    s = np.sin(p.dist_freq * t)
    return np.array([p.a1 * s, p.a2 * s])


def forward_dynamics(
    q, qd, tau: float, t: float, p: VibroCartParams, *, with_friction=True, with_disturbance=True
) -> np.ndarray:
    """qdd from eq (52) with tau on the pendulum and the constant-force Coulomb friction."""
    rhs = np.array([tau, 0.0]) - bias(q, qd, p) - stiffness(q, p)
    if with_friction:
        rhs -= friction(qd, p)
    if with_disturbance:
        rhs -= disturbance(t, p)
    return np.linalg.solve(mass_matrix(q, p), rhs)


def normal_force(theta, theta_dot, theta_ddot, p: VibroCartParams) -> float:
    """Floor normal force on the cart: (M + m) g plus the bob's vertical inertial force.

    The bob sits at height l cos(theta) above the hinge, so
    N = (M + m) g - m l (sin(theta) theta_ddot + cos(theta) theta_dot^2).
    """
    return (p.M + p.m) * p.g - p.m * p.l * (np.sin(theta) * theta_ddot + np.cos(theta) * theta_dot**2)


def drive_force(theta, theta_dot, theta_ddot, p: VibroCartParams) -> float:
    """Horizontal force the moving pendulum exerts on the cart (cart row of eq 52, moved right).

    (M + m) x_ddot = P - f - tau_dn with P = m l (cos(theta) theta_ddot - sin(theta) theta_dot^2).
    """
    return p.m * p.l * (np.cos(theta) * theta_ddot - np.sin(theta) * theta_dot**2)


@numba.njit(cache=True, nogil=True)
def regressor_c_into(q, qd, rho, rho_dot, g, Y):
    """Collocated regressor Y_c for alpha_c = [m l^2, m l, k, c] into Y (4,).

    Y_c @ alpha_c = [D rho_dot + C rho + G]_1 + k theta + c theta_dot. The one definition: the
    readable and the compiled law both call it.
    """
    Y[0] = rho_dot[0]
    Y[1] = -np.cos(q[0]) * rho_dot[1] - g * np.sin(q[0])
    Y[2] = q[0]
    Y[3] = qd[0]


def regressor_c(q, qd, rho, rho_dot, g: float) -> np.ndarray:
    """Y_c of :func:`regressor_c_into`, shape (4,)."""
    Y = np.empty(4)
    regressor_c_into(
        np.asarray(q, dtype=float),
        np.asarray(qd, dtype=float),
        np.asarray(rho, dtype=float),
        np.asarray(rho_dot, dtype=float),
        float(g),
        Y,
    )
    return Y


def pack_params(p: VibroCartParams) -> np.ndarray:
    """The parameters as the compiled functions read them (:func:`chi_packed`, :func:`terms`)."""
    return np.array([p.M, p.m, p.l, p.g, p.mu, p.k, p.c, p.fv_cart, p.a1, p.a2, p.dist_freq])


@numba.njit(cache=True, nogil=True)
def chi_packed(q, qd, rho, rho_dot, pk):
    """chi(z) of eq (22), the cart row of D rho_dot + C rho + F, on packed parameters (the
    static-normal-force Coulomb term; tests/test_plants.py checks it against the matrices)."""
    M, m, l, g, mu, fv = pk[0], pk[1], pk[2], pk[3], pk[4], pk[7]
    return (
        -m * l * np.cos(q[0]) * rho_dot[0]
        + (M + m) * rho_dot[1]
        + m * l * np.sin(q[0]) * qd[0] * rho[0]
        + fv * qd[1]
        + mu * (M + m) * g * np.sign(qd[1])
    )


def chi(q, qd, rho, rho_dot, p: VibroCartParams) -> np.ndarray:
    """chi(z) of eq (22) (true model), shape (1,); for diagnosis only (the /nn log topic)."""
    f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
    return np.array([chi_packed(f(q), f(qd), f(rho), f(rho_dot), pack_params(p))])


@numba.njit(cache=True, nogil=True)
def coulomb_passive(pk):
    """The Coulomb friction magnitude on the passive row, as :func:`terms` carries it."""
    return pk[4] * (pk[0] + pk[1]) * pk[3]  # mu (M + m) g


@numba.njit(cache=True, nogil=True)
def terms(q, qd, pk, out):
    """D (out[0:4]) and h = C qdot + G + K q + F(qdot) (out[4:6]) on packed parameters, for
    laws that use the nominal model (checked against the matrices in tests/test_plants.py)."""
    M, m, l, g, mu, k, c, fv = pk[0], pk[1], pk[2], pk[3], pk[4], pk[5], pk[6], pk[7]
    off = -m * l * np.cos(q[0])
    out[0] = m * l * l
    out[1] = off
    out[2] = off
    out[3] = M + m
    out[4] = -m * g * l * np.sin(q[0]) + k * q[0] + c * qd[0]
    out[5] = (m * l * np.sin(q[0]) * qd[0]) * qd[0] + fv * qd[1] + mu * (M + m) * g * np.sign(qd[1])


# The cart's collision geometry on the floor (``load_model(contact=...)``): (geom type, [its
# pos, or fromto for the capsule, ...]) in the cart body's frame, whose origin is 0.04 m above
# the floor; every one reaches down to the box's bottom face (z = -0.04). The cart has no
# rotational joint, so where the contacts sit does not change the motion; how many there are
# changes the solver's work (4 box-plane contacts; 2 for the spheres and the capsule; 1 sphere).
CONTACT_RADIUS = 0.01  # m, the spheres' and the capsule's radius
CONTACTS = {
    "box": None,  # the visible box itself collides (its four bottom corners)
    "spheres": ("sphere", [(-0.07, 0.0, -0.03), (0.07, 0.0, -0.03)]),  # one under each end
    "capsule": ("capsule", [(-0.07, 0.0, -0.03, 0.07, 0.0, -0.03)]),  # fromto, along x
    "sphere": ("sphere", [(0.0, 0.0, -0.03)]),  # one, under the centre
}
CONTACT_GEOM = "cart_contact"  # name prefix of the added collision geoms (group 3: not drawn)


def cart_contact_geoms(model) -> list[str]:
    """Names of the cart body's geoms that collide with the floor in a compiled model."""
    import mujoco

    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cart")
    return [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def _set_contact(spec, contact: str, mu: float, path) -> None:
    """Replace the cart's collision geometry by ``CONTACTS[contact]`` (friction mu)."""
    from umsnn_mj.models import find

    if contact not in CONTACTS:
        raise ConfigError(f"contact {contact!r}: allowed {', '.join(CONTACTS)}")
    cart = find(spec.body, "cart", "body", path)
    box = find(spec.geom, "cart", "geom", path)
    for g in list(cart.geoms):
        if g.name.startswith(CONTACT_GEOM):
            spec.delete(g)
    shape = CONTACTS[contact]
    box.contype = box.conaffinity = 1 if shape is None else 0
    if shape is None:
        return
    import mujoco

    gtype = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}
    for i, where in enumerate(shape[1]):
        g = cart.add_geom(
            name=f"{CONTACT_GEOM}{i}",
            type=gtype[shape[0]],
            mass=0.0,
            group=3,
            size=[CONTACT_RADIUS, 0.0, 0.0],
            friction=[mu, 0.005, 0.0001],
        )
        if len(where) == 6:
            g.fromto = list(where)
        else:
            g.pos = list(where)


def load_model(
    p: VibroCartParams | None = None,
    *,
    path=None,
    timestep: float | None = None,
    integrator: str | None = None,
    noslip_iterations: int | None = None,
    cone: str | None = None,
    contact: str | None = None,
    iterations: int | None = None,
    tolerance: float | None = None,
    return_xml: bool = False,
    motor_limit: bool = True,
):
    """Compile the MJCF of ``p.friction_model`` with ``p`` applied through MjSpec.

    The numerics options default to the MJCF's; ``contact`` (a key of :data:`CONTACTS`)
    replaces the cart's collision geometry, ``iterations`` / ``tolerance`` are the constraint
    solver's (contact model only for ``contact``)."""
    import mujoco

    from umsnn_mj.models import compile_spec, find, integrator_enum, load_spec, model_path

    p = p or VibroCartParams()
    path = path or model_path(MJCF_FILES[p.friction_model])
    spec = load_spec(path)
    cart = find(spec.body, "cart", "body", path)
    pend = find(spec.body, "pendulum", "body", path)
    hinge = find(spec.joint, "pendulum", "joint", path)
    slide = find(spec.joint, "cart_x", "joint", path)
    cart.mass = p.M
    pend.mass = p.m
    pend.ipos = [0.0, 0.0, p.l]
    hinge.stiffness = [p.k, 0.0, 0.0]
    hinge.damping = [p.c, 0.0, 0.0]
    slide.damping = [p.fv_cart, 0.0, 0.0]
    if p.friction_model == "coulomb":
        slide.frictionloss = p.coulomb_force
        if contact is not None:
            raise ConfigError("contact: the coulomb variant has no floor contact (it needs friction_model=contact)")
    else:
        for name in ("cart", "floor"):
            geom = find(spec.geom, name, "geom", path)
            geom.friction = [p.mu, geom.friction[1], geom.friction[2]]
        for geom in cart.geoms:  # the MJCF's own collision geoms under the cart
            if geom.name.startswith(CONTACT_GEOM):
                geom.friction = [p.mu, geom.friction[1], geom.friction[2]]
        if contact is not None:
            _set_contact(spec, contact, p.mu, path)
    for name in ("rod",):
        geom = find(spec.geom, name, "geom", path)
        geom.fromto = [0.0, 0.0, 0.0, 0.0, 0.0, p.l]
    find(spec.geom, "bob", "geom", path).pos = [0.0, 0.0, p.l]
    spec.option.gravity = [0.0, 0.0, -p.g]
    if timestep is not None:
        spec.option.timestep = timestep
    if integrator is not None:
        spec.option.integrator = integrator_enum(integrator)
    if not motor_limit:  # the paper's unlimited motor: MuJoCo does not clamp ctrl to ctrlrange
        import mujoco

        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    if noslip_iterations is not None:
        spec.option.noslip_iterations = int(noslip_iterations)
    if cone is not None:
        cones = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
        if cone not in cones:
            raise ConfigError(f"cone {cone!r}: allowed {', '.join(cones)}")
        spec.option.cone = cones[cone]
    if iterations is not None:
        if isinstance(iterations, bool) or int(iterations) != iterations or iterations < 1:
            raise ConfigError(f"iterations = {iterations!r}: an integer >= 1")
        spec.option.iterations = int(iterations)
    if tolerance is not None:
        if not (np.isfinite(tolerance) and tolerance >= 0):
            raise ConfigError(f"tolerance = {tolerance!r}: a finite number >= 0")
        spec.option.tolerance = float(tolerance)
    model = compile_spec(spec, path)
    return (model, spec.to_xml()) if return_xml else model
