"""Reference trajectories, precomputed on the control time grid.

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

from dataclasses import dataclass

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
    q2d0_offset: float = 0.0  # rad, q2d(0) = q2(0) - q2d0_offset: with q0 = (q1(0), q2d(0) + eps)
    #                          and q2d0_offset = eps the plant starts eps off the same q2d(t)

    def __post_init__(self) -> None:
        for name in ("amplitude", "omega", "ramp"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"reference.{name} = {v!r}: must be a finite number >= 0")
        if not np.isfinite(self.q2d0_offset):
            raise ConfigError(f"reference.q2d0_offset = {self.q2d0_offset!r}: must be finite")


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
    kw = dict(with_friction=c.q2d_friction, with_disturbance=c.q2d_disturbance)
    q1l, dq1l, ddq1l, tl = q1.tolist(), dq1.tolist(), ddq1.tolist(), t.tolist()
    m1l, dm1l, ddm1l, hl = m1.tolist(), dm1.tolist(), ddm1.tolist(), h.tolist()
    x, v = q2d0, 0.0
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
    x_d0_offset: float = 0.0  # m, x_d(0) = x(0) - x_d0_offset (a perturbation of the cart's start)

    def __post_init__(self) -> None:
        for name in ("amplitude", "slow", "fast"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"reference.{name} = {v!r}: must be a finite number > 0")
        if not np.isfinite(self.x_d0_offset):
            raise ConfigError(f"reference.x_d0_offset = {self.x_d0_offset!r}: must be finite")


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
    x, v, a = stick_slip_cart(t, th, dth, ddth, nominal, x0=q0[1] - c.x_d0_offset,
                              disturbance=c.x_d_disturbance)
    return Reference(t=t, q_d=np.column_stack((th, x)), qdot_d=np.column_stack((dth, v)),
                     qddot_d=np.column_stack((ddth, a)))
