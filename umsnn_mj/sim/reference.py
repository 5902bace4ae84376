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

Cart (Sec. 4.2): the paper shows theta_d only in a figure and calls 6.6 s "one full
motion cycle". Shape "cycle" (default): each 6.6 s period a slow minimum-jerk stroke
theta_hi = pi/3 -> theta_lo = -pi/3 whose horizontal force on the cart stays below the
friction limit (the cart sticks), a fast return that breaks friction (the cart slides
forward), and a hold at theta_hi while the cart slides out and stops, so each cycle
starts from rest and travels the same. theta_d(0) = pi/3 = theta(0), at rest. Shape
"stroke" is an asymmetric stroke about theta(0) with no hold (slow 2.2 s, fast 0.5 s, +-0.5 rad).
theta_d is closed form in t. x_d is the cart row of eq (52) along theta_d with Coulomb
friction, stiction and the normal force that theta_d gives (``normal="dynamic"``),
integrated by :mod:`umsnn_mj.plants.stick_slip`, whose state (x, x_dot) carries across
chunks (:class:`CartReferenceStream`).
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Literal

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

Q2D_FRICTIONS = ("none", "sgn", "tanh")  # index = ManipulatorReferenceConfig.friction_code


@dataclass(frozen=True)
class ManipulatorReferenceConfig:
    amplitude: float = 0.5 * np.pi  # rad: q1d = amplitude (1 + sin(omega t)), as printed (0.5 pi)
    omega: float = 0.1  # rad/s
    ramp: float = 3.0  # s, blend from q1(0) into the printed q1d; 0 = as printed
    # q2d's Coulomb term in eq 51: "sgn" c2 sgn(v) as printed, "tanh" c2 tanh(v / q2d_friction_eps),
    # "none" (the viscous fv2 v goes with it); true/false are read as sgn/none
    q2d_friction: typing.Literal["sgn", "tanh", "none"] | bool = "sgn"
    q2d_friction_eps: float = 1e-3  # rad/s, the width of "tanh" (unused otherwise)
    q2d_disturbance: bool = True  # eq 51 as printed includes tau_dn
    q2d0_offset: float = 0.0  # rad, q2d(0) = q2(0) - q2d0_offset: with q0 = (q1(0), q2d(0) + eps)
    #                          and q2d0_offset = eps the plant starts eps off the same q2d(t)

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "ramp"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"reference.{name} = {v!r}: must be a finite number >= 0")
        if not np.isfinite(self.q2d0_offset):
            raise ConfigError(f"reference.q2d0_offset = {self.q2d0_offset!r}: must be finite")
        f = self.q2d_friction
        if isinstance(f, (bool, np.bool_)):
            object.__setattr__(self, "q2d_friction", "sgn" if f else "none")
        elif f not in Q2D_FRICTIONS:
            raise ConfigError(
                f"reference.q2d_friction = {f!r}: allowed {', '.join(Q2D_FRICTIONS)} (or true/false for sgn/none)"
            )
        e = self.q2d_friction_eps
        if not (np.isfinite(e) and e > 0):
            raise ConfigError(f"reference.q2d_friction_eps = {e!r}: must be a finite number > 0")

    @property
    def friction_code(self) -> int:
        """0 none, 1 sgn, 2 tanh: how the compiled integrators read q2d_friction."""
        return Q2D_FRICTIONS.index(self.q2d_friction)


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


def manipulator_reference(
    t: np.ndarray, q0, c: ManipulatorReferenceConfig, nominal: arm.ManipulatorParams
) -> Reference:
    """q1d as printed (optionally ramped in), q2d from eq (51) by RK4 on the grid ``t``,
    from q2d(0) = q2(0) - ``c.q2d0_offset``, q2d_dot(0) = 0."""
    n = len(t)
    q1, dq1, ddq1 = _q1d(t, q0[0], c)
    q2 = np.empty(n)
    dq2 = np.empty(n)
    ddq2 = np.empty(n)
    q2d0 = float(q0[1]) - c.q2d0_offset
    q2[0], dq2[0] = q2d0, 0.0
    h = np.diff(t)
    m1, dm1, ddm1 = _q1d(t[:-1] + 0.5 * h, q0[0], c)  # q1d at the RK4 mid-stages
    acc = arm.passive_reference_accel
    kw = dict(
        with_friction=c.q2d_friction != "none",
        with_disturbance=c.q2d_disturbance,
        friction_eps=c.q2d_friction_eps if c.q2d_friction == "tanh" else 0.0,
    )
    q1l, dq1l, ddq1l, tl = q1.tolist(), dq1.tolist(), ddq1.tolist(), t.tolist()
    m1l, dm1l, ddm1l, hl = m1.tolist(), dm1.tolist(), ddm1.tolist(), h.tolist()
    x, v = q2d0, 0.0
    for i in range(n - 1):
        hh, tt = hl[i], tl[i]
        tm = tt + 0.5 * hh
        k1x, k1v = v, acc(q1l[i], dq1l[i], ddq1l[i], x, v, tt, nominal, **kw)
        k2x, k2v = (
            v + 0.5 * hh * k1v,
            acc(m1l[i], dm1l[i], ddm1l[i], x + 0.5 * hh * k1x, v + 0.5 * hh * k1v, tm, nominal, **kw),
        )
        k3x, k3v = (
            v + 0.5 * hh * k2v,
            acc(m1l[i], dm1l[i], ddm1l[i], x + 0.5 * hh * k2x, v + 0.5 * hh * k2v, tm, nominal, **kw),
        )
        k4x, k4v = (
            v + hh * k3v,
            acc(q1l[i + 1], dq1l[i + 1], ddq1l[i + 1], x + hh * k3x, v + hh * k3v, tt + hh, nominal, **kw),
        )
        ddq2[i] = k1v
        x = x + hh / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + hh / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        q2[i + 1], dq2[i + 1] = x, v
    ddq2[-1] = acc(q1l[-1], dq1l[-1], ddq1l[-1], x, v, tl[-1], nominal, **kw)
    return Reference(
        t=t, q_d=np.column_stack((q1, q2)), qdot_d=np.column_stack((dq1, dq2)), qddot_d=np.column_stack((ddq1, ddq2))
    )


# --- vibro-driven cart --------------------------------------------------------------------

CART_SHAPES = ("cycle", "stroke")
NORMAL_FORCES = ("dynamic", "static")


@dataclass(frozen=True)
class CartReferenceConfig:
    shape: Literal["cycle", "stroke"] = "cycle"  # one motion cycle (default), or an asymmetric stroke
    # shape "cycle": per period, a slow stroke theta_hi -> theta_lo, a fast return, a hold at theta_hi
    period: float = 6.6  # s, one motion cycle (the paper: "6.6 s which is one full motion cycle")
    slow_fraction: float = 0.75  # of the period: the slow stroke (friction holds the cart)
    fast_fraction: float = 0.125  # of the period: the fast return (friction breaks); the rest holds
    theta_hi: float = float(np.pi / 3)  # rad, where each cycle starts and ends (= theta(0))
    theta_lo: float = float(-np.pi / 3)  # rad, the end of the slow stroke
    blend: float = 1.0  # s, blend theta(0) - theta_hi out (quintic); no-op when q0 = theta_hi
    # shape "stroke": slow/fast strokes over theta0 +- amplitude, period slow + fast
    amplitude: float = 0.5  # rad
    slow: float = 2.2  # s
    fast: float = 0.5  # s
    # x_d
    normal: Literal["dynamic", "static"] = "dynamic"  # x_d's friction normal force: N(t) (the pendulum's), or (M + m) g
    x_d_disturbance: bool = False  # include tau_dn in the x_d integration
    x_d0_offset: float = 0.0  # m, x_d(0) = x(0) - x_d0_offset (a perturbation of the cart's start)

    def __post_init__(self) -> None:
        if self.shape not in CART_SHAPES:
            raise ConfigError(f"reference.shape = {self.shape!r}: allowed {', '.join(CART_SHAPES)}")
        if self.normal not in NORMAL_FORCES:
            raise ConfigError(f"reference.normal = {self.normal!r}: allowed {', '.join(NORMAL_FORCES)}")
        for name in ("amplitude", "slow", "fast", "period"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"reference.{name} = {v!r}: must be a finite number > 0")
        for name in ("slow_fraction", "fast_fraction"):
            v = getattr(self, name)
            if not (np.isfinite(v) and 0 < v < 1):
                raise ConfigError(f"reference.{name} = {v!r}: must be in (0, 1)")
        if self.slow_fraction + self.fast_fraction > 1 + 1e-12:
            raise ConfigError(
                f"reference.slow_fraction + fast_fraction = {self.slow_fraction + self.fast_fraction:g}: must be <= 1"
            )
        for name in ("theta_hi", "theta_lo"):
            if not np.isfinite(getattr(self, name)):
                raise ConfigError(f"reference.{name} = {getattr(self, name)!r}: must be finite")
        if self.theta_hi == self.theta_lo:
            raise ConfigError(f"reference.theta_lo = {self.theta_lo!r}: must differ from theta_hi")
        if not (np.isfinite(self.blend) and self.blend >= 0):
            raise ConfigError(f"reference.blend = {self.blend!r}: must be a finite number >= 0")
        if not np.isfinite(self.x_d0_offset):
            raise ConfigError(f"reference.x_d0_offset = {self.x_d0_offset!r}: must be finite")


def _stroke(u, a, b, T):
    """Quintic (minimum-jerk, rest to rest) from a to b over T, at times u in [0, T]."""
    s, ds, dds = smoothstep(u / T)
    return a + (b - a) * s, (b - a) * ds / T, (b - a) * dds / T**2


def theta_cycle(t, theta0: float, c: CartReferenceConfig):
    """theta_d of shape "cycle", closed form in t (any chunk of times, in any order).

    Each period: a minimum-jerk stroke theta_hi -> theta_lo over slow_fraction of it, one back
    over fast_fraction, then theta_hi held for the rest (the cart slides out and stops there, so
    every cycle starts from rest). The quintic strokes have zero velocity and acceleration at
    both ends, so theta_d is C2. If theta0 != theta_hi, the offset theta0 - theta_hi is blended
    out over ``blend`` s (quintic): theta_d(0) = theta0, theta_dot_d(0) = 0.
    """
    t = np.asarray(t, dtype=float)
    T = c.period
    Ts, Tf = c.slow_fraction * T, c.fast_fraction * T
    u = np.mod(t, T)
    hi, lo = c.theta_hi, c.theta_lo
    th = np.full_like(t, hi)
    dth = np.zeros_like(t)
    ddth = np.zeros_like(t)
    m = u < Ts
    th[m], dth[m], ddth[m] = _stroke(u[m], hi, lo, Ts)
    m = (u >= Ts) & (u < Ts + Tf)
    th[m], dth[m], ddth[m] = _stroke(u[m] - Ts, lo, hi, Tf)
    off = theta0 - hi
    if off != 0.0:
        if c.blend > 0:
            s, ds, dds = smoothstep(t / c.blend)
            th += off * (1 - s)
            dth -= off * ds / c.blend
            ddth -= off * dds / c.blend**2
        else:
            th += off * (t <= 0)  # no blend: theta_d(0) = theta0, then the cycle (a step)
    return th, dth, ddth


def theta_reference(t: np.ndarray, theta0: float, c: CartReferenceConfig):
    """theta_d, theta_dot_d, theta_ddot_d at times t, closed form (chunks need no state)."""
    if c.shape == "cycle":
        return theta_cycle(t, theta0, c)
    return theta_stroke(np.asarray(t, dtype=float), theta0, c)


def theta_stroke(t: np.ndarray, theta0: float, c: CartReferenceConfig):
    """Shape "stroke": asymmetric periodic theta_d: slow theta0 -> theta0-A (over ``slow``, half
    the stroke at half the acceleration), then repeat
    [fast theta0-A -> theta0+A, slow theta0+A -> theta0-A]."""
    lo, hi = theta0 - c.amplitude, theta0 + c.amplitude
    th = np.empty_like(t)
    dth = np.empty_like(t)
    ddth = np.empty_like(t)
    t0 = c.slow
    # prefix: half a slow stroke from theta0 down to lo
    pre = t < t0
    th[pre], dth[pre], ddth[pre] = _stroke(t[pre], theta0, lo, t0)
    period = c.fast + c.slow
    tp = np.mod(t[~pre] - t0, period)
    fast = tp < c.fast
    th_p = np.empty_like(tp)
    dth_p = np.empty_like(tp)
    ddth_p = np.empty_like(tp)
    th_p[fast], dth_p[fast], ddth_p[fast] = _stroke(tp[fast], lo, hi, c.fast)
    th_p[~fast], dth_p[~fast], ddth_p[~fast] = _stroke(tp[~fast] - c.fast, hi, lo, c.slow)
    th[~pre], dth[~pre], ddth[~pre] = th_p, dth_p, ddth_p
    return th, dth, ddth


class CartXd:
    """q_d for the cart on any increasing time grid, piece by piece: theta_d in closed form,
    x_d by the stick-slip model.

    x_d is the cart row of eq (52) along theta_d with Coulomb friction and stiction
    (:mod:`umsnn_mj.plants.stick_slip`), the normal force N(t) that theta_d gives
    (``normal="dynamic"``) or (M + m) g. The state carried between chunks is (t, x, x_dot):
    ``next(t)`` for consecutive pieces of a grid gives the same bits as one call on the grid.
    """

    def __init__(self, q0, c: CartReferenceConfig, nominal: cart.VibroCartParams):
        from umsnn_mj.plants import stick_slip  # numba: imported when a cart reference is built

        self._ss = stick_slip
        self.c, self.p, self.theta0 = c, nominal, float(q0[0])
        self.t, self.x, self.v = None, float(q0[1]) - c.x_d0_offset, 0.0
        self._PF = None  # forcing at self.t (a function of self.t alone)
        self.slips = 0

    def _forcing(self, t, th, dth, ddth):
        extra = -cart.disturbance(t, self.p)[1] if self.c.x_d_disturbance else 0.0
        return self._ss.forcing(th, dth, ddth, self.p, normal=self.c.normal, extra=extra)

    def next(self, t) -> Reference:
        """Reference at the times t (increasing; after the previous chunk's last time)."""
        t = np.ascontiguousarray(t, dtype=float)
        th, dth, ddth = theta_reference(t, self.theta0, self.c)
        P, F = self._forcing(t, th, dth, ddth)
        n = len(t)
        x, v, a = np.empty(n), np.empty(n), np.empty(n)
        mass, fv = self.p.M + self.p.m, self.p.fv_cart
        if self.t is None:  # the first point is the initial state
            xs, vs, b = self._ss.stick_slip_run(self.x, self.v, t, P, F, mass, fv, x, v, a)
        else:  # continue from the last point of the previous chunk
            if not t[0] > self.t:
                raise ValueError(f"chunk starts at t = {t[0]!r}, not after {self.t!r}")
            tt = np.concatenate(([self.t], t))
            PP = np.concatenate(([self._PF[0]], P))
            FF = np.concatenate(([self._PF[1]], F))
            x1, v1, a1 = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
            xs, vs, b = self._ss.stick_slip_run(self.x, self.v, tt, PP, FF, mass, fv, x1, v1, a1)
            x[:], v[:], a[:] = x1[1:], v1[1:], a1[1:]
        self.t, self.x, self.v, self._PF = float(t[-1]), float(xs), float(vs), (P[-1], F[-1])
        self.slips += int(b)
        return Reference(
            t=t, q_d=np.column_stack((th, x)), qdot_d=np.column_stack((dth, v)), qddot_d=np.column_stack((ddth, a))
        )


def cart_reference(t: np.ndarray, q0, c: CartReferenceConfig, nominal: cart.VibroCartParams) -> Reference:
    """theta_d designed here; x_d from the stick-slip model with the nominal parameters (the
    whole-run arrays; :class:`CartReferenceStream` gives the same rows chunk by chunk)."""
    return CartXd(q0, c, nominal).next(t)


# --- streaming ----------------------------------------------------------------------------
# Row layout of a reference chunk (what the compiled loop reads):
#   [q_d(c), q_d(n), qdot_d(c), qdot_d(n), qddot_d(c), qddot_d(n)]
REF_WIDTH = 6


@numba.njit(cache=True, nogil=True)
def _q2d_rk4(q1, dq1, ddq1, m1, dm1, ddm1, t, h, a2, a3, grav, fv2, c2, a2d, wd, fric, feps, dist, xv, out):
    """The RK4 of :func:`manipulator_reference` over len(h) steps from the state xv = [x, v]
    (updated in place): out[i] = [q2d, q2d_dot, q2d_ddot] at sample i. The operations are
    those of :func:`umsnn_mj.plants.manipulator.passive_reference_accel`, in its order."""
    x, v = xv[0], xv[1]
    for i in range(len(h)):
        hh, tt = h[i], t[i]
        tm = tt + 0.5 * hh
        k1x = v
        k1v = _arm_acc(q1[i], dq1[i], ddq1[i], x, v, tt, a2, a3, grav, fv2, c2, a2d, wd, fric, feps, dist)
        k2x = v + 0.5 * hh * k1v
        k2v = _arm_acc(
            m1[i],
            dm1[i],
            ddm1[i],
            x + 0.5 * hh * k1x,
            v + 0.5 * hh * k1v,
            tm,
            a2,
            a3,
            grav,
            fv2,
            c2,
            a2d,
            wd,
            fric,
            feps,
            dist,
        )
        k3x = v + 0.5 * hh * k2v
        k3v = _arm_acc(
            m1[i],
            dm1[i],
            ddm1[i],
            x + 0.5 * hh * k2x,
            v + 0.5 * hh * k2v,
            tm,
            a2,
            a3,
            grav,
            fv2,
            c2,
            a2d,
            wd,
            fric,
            feps,
            dist,
        )
        k4x = v + hh * k3v
        k4v = _arm_acc(
            q1[i + 1],
            dq1[i + 1],
            ddq1[i + 1],
            x + hh * k3x,
            v + hh * k3v,
            tt + hh,
            a2,
            a3,
            grav,
            fv2,
            c2,
            a2d,
            wd,
            fric,
            feps,
            dist,
        )
        out[i, 0], out[i, 1], out[i, 2] = x, v, k1v
        x = x + hh / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v = v + hh / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    xv[0], xv[1] = x, v


@numba.njit(cache=True, nogil=True)
def _arm_acc(q1d, q1d_dot, q1d_ddot, q2d, q2d_dot, t, a2, a3, grav, fv2, c2, a2d, wd, fric, feps, dist):
    """fric: 0 none, 1 c2 sgn(v), 2 c2 tanh(v / feps) (with fv2 v in both)."""
    rest = (a2 * math.cos(q2d) + a3) * q1d_ddot + a2 * math.sin(q2d) * q1d_dot * q1d_dot + grav * math.cos(q1d + q2d)
    if fric == 1:
        rest += fv2 * q2d_dot + c2 * (1.0 if q2d_dot > 0 else 0.0) - c2 * (1.0 if q2d_dot < 0 else 0.0)
    elif fric == 2:
        rest += fv2 * q2d_dot + c2 * math.tanh(q2d_dot / feps)
    if dist:
        rest += a2d * math.sin(wd * t)
    return -rest / a3


def eq51_constants(p: arm.ManipulatorParams, c: ManipulatorReferenceConfig) -> tuple:
    """The constants of eq 51 as passive_reference_accel computes them, in the order the compiled
    integrators take them: a2, a3, in-plane gravity term, fv2, c2, a2 (disturbance), its frequency,
    the friction law's code, its width, the disturbance switch."""
    return (
        p.m2 * p.lc2 * p.l1,
        p.I2 + p.m2 * p.lc2**2,
        p.m2 * p.lc2 * p.g_eff,
        p.fv2,
        p.c2,
        p.a2,
        p.dist_freq,
        c.friction_code,
        float(c.q2d_friction_eps),
        bool(c.q2d_disturbance),
    )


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
        self._k = eq51_constants(nominal, c)
        self._xv = np.array([float(q0[1]) - c.q2d0_offset, 0.0])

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
    """theta_d (closed form in t) and x_d by the stick-slip model; see :class:`CartXd`."""

    def __init__(self, dt, q0, c: CartReferenceConfig, nominal: cart.VibroCartParams, **kw):
        super().__init__(dt, **kw)
        self._xd = CartXd(q0, c, nominal)

    def _rows(self, k0, n):
        if n == 0:
            return np.empty((0, REF_WIDTH))
        r = self._xd.next(self._times(k0, n)[:n])
        return np.column_stack((r.q_d, r.qdot_d, r.qddot_d))


def reference_stream(cfg, **kw) -> ReferenceStream:
    """The reference stream of a RunConfig (nominal model, q0, control period), by the type of
    its reference config."""
    dt = cfg.sim.control_period
    stream = {ManipulatorReferenceConfig: ManipulatorReferenceStream, CartReferenceConfig: CartReferenceStream}[
        type(cfg.reference)
    ]
    return stream(dt, cfg.q0, cfg.reference, cfg.params, **kw)
