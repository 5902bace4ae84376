"""Reference trajectories on the control time grid, generated chunk by chunk.

:func:`reference_stream` gives a :class:`ReferenceStream`: ``next(n)`` returns the
next n rows (q_d, qdot_d, qddot_d of both joints) and carries the integrators'
state across calls, so a run of any length needs the memory of one chunk. The
whole-array functions :func:`manipulator_reference` and :func:`cart_reference` are
the readable definition; the streams give the same numbers bit for bit
(tests/test_reference.py).

Manipulator (Sec. 4.1): q1d(t) = 0.5 pi (1 + sin(0.1 t)) as printed. The default
preset blends it in from the initial state over ``ramp`` seconds (quintic
smoothstep), because the printed reference starts 1.48 rad away from q(0) and
the literal law diverges on that step. q2d follows the constraint eq (51) -- the
passive row of eq (50) along the reference, integrated with RK4 from
q2d(0) = q2(0), q2d_dot(0) = 0, using the nominal model. Eq (51) as printed
contains friction and the disturbance; ``q2d_friction``/``q2d_disturbance`` switch
them. With the disturbance in, q2d is the zero-dynamics response q2 itself
follows; without it the disturbance drives q2 away and nothing in the law
steers it back.

Cart (Sec. 4.2): the paper shows theta_d only in a figure. We design a periodic,
asymmetric pendulum motion about theta(0) = pi/3: a slow stroke (duration
``slow``) that keeps the horizontal force on the cart below the friction limit
mu (M + m) g, so the cart sticks, and a fast return (``fast``) that breaks
friction, so the cart slides forward. x_d is the cart row of eq (52) along
theta_d with the nominal Coulomb friction (constant normal force) and stiction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import manipulator as arm
from umsnn_mj.plants import vibro_cart as cart


@dataclass(frozen=True)
class Reference:
    """q_d, qdot_d, qddot_d sampled at t (control grid), each (N, 2)."""

    t: np.ndarray
    q_d: np.ndarray
    qdot_d: np.ndarray
    qddot_d: np.ndarray


def smoothstep(tau):
    """Quintic s(tau) on [0, 1] with s', s'' zero at both ends; returns s, s', s'' in tau."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


# --- manipulator ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ManipulatorReferenceConfig:
    amplitude: float = 0.5 * np.pi  # rad: q1d = amplitude (1 + sin(omega t)) + offset ... as printed
    omega: float = 0.1  # rad/s
    ramp: float = 3.0  # s, blend from q1(0) into the printed q1d; 0 = as printed
    q2d_friction: bool = True  # eq 51 as printed includes F_n
    q2d_disturbance: bool = True  # eq 51 as printed includes tau_dn

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "ramp"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"reference.{name} = {v!r}: must be a finite number >= 0")


def _q1d_printed(t, c: ManipulatorReferenceConfig):
    a, w = c.amplitude, c.omega
    return a * (1 + np.sin(w * t)), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)


def _q1d(t, q1_0, c: ManipulatorReferenceConfig):
    p, dp, ddp = _q1d_printed(t, c)
    if c.ramp <= 0:
        return p, dp, ddp
    s, ds, dds = smoothstep(t / c.ramp)
    ds, dds = ds / c.ramp, dds / c.ramp**2
    e = p - q1_0
    return q1_0 + s * e, ds * e + s * dp, dds * e + 2 * ds * dp + s * ddp


def manipulator_reference(t: np.ndarray, q0, c: ManipulatorReferenceConfig,
                          nominal: arm.ManipulatorParams) -> Reference:
    """q1d as printed (optionally ramped in), q2d from eq (51) by RK4 on the grid ``t``."""
    n = len(t)
    q1, dq1, ddq1 = _q1d(t, q0[0], c)
    q2 = np.empty(n)
    dq2 = np.empty(n)
    ddq2 = np.empty(n)
    q2[0], dq2[0] = q0[1], 0.0
    h = np.diff(t)
    m1, dm1, ddm1 = _q1d(t[:-1] + 0.5 * h, q0[0], c)  # q1d at the RK4 mid-stages
    acc = arm.passive_reference_accel
    kw = dict(with_friction=c.q2d_friction, with_disturbance=c.q2d_disturbance)
    q1l, dq1l, ddq1l, tl = q1.tolist(), dq1.tolist(), ddq1.tolist(), t.tolist()
    m1l, dm1l, ddm1l, hl = m1.tolist(), dm1.tolist(), ddm1.tolist(), h.tolist()
    x, v = float(q0[1]), 0.0
    for i in range(n - 1):
        hh, tt = hl[i], tl[i]
        tm = tt + 0.5 * hh
        k1x, k1v = v, acc(q1l[i], dq1l[i], ddq1l[i], x, v, tt, nominal, **kw)
        k2x, k2v = v + 0.5 * hh * k1v, acc(m1l[i], dm1l[i], ddm1l[i], x + 0.5 * hh * k1x,
                                           v + 0.5 * hh * k1v, tm, nominal, **kw)
        k3x, k3v = v + 0.5 * hh * k2v, acc(m1l[i], dm1l[i], ddm1l[i], x + 0.5 * hh * k2x,
                                           v + 0.5 * hh * k2v, tm, nominal, **kw)
        k4x, k4v = v + hh * k3v, acc(q1l[i + 1], dq1l[i + 1], ddq1l[i + 1], x + hh * k3x,
                                     v + hh * k3v, tt + hh, nominal, **kw)
        ddq2[i] = k1v
        x = x + hh / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + hh / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        q2[i + 1], dq2[i + 1] = x, v
    ddq2[-1] = acc(q1l[-1], dq1l[-1], ddq1l[-1], x, v, tl[-1], nominal, **kw)
    return Reference(t=t, q_d=np.column_stack((q1, q2)), qdot_d=np.column_stack((dq1, dq2)),
                     qddot_d=np.column_stack((ddq1, ddq2)))


# --- vibro-driven cart --------------------------------------------------------------------

@dataclass(frozen=True)
class CartReferenceConfig:
    amplitude: float = 0.5  # rad, theta_d swings over theta0 +- amplitude
    slow: float = 2.2  # s, slow stroke (friction holds the cart)
    fast: float = 0.5  # s, fast return (friction breaks, the cart slides forward)
    x_d_disturbance: bool = False  # include tau_dn in the x_d integration

    def __post_init__(self) -> None:
        for name in ("amplitude", "slow", "fast"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"reference.{name} = {v!r}: must be a finite number > 0")


def theta_reference(t: np.ndarray, theta0: float, c: CartReferenceConfig):
    """Asymmetric periodic theta_d: slow theta0 -> theta0-A (over ``slow``, half the stroke
    at half the acceleration), then repeat
    [fast theta0-A -> theta0+A, slow theta0+A -> theta0-A]."""
    lo, hi = theta0 - c.amplitude, theta0 + c.amplitude
    th = np.empty_like(t)
    dth = np.empty_like(t)
    ddth = np.empty_like(t)
    t0 = c.slow
    # prefix: half a slow stroke from theta0 down to lo
    pre = t < t0
    s, ds, dds = smoothstep(t[pre] / t0)
    th[pre] = theta0 + (lo - theta0) * s
    dth[pre] = (lo - theta0) * ds / t0
    ddth[pre] = (lo - theta0) * dds / t0**2
    period = c.fast + c.slow
    tp = np.mod(t[~pre] - t0, period)
    fast = tp < c.fast
    th_p = np.empty_like(tp)
    dth_p = np.empty_like(tp)
    ddth_p = np.empty_like(tp)
    s, ds, dds = smoothstep(tp[fast] / c.fast)
    th_p[fast] = lo + (hi - lo) * s
    dth_p[fast] = (hi - lo) * ds / c.fast
    ddth_p[fast] = (hi - lo) * dds / c.fast**2
    s, ds, dds = smoothstep((tp[~fast] - c.fast) / c.slow)
    th_p[~fast] = hi + (lo - hi) * s
    dth_p[~fast] = (lo - hi) * ds / c.slow
    ddth_p[~fast] = (lo - hi) * dds / c.slow**2
    th[~pre], dth[~pre], ddth[~pre] = th_p, dth_p, ddth_p
    return th, dth, ddth


def stick_slip_cart(t, th, dth, ddth, p: cart.VibroCartParams, *, x0=0.0, v0=0.0,
                    disturbance=False, normal="static"):
    """Cart row of eq (52) under a prescribed theta(t), Coulomb friction with stiction.

    normal="static": N = (M + m) g (the nominal model); "dynamic": N(t) from the bob's
    vertical acceleration. Semi-implicit Euler on the grid; a velocity sign change
    within a step ends in sticking. Returns x, xdot, xddot.
    """
    n = len(t)
    x = np.empty(n)
    v = np.empty(n)
    a = np.zeros(n)
    x[0], v[0] = x0, v0
    mass = p.M + p.m
    for i in range(n - 1):
        h = t[i + 1] - t[i]
        P = cart.drive_force(th[i], dth[i], ddth[i], p)
        if disturbance:
            P -= cart.disturbance(t[i], p)[1]
        N = mass * p.g if normal == "static" else cart.normal_force(th[i], dth[i], ddth[i], p)
        fmax = p.mu * max(N, 0.0)
        P_total = P - p.fv_cart * v[i]
        if v[i] == 0.0 and abs(P_total) <= fmax:
            acc = 0.0
        else:
            direction = np.sign(v[i]) if v[i] != 0.0 else np.sign(P_total)
            acc = (P_total - fmax * direction) / mass
        vn = v[i] + h * acc
        if v[i] != 0.0 and np.sign(vn) != np.sign(v[i]):
            vn = 0.0
        elif v[i] == 0.0 and np.sign(vn) != np.sign(P_total):
            vn = 0.0
        a[i] = acc
        v[i + 1] = vn
        x[i + 1] = x[i] + h * vn
    return x, v, a


def cart_reference(t: np.ndarray, q0, c: CartReferenceConfig, nominal: cart.VibroCartParams) -> Reference:
    """theta_d designed here; x_d from the cart row with the nominal model."""
    th, dth, ddth = theta_reference(t, q0[0], c)
    x, v, a = stick_slip_cart(t, th, dth, ddth, nominal, x0=q0[1], disturbance=c.x_d_disturbance)
    return Reference(t=t, q_d=np.column_stack((th, x)), qdot_d=np.column_stack((dth, v)),
                     qddot_d=np.column_stack((ddth, a)))


# --- streaming ----------------------------------------------------------------------------
# Row layout of a reference chunk (what the compiled loop reads):
#   [q_d(c), q_d(n), qdot_d(c), qdot_d(n), qddot_d(c), qddot_d(n)]
REF_WIDTH = 6


@numba.njit(cache=True, nogil=True)
def _q2d_rk4(q1, dq1, ddq1, m1, dm1, ddm1, t, h, a2, a3, grav, fv2, c2, a2d, wd, fric, dist, xv, out):
    """The RK4 of :func:`manipulator_reference` over len(h) steps from the state xv = [x, v]
    (updated in place): out[i] = [q2d, q2d_dot, q2d_ddot] at sample i. The operations are
    those of :func:`umsnn_mj.plants.manipulator.passive_reference_accel`, in its order."""
    x, v = xv[0], xv[1]
    for i in range(len(h)):
        hh, tt = h[i], t[i]
        tm = tt + 0.5 * hh
        k1x = v
        k1v = _arm_acc(q1[i], dq1[i], ddq1[i], x, v, tt, a2, a3, grav, fv2, c2, a2d, wd, fric, dist)
        k2x = v + 0.5 * hh * k1v
        k2v = _arm_acc(m1[i], dm1[i], ddm1[i], x + 0.5 * hh * k1x, v + 0.5 * hh * k1v, tm, a2, a3,
                       grav, fv2, c2, a2d, wd, fric, dist)
        k3x = v + 0.5 * hh * k2v
        k3v = _arm_acc(m1[i], dm1[i], ddm1[i], x + 0.5 * hh * k2x, v + 0.5 * hh * k2v, tm, a2, a3,
                       grav, fv2, c2, a2d, wd, fric, dist)
        k4x = v + hh * k3v
        k4v = _arm_acc(q1[i + 1], dq1[i + 1], ddq1[i + 1], x + hh * k3x, v + hh * k3v, tt + hh, a2,
                       a3, grav, fv2, c2, a2d, wd, fric, dist)
        out[i, 0], out[i, 1], out[i, 2] = x, v, k1v
        x = x + hh / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + hh / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    xv[0], xv[1] = x, v


@numba.njit(cache=True, nogil=True)
def _arm_acc(q1d, q1d_dot, q1d_ddot, q2d, q2d_dot, t, a2, a3, grav, fv2, c2, a2d, wd, fric, dist):
    rest = ((a2 * math.cos(q2d) + a3) * q1d_ddot + a2 * math.sin(q2d) * q1d_dot * q1d_dot
            + grav * math.cos(q1d + q2d))
    if fric:
        rest += fv2 * q2d_dot + c2 * (1.0 if q2d_dot > 0 else 0.0) - c2 * (1.0 if q2d_dot < 0 else 0.0)
    if dist:
        rest += a2d * math.sin(wd * t)
    return -rest / a3


@numba.njit(cache=True, nogil=True)
def _stick_slip(t, th, dth, ddth, ml, mass, g, mu, fv, M, m, l, a2d, wd, dist, dynamic, two, xv, out):
    """The loop of :func:`stick_slip_cart` over len(t) - 1 steps from xv = [x, v] (updated
    in place): out[i] = [x, v, a] at sample i, in the same operations and order.
    ``two`` = 2.0 is an argument so that pow(v, 2) stays libm's pow, as numpy's ``v**2``
    (LLVM folds a constant pow(v, 2.0) into v*v, which differs by an ulp now and then)."""
    x, v = xv[0], xv[1]
    for i in range(len(t) - 1):
        h = t[i + 1] - t[i]
        P = ml * (math.cos(th[i]) * ddth[i] - math.sin(th[i]) * math.pow(dth[i], two))
        if dist:
            P -= a2d * math.sin(wd * t[i])
        if dynamic:
            N = (M + m) * g - m * l * (math.sin(th[i]) * ddth[i] + math.cos(th[i]) * math.pow(dth[i], two))
        else:
            N = mass * g
        fmax = mu * max(N, 0.0)
        P_total = P - fv * v
        if v == 0.0 and abs(P_total) <= fmax:
            acc = 0.0
        else:
            direction = np.sign(v) if v != 0.0 else np.sign(P_total)
            acc = (P_total - fmax * direction) / mass
        vn = v + h * acc
        if v != 0.0 and np.sign(vn) != np.sign(v):
            vn = 0.0
        elif v == 0.0 and np.sign(vn) != np.sign(P_total):
            vn = 0.0
        out[i, 0], out[i, 1], out[i, 2] = x, v, acc
        x = x + h * vn
        v = vn
    xv[0], xv[1] = x, v


class ReferenceStream:
    """The reference of one run, row k at t = k dt, produced in order, chunk by chunk.

    ``next(n)`` returns rows k .. k+n-1 (shape (n, 6), :data:`REF_WIDTH` columns) and
    advances k; the integrator state (q2d of eq 51, the cart's x_d) is carried from one
    call to the next, so any split of the run into chunks gives the same rows.
    ``sample(k)`` serves rows one at a time in order (for step-by-step callers such as
    the dm_control policy), refilling an internal block of ``block`` rows.
    """

    def __init__(self, dt: float, *, block: int = 1024):
        self.dt = float(dt)
        self.k = 0
        self._block = int(block)
        self._buf = np.zeros((0, REF_WIDTH))
        self._buf_k0 = 0

    def _times(self, k0: int, n: int) -> np.ndarray:
        return np.arange(k0, k0 + n + 1) * self.dt  # the grid np.arange(N) * dt, one sample ahead

    def next(self, n: int) -> np.ndarray:
        if n < 0:
            raise ValueError(f"n = {n}: must be >= 0")
        out = self._rows(self.k, int(n))
        self.k += int(n)
        return out

    def sample(self, k: int) -> np.ndarray:
        """Row k; k must be the next unread row or one inside the current block."""
        j = k - self._buf_k0
        if not 0 <= j < len(self._buf):
            if k != self.k:
                raise ValueError(f"reference row {k} requested out of order (next is {self.k})")
            self._buf_k0, self._buf = k, self.next(self._block)
            j = 0
        return self._buf[j]

    def _rows(self, k0: int, n: int) -> np.ndarray:
        raise NotImplementedError


class ManipulatorReferenceStream(ReferenceStream):
    """q1d (printed, optionally ramped in) and q2d by RK4 of eq (51); see manipulator_reference."""

    def __init__(self, dt, q0, c: ManipulatorReferenceConfig, nominal: arm.ManipulatorParams, **kw):
        super().__init__(dt, **kw)
        self.q0, self.c, self.p = q0, c, nominal
        p = nominal
        # constants of passive_reference_accel, computed as it computes them
        self._k = (p.m2 * p.lc2 * p.l1, p.I2 + p.m2 * p.lc2**2, p.m2 * p.lc2 * p.g_eff, p.fv2, p.c2,
                   p.a2, p.dist_freq, bool(c.q2d_friction), bool(c.q2d_disturbance))
        self._xv = np.array([float(q0[1]), 0.0])

    def _rows(self, k0, n):
        t = self._times(k0, n)
        q1, dq1, ddq1 = _q1d(t, self.q0[0], self.c)
        h = np.diff(t)
        m1, dm1, ddm1 = _q1d(t[:-1] + 0.5 * h, self.q0[0], self.c)
        q2 = np.empty((n, 3))
        _q2d_rk4(q1, dq1, ddq1, m1, dm1, ddm1, t, h, *self._k, self._xv, q2)
        out = np.empty((n, REF_WIDTH))
        out[:, 0], out[:, 2], out[:, 4] = q1[:n], dq1[:n], ddq1[:n]
        out[:, 1], out[:, 3], out[:, 5] = q2[:, 0], q2[:, 1], q2[:, 2]
        return out


class CartReferenceStream(ReferenceStream):
    """theta_d (closed form in t) and x_d by the stick-slip model; see cart_reference."""

    def __init__(self, dt, q0, c: CartReferenceConfig, nominal: cart.VibroCartParams, **kw):
        super().__init__(dt, **kw)
        self.q0, self.c, self.p = q0, c, nominal
        self._xv = np.array([float(q0[1]), 0.0])

    def _rows(self, k0, n):
        t = self._times(k0, n)
        th, dth, ddth = theta_reference(t, self.q0[0], self.c)
        p = self.p
        x = np.empty((n, 3))
        _stick_slip(t, th, dth, ddth, p.m * p.l, p.M + p.m, p.g, p.mu, p.fv_cart, p.M, p.m, p.l,
                    p.a2, p.dist_freq, bool(self.c.x_d_disturbance), False, 2.0, self._xv, x)
        out = np.empty((n, REF_WIDTH))
        out[:, 0], out[:, 2], out[:, 4] = th[:n], dth[:n], ddth[:n]
        out[:, 1], out[:, 3], out[:, 5] = x[:, 0], x[:, 1], x[:, 2]
        return out


def reference_stream(cfg, **kw) -> ReferenceStream:
    """The reference stream of a RunConfig (nominal model, q0, control period)."""
    dt = cfg.sim.control_period
    if cfg.plant == "manipulator":
        return ManipulatorReferenceStream(dt, cfg.q0, cfg.reference, cfg.params, **kw)
    return CartReferenceStream(dt, cfg.q0, cfg.reference, cfg.params, **kw)
