"""Cross-check: MuJoCo against the paper's equations (issue 2, item 5).

Three groups of checks, each a function returning a plain dict
``{"plant", "check", "rows": [...], "details": {...}}``; every row is
``{"check", "case", "what", "error", "tol", "unit", "passed", "reason"}``:

* :func:`check_random_states`: at seeded random (q, qdot, tau) states, with
  gravity on and off, MuJoCo's mass matrix (``mj_fullM``) vs D(q), its
  ``qfrc_bias`` vs C(q, qdot) qdot + G(q), and its forward acceleration vs the
  analytic ``forward_dynamics``.
* :func:`check_trajectories`: open-loop runs from the paper's initial states,
  MuJoCo RK4 at several time steps vs the analytic ODE integrated tightly by
  scipy (DOP853), with and without disturbance and Coulomb friction.
* :func:`check_cart_friction`: the vibro-driven cart under a prescribed
  pendulum motion below and above the friction limit: net displacement and
  creep of the contact model (several cone / noslip settings), the constant
  Coulomb variant and an analytic stick-slip model.

:func:`crosscheck_cli` runs them, prints one table, optionally writes every
number as JSON, and raises :class:`~umsnn_mj.errors.ToleranceError` when a row
fails.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import uuid
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from umsnn_mj.errors import ConfigError, ToleranceError
from umsnn_mj.plants import get_plant, stick_slip, vibro_cart
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.plants.vibro_cart import VibroCartParams
from umsnn_mj.sim.reference import CartReferenceConfig, theta_reference

MIN_STATES = 100

# --- tolerances, each with its reason (also printed in the table) ------------------------------

TOL_TERMS = 1e-8
REASON_TERMS = (
    "double round-off on O(1..100) terms is ~1e-13; the cart's 1e-12 kg m^2 bob inertia (MuJoCo "
    "needs one; eq 52 has a point mass) shows as 1e-12 in D and is carried by the qacc reference"
)
# Open-loop trajectories over a few seconds (positions, max over a 0.2 s grid):
TOL_TRAJ_SMOOTH = 1e-7
REASON_TRAJ_SMOOTH = (
    "RK4 global error C dt^4 at the finest step (measured 3e-14 arm, 1e-9 cart); the reference "
    "itself is good to ~1e-12"
)
MIN_ORDER_SMOOTH = 3.5
REASON_ORDER = "RK4 is 4th order when the forcing is evaluated at its stage times"
# The held-forcing error is C dt: the tolerance is per unit of the finest dt (rad/s or m/s).
TOL_TRAJ_HELD_PER_DT = {"manipulator": 2.0, "vibro-cart": 60.0}
REASON_TRAJ_HELD = (
    "ctrl and qfrc_applied set once per mj_step (as the runner does) are held over the RK4 "
    "step: a first-order hold, error = C dt, measured C = 0.6 (arm), 22 (cart, whose swinging "
    "pendulum turns the small energy error into phase drift); tolerance 2 dt / 60 dt"
)
MIN_ORDER_HELD = 0.8
TOL_TRAJ_FRICTION = {"manipulator": 2e-4, "vibro-cart": 3e-2}
REASON_TRAJ_FRICTION = (
    "MuJoCo's frictionloss is a soft constraint (solref 0.02 s), not c sgn(qdot): a stuck "
    "joint creeps and each stick/slip transition is smoothed, so the gap does not shrink with "
    "dt; measured 3.6e-5 (arm, 2 transitions), 1.3e-2 (cart, 16), tolerance ~2.5x that"
)
# With a stiff frictionloss the gap is ~K * timeconst: tolerance per unit time constant.
TOL_TRAJ_FRICTION_STIFF_PER_TC = {"manipulator": 1e-2, "vibro-cart": 1.0}
REASON_TRAJ_FRICTION_STIFF = (
    "frictionloss time constant cut to 2 dt: the gap falls about in proportion (measured "
    "2.9e-3 tc arm, 0.23 tc cart at tc = 1e-3 s), so it is the constraint's softness; "
    "tolerance 1e-2 tc / 1.0 tc"
)

# The vibro-cart friction study (sub-threshold creep, supra-threshold travel).
TOL_DRIFT = 1e-8  # m
REASON_DRIFT = (
    "an exact Coulomb contact below its limit does not move; 1e-8 m over the run is 1e-6 of "
    "the supra-threshold travel (measured 5e-10 m contact, 3.4e-9 m frictionloss)"
)
TOL_TRAVEL_REL = 0.01
REASON_TRAVEL = (
    "net travel vs analytic stick-slip (same normal-force reading): 1 % (+1e-5 m); the soft "
    "contact's tangential give (~2.5e-6 m per stroke) over 14 slips is ~0.2 % (measured)"
)
REASON_EXCURSION = (
    "elastic, periodic give of the soft friction (solref 0.02 s) at the drive frequency, "
    "not creep: measured 2.5e-6 m contact, 1.7e-5 m frictionloss; ~4x / 3x margin"
)
TOL_CYCLE_REL = 0.03
REASON_CYCLE = (
    "one cycle of the default theta_d vs stick-slip (same normal-force reading): the soft friction "
    "(solref 0.02 s) turns round ~11 ms (at 8 mm/s) before x_dot reaches 0 at the cycle's reversal, "
    "so the cart slides back less: measured +1.69 % contact, +1.73 % frictionloss, in proportion to the "
    "contact time constant (+0.84 % at 0.01 s, +0.17 % at 0.002 s); 3 % is the issue's bar"
)
# Settings whose figures are checked, with their excursion tolerance (m).
CART_CHECKED = {"contact elliptic+noslip20 (default)": 1e-5, "coulomb variant (frictionloss)": 5e-5}

DEFAULT_DTS = (2e-2, 1e-2, 5e-3, 2.5e-3, 1e-3, 5e-4)  # s; the runner's 1e-3 among them
ORDER_FLOOR = 1e-11  # errors below this are the reference's own accuracy, left out of the slope


def _row(check, case, what, error, tol, *, unit="", reason="", lower_bound=False, **extra):
    """One table row; ``lower_bound`` means the figure must be >= tol (an observed order)."""
    error = float(error)
    passed = bool(np.isfinite(error) and (error >= tol if lower_bound else error <= tol))
    row = dict(check=check, case=case, what=what, error=error, tol=float(tol), unit=unit,
               bound=">=" if lower_bound else "<=", passed=passed, reason=reason)
    row.update(extra)
    return row


def _validate_n_states(n_states) -> int:
    if not isinstance(n_states, (int, np.integer)) or n_states < MIN_STATES:
        raise ConfigError(f"n_states = {n_states!r}: need an integer >= {MIN_STATES}")
    return int(n_states)


# =================================================================================================
# a. random states
# =================================================================================================


def _sample_states(plant: str, rng: np.random.Generator, n: int):
    """(q, qd, tau, t) arrays, ranges covering the paper's runs."""
    if plant == "manipulator":
        q = rng.uniform(-np.pi, np.pi, (n, 2))
        qd = rng.uniform(-3.0, 3.0, (n, 2))  # rad/s
        tau = rng.uniform(-50.0, 50.0, n)  # N m, the paper's torque range (Fig. 5)
    else:
        q = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.0, 1.0, n)])
        qd = np.column_stack([rng.uniform(-10.0, 10.0, n), rng.uniform(-1.0, 1.0, n)])
        tau = rng.uniform(-2.0, 2.0, n)  # N m
    t = rng.uniform(0.0, 20.0, n)  # s, for the disturbance
    return q, qd, tau, t


def _set_state(model, data, vadr, qadr, q, qd, *, tau=0.0, qfrc=None, t=0.0):
    import mujoco

    data.qpos[:] = model.qpos0
    data.qvel[:] = 0.0
    data.qpos[qadr] = q
    data.qvel[vadr] = qd
    data.ctrl[:] = tau
    data.qfrc_applied[:] = 0.0
    if qfrc is not None:
        data.qfrc_applied[vadr] = qfrc
    data.time = t
    mujoco.mj_forward(model, data)


def _analytic_accel(mod, q, qd, tau, t, p, *, gravity_on, **kw):
    """forward_dynamics, with G removed when gravity is off.

    The cart has no gravity-off parameter (g > 0 is validated), so with MuJoCo's
    gravity zeroed the analytic G is removed by hand: D^-1 ([tau,0] - Cqd + G - ...) =
    forward_dynamics + D^-1 G. For the manipulator's horizontal mode G is 0 already.
    """
    qdd = mod.forward_dynamics(q, qd, tau, t, p, **kw)
    if not gravity_on:
        qdd = qdd + np.linalg.solve(mod.mass_matrix(q, p), mod.gravity(q, p))
    return qdd


def _unmodelled_inertia(plant: str, model) -> np.ndarray:
    """diag over [q_c, q_n] of what MuJoCo's D has beyond the analytic D(q).

    The cart's bob is a point mass in eq (52), but MuJoCo needs a positive body
    inertia (1e-12 kg m^2 in the MJCF, read here from the compiled model). It is
    1e-12 in D, but 8e-11 relative to m l^2, i.e. ~2e-8 rad/s^2 at |theta_dd| ~ 250 rad/s^2,
    so the forward-acceleration reference carries it (the raw figure is reported too).
    """
    import mujoco

    if plant != "vibro-cart":
        return np.zeros((2, 2))
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pendulum")
    return np.diag([float(model.body_inertia[bid][1]), 0.0])  # hinge axis is -y


def _random_state_cases(plant: str):
    """Per gravity setting: (gravity on?, label, params for D and bias, for forward
    acceleration, for the passive-force case).

    Manipulator: "printed" (gravity in the arm's plane) vs the default
    "horizontal" MJCF, whose -z gravity must give no joint torque (it is *not*
    zeroed). Cart: MuJoCo's gravity zeroed for "off". The cart's D and bias come
    from the contact model (DOFs cart_x, cart_z, pendulum; compared on [theta, x]);
    its forward acceleration from the Coulomb variant, because contact makes the
    cart's acceleration a constraint problem.
    """
    if plant == "manipulator":
        cases = []
        for mode in ("printed", "horizontal"):
            base = ManipulatorParams(gravity=mode)
            off = dataclasses.replace(base, c1=0.0, c2=0.0, a1=0.0, a2=0.0)
            passive = dataclasses.replace(base, c1=0.0, c2=0.0, fv1=0.3, fv2=0.15)
            cases.append((mode == "printed", f"gravity {mode}", base, off, passive))
        return cases
    base = VibroCartParams()
    off = VibroCartParams(friction_model="coulomb", mu=0.0, a1=0.0, a2=0.0)
    passive = VibroCartParams(friction_model="coulomb", mu=0.0, k=0.05, c=0.01, fv_cart=0.02)
    return [(True, "gravity on", base, off, passive), (False, "gravity off", base, off, passive)]


PASSIVE_TERMS = {"manipulator": "viscous fv", "vibro-cart": "hinge k and c, cart viscous"}


def _raw_note(plant, raw):
    return f"; with bob inertia 0: {raw:.1e}" if plant == "vibro-cart" else ""


def check_random_states(plant: str, *, n_states: int = 200, seed: int = 0) -> dict:
    """Mass matrix, bias and forward acceleration at ``n_states`` seeded random states."""
    import mujoco

    n_states = _validate_n_states(n_states)
    pl = get_plant(plant)
    mod = pl.module
    q, qd, tau, t = _sample_states(plant, np.random.default_rng(seed), n_states)
    rows, details = [], {"n_states": n_states, "seed": seed}
    for gravity_on, case, p_terms, p_fwd, p_passive in _random_state_cases(plant):
        models = {}
        for key, p in (("terms", p_terms), ("fwd", p_fwd), ("passive", p_passive)):
            model = pl.load_model(p)
            if not gravity_on and plant == "vibro-cart":
                model.opt.gravity[:] = 0.0
            models[key] = (model, mujoco.MjData(model), *pl.addresses(model))
        err = {"D": 0.0, "bias": 0.0, "fwd": 0.0, "passive": 0.0}
        model, data, qadr, vadr = models["terms"]
        full = np.zeros((model.nv, model.nv))
        for i in range(n_states):
            _set_state(model, data, vadr, qadr, q[i], qd[i])
            mujoco.mj_fullM(model, data, full)
            D = mod.mass_matrix(q[i], p_terms)
            err["D"] = max(err["D"], np.abs(full[np.ix_(vadr, vadr)] - D).max())
            b = mod.bias(q[i], qd[i], p_terms)
            if not gravity_on:
                b = b - mod.gravity(q[i], p_terms)  # zero for the manipulator's horizontal mode
            err["bias"] = max(err["bias"], np.abs(data.qfrc_bias[vadr] - b).max())
        for key, p, kw in (
            ("fwd", p_fwd, dict(with_friction=False, with_disturbance=False)),
            ("passive", p_passive, dict(with_friction=True, with_disturbance=True)),
        ):
            model, data, qadr, vadr = models[key]
            extra = _unmodelled_inertia(plant, model)
            raw = 0.0
            for i in range(n_states):
                # The paper's disturbance is on the left-hand side: MuJoCo gets -tau_d(t).
                qfrc = -mod.disturbance(t[i], p) if kw["with_disturbance"] else None
                _set_state(model, data, vadr, qadr, q[i], qd[i], tau=tau[i], qfrc=qfrc, t=t[i])
                ref = _analytic_accel(mod, q[i], qd[i], tau[i], t[i], p, gravity_on=gravity_on,
                                      **kw)
                raw = max(raw, np.abs(data.qacc[vadr] - ref).max())
                # D_an qdd_an = rhs, so the same rhs with MuJoCo's extra bob inertia gives:
                D = mod.mass_matrix(q[i], p)
                ref = np.linalg.solve(D + extra, D @ ref)
                err[key] = max(err[key], np.abs(data.qacc[vadr] - ref).max())
            err[key + "_point_mass_D"] = raw
        kw = dict(reason=REASON_TERMS)
        rows += [
            _row("mass matrix", case, "mj_fullM vs D(q)", err["D"], TOL_TERMS, **kw),
            _row("bias", case, "qfrc_bias vs C(q,qd)qd + G(q)", err["bias"], TOL_TERMS, **kw),
            _row("forward accel", case, "qacc vs forward_dynamics (friction, dist. off)"
                 + _raw_note(plant, err["fwd_point_mass_D"]), err["fwd"], TOL_TERMS, **kw),
            _row("forward accel", case + ", viscous+dist",
                 f"qacc vs forward_dynamics ({PASSIVE_TERMS[plant]}, qfrc_applied=-tau_d)"
                 + _raw_note(plant, err["passive_point_mass_D"]), err["passive"], TOL_TERMS, **kw),
        ]
        details[case] = {k: float(v) for k, v in err.items()}
    return {"plant": plant, "check": "random_states", "rows": rows, "details": details}


# =================================================================================================
# b. open-loop trajectories
# =================================================================================================


def _traj_setup(plant: str):
    """Paper's initial state, an open-loop torque and the run length."""
    if plant == "manipulator":
        # q(0) = [0.09, -0.09], qd(0) = 0 (Sec. 4.1)
        return np.array([0.09, -0.09]), np.zeros(2), (lambda t: 2.0 * math.sin(1.3 * t)), 3.0
    # theta(0) = pi/3, x(0) = 0, at rest (Sec. 4.2): the pendulum falls, swings through the bottom
    return np.array([np.pi / 3, 0.0]), np.zeros(2), (lambda t: 0.05 * math.sin(2.0 * t)), 3.0


TRAJ_TORQUE = {"manipulator": "tau = 2 sin(1.3 t) N m", "vibro-cart": "tau = 0.05 sin(2 t) N m"}


def _traj_params(plant: str, case: str):
    friction = case == "friction"
    disturbance = case in ("disturbance", "friction")
    if plant == "manipulator":
        p = ManipulatorParams()
        if not friction:
            p = dataclasses.replace(p, c1=0.0, c2=0.0)
        coulomb = np.array([p.c1, p.c2])
    else:
        p = VibroCartParams(friction_model="coulomb")
        if not friction:
            p = dataclasses.replace(p, mu=0.0)
        coulomb = np.array([0.0, p.coulomb_force])
    if not disturbance:
        p = dataclasses.replace(p, a1=0.0, a2=0.0)
    return p, coulomb


def integrate_stick_slip(mod, p_smooth, coulomb, tau_fn, y0, t_grid, *, with_disturbance,
                         extra_inertia=None, rtol=1e-12, atol=1e-13, max_step=5e-3):
    """The analytic ODE with exact Coulomb friction (stick and slip), by event-based DOP853.

    D qdd + h(q, qd, t) + F = [tau, 0] with F_i = c_i sgn(qd_i) while joint i slides
    and |F_i| <= c_i (whatever holds it, qdd_i = 0) while it sticks. ``p_smooth`` are
    the params without Coulomb friction (viscous, stiffness, disturbance stay in
    ``forward_dynamics``); ``coulomb`` the c_i. With all c_i = 0 this is one plain
    solve_ivp run. ``extra_inertia`` (2x2) is added to D(q) on the left-hand side
    (MuJoCo's bob inertia for the cart, see :func:`_unmodelled_inertia`). Returns the
    states at ``t_grid``, shape (len(t_grid), 4), and the number of stick/slip events.
    """
    n = 2
    coulomb = np.asarray(coulomb, dtype=float)
    extra = np.zeros((n, n)) if extra_inertia is None else np.asarray(extra_inertia, dtype=float)

    def smooth_accel(t, q, qd):
        return mod.forward_dynamics(q, qd, tau_fn(t), t, p_smooth, with_friction=True,
                                    with_disturbance=with_disturbance)

    def solve_mode(t, y, stuck, sign):
        """qdd and the holding force on the stuck joints, for a mode (stuck set, slide signs)."""
        q, qd = y[:n], y[n:]
        D = mod.mass_matrix(q, p_smooth)
        a0 = smooth_accel(t, q, qd)  # qdd without Coulomb: D a0 = rhs
        rhs = D @ a0 - np.where(stuck, 0.0, coulomb * sign)
        Dm = D + extra
        # unknowns: qdd_j (j free), F_i (i stuck); rows: Dm qdd + F_stuck = rhs
        A = np.zeros((n, n))
        for j in range(n):
            if stuck[j]:
                A[j, j] = 1.0  # column of F_j
            else:
                A[:, j] = Dm[:, j]
        x = np.linalg.solve(A, rhs)
        qdd = np.where(stuck, 0.0, x)
        force = np.where(stuck, x, 0.0)
        return qdd, force

    def resolve(t, y, stuck, sign):
        """Release the stuck joints whose holding force exceeds c_i (sliding the way it pushes)."""
        for _ in range(n + 1):
            _, force = solve_mode(t, y, stuck, sign)
            over = stuck & (np.abs(force) > coulomb * (1.0 + 1e-12))
            if not over.any():
                return stuck, sign
            i = int(np.argmax(np.where(over, np.abs(force) - coulomb, -np.inf)))
            stuck = stuck.copy()
            sign = sign.copy()
            stuck[i] = False
            sign[i] = np.sign(force[i])
        return stuck, sign

    y = np.array(y0, dtype=float)
    has_c = coulomb > 0
    stuck = has_c & (y[n:] == 0.0)
    sign = np.sign(y[n:])
    t0, t_end = float(t_grid[0]), float(t_grid[-1])
    stuck, sign = resolve(t0, y, stuck, sign)
    out = np.full((len(t_grid), 2 * n), np.nan)
    events_seen = zero_len = 0
    while True:
        def rhs(t, yy, stuck=stuck, sign=sign):
            qdd, _ = solve_mode(t, yy, stuck, sign)
            return np.concatenate([np.where(stuck, 0.0, yy[n:]), qdd])

        evs = []
        for i in range(n):
            if not has_c[i]:
                continue
            if stuck[i]:
                def ev(t, yy, i=i, stuck=stuck, sign=sign):
                    _, force = solve_mode(t, yy, stuck, sign)
                    return abs(force[i]) - coulomb[i]
                ev.direction = 1.0
            else:
                def ev(t, yy, i=i):
                    return yy[n + i]
                ev.direction = -float(sign[i])  # velocity returning to zero
            ev.terminal = True
            ev.joint = i
            evs.append(ev)
        # max_step: a stuck phase has a zero derivative, and DOP853 would step over
        # whole stick/slip cycles of the holding force without noticing its events.
        sol = solve_ivp(rhs, (t0, t_end), y, method="DOP853", rtol=rtol, atol=atol,
                        events=evs or None, dense_output=True, max_step=max_step)
        if not sol.success:
            raise RuntimeError(f"stick-slip integration failed: {sol.message}")
        t1 = float(sol.t[-1])
        mask = (t_grid >= t0) & (t_grid <= t1)
        if mask.any():
            out[mask] = sol.sol(t_grid[mask]).T
        if t1 >= t_end or sol.status != 1:
            break
        events_seen += 1
        y = sol.y[:, -1].copy()
        fired = [ev.joint for ev, te in zip(evs, sol.t_events) if len(te)]
        _, force = solve_mode(t1, y, stuck, sign)
        stuck, sign = stuck.copy(), sign.copy()
        for i in fired:
            if stuck[i]:  # holding force reached c_i: break away the way it pushes
                stuck[i] = False
                sign[i] = np.sign(force[i])
            else:  # came to rest: try sticking
                y[n + i] = 0.0
                stuck[i] = True
        stuck, sign = resolve(t1, y, stuck, sign)
        zero_len = zero_len + 1 if t1 - t0 < 1e-12 else 0
        if zero_len > 10:
            raise RuntimeError(f"stick-slip integration stalled at t = {t1:.6g} s (chattering)")
        t0 = t1
    return out, events_seen


def _mujoco_open_loop(plant, p, tau_fn, q0, qd0, dt, t_grid, *, per_stage: bool,
                      friction_timeconst: float | None = None):
    """MuJoCo RK4 run; the torque and -tau_d are set at every RK4 stage time
    (``mjcb_control``) when ``per_stage``, else once before each mj_step (held).
    ``friction_timeconst`` overrides the frictionloss constraints' solref time constant."""
    import mujoco

    pl = get_plant(plant)
    mod = pl.module
    model = pl.load_model(p, timestep=dt, integrator="rk4")
    if friction_timeconst is not None:
        model.dof_solref[:, 0] = friction_timeconst
    data = mujoco.MjData(model)
    qadr, vadr = pl.addresses(model)
    data.qpos[qadr] = q0
    data.qvel[vadr] = qd0
    mujoco.mj_forward(model, data)

    def force(m, d):
        d.ctrl[0] = tau_fn(d.time)
        d.qfrc_applied[vadr] = -mod.disturbance(d.time, p)

    steps = np.rint(t_grid / dt).astype(int)
    if np.any(np.abs(steps * dt - t_grid) > 1e-9):
        raise ConfigError(f"report grid is not a multiple of dt = {dt}")
    out = np.empty((len(t_grid), 4))
    k = 0
    if per_stage:
        mujoco.set_mjcb_control(force)
    try:
        for j, s in enumerate(steps):
            while k < s:
                if not per_stage:
                    force(model, data)
                mujoco.mj_step(model, data)
                k += 1
            out[j] = np.concatenate([data.qpos[qadr], data.qvel[vadr]])
    finally:
        if per_stage:
            mujoco.set_mjcb_control(None)
    return out


def _order(dts, errs, floor):
    """Least-squares slope of log(err) vs log(dt), over the errors above ``floor``."""
    dts, errs = np.asarray(dts), np.asarray(errs)
    ok = errs > floor
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(dts[ok]), np.log(errs[ok]), 1)[0])


ORDER_WHAT = f"slope of log err vs log dt, errors > {ORDER_FLOOR:g}"

TRAJ_CASES = (
    # (case, forcing per RK4 stage?)
    ("smooth", True),
    ("smooth", False),
    ("disturbance", True),
    ("disturbance", False),
    ("friction", True),
)


def check_trajectories(plant: str, *, duration: float | None = None, dts=DEFAULT_DTS,
                       report_times=(1.0, 2.0, 3.0)) -> dict:
    """Open-loop MuJoCo RK4 vs the tightly integrated analytic ODE (see module doc).

    Cases: no friction/disturbance ("smooth"), with the disturbance, and with
    Coulomb friction plus disturbance (analytic: exact stick-slip). The torque and
    -tau_d are either evaluated at each RK4 stage time (``mjcb_control``: RK4 stays
    4th order) or set once before each ``mj_step`` as the runner does (RK4 then
    holds them over the step: a first-order hold, so the error is ~dt).
    Errors: max over a 0.2 s grid of |q - q_ode| (rad for angles, m for x).
    """
    pl = get_plant(plant)
    q0, qd0, tau_fn, T = _traj_setup(plant)
    T = float(duration or T)
    grid_step = 0.2  # s; a multiple of every dt used
    t_grid = np.round(np.arange(0.0, T + 1e-9, grid_step), 12)
    report_times = [float(r) for r in report_times if r <= T + 1e-9] or [float(t_grid[-1])]
    rows, details = [], {"duration": T, "dts": list(dts), "q0": q0.tolist(),
                         "torque": TRAJ_TORQUE[plant], "error_floor": ORDER_FLOOR,
                         "reference": "DOP853 rtol 1e-12 atol 1e-13, event-based stick-slip",
                         "cases": {}}
    refs = {}
    extra = None
    for case, per_stage in TRAJ_CASES:
        p, coulomb = _traj_params(plant, case)
        if extra is None:
            extra = _unmodelled_inertia(plant, pl.load_model(p))
        if case not in refs:
            p_smooth = p
            if case == "friction":
                p_smooth = (dataclasses.replace(p, c1=0.0, c2=0.0) if plant == "manipulator"
                            else dataclasses.replace(p, mu=0.0))
            refs[case] = integrate_stick_slip(
                pl.module, p_smooth, coulomb, tau_fn, np.concatenate([q0, qd0]), t_grid,
                with_disturbance=case != "smooth", extra_inertia=extra)
        ref, n_events = refs[case]
        errs, errs_v, at_times = [], [], {}
        for dt in dts:
            sim = _mujoco_open_loop(plant, p, tau_fn, q0, qd0, dt, t_grid, per_stage=per_stage)
            e = np.abs(sim - ref)
            errs.append(float(e[:, :2].max()))
            errs_v.append(float(e[:, 2:].max()))
            at_times[f"{dt:g}"] = {
                f"{r:g}": float(e[np.argmin(np.abs(t_grid - r)), :2].max()) for r in report_times}
        order = _order(dts, errs, ORDER_FLOOR)
        forcing = "per RK4 stage" if per_stage else "held per step"
        label = f"{case}, {forcing}"
        details["cases"][label] = {
            "max_q_err": dict(zip([f"{d:g}" for d in dts], errs)),
            "max_qd_err": dict(zip([f"{d:g}" for d in dts], errs_v)),
            "q_err_at": at_times, "order": order, "stick_slip_events": n_events,
            "pairwise_order": {f"{a:g}->{b:g}": _order((a, b), (ea, eb), ORDER_FLOOR)
                               for a, b, ea, eb in zip(dts, dts[1:], errs, errs[1:])},
        }
        what = (f"max|q-q_ode| {T:g} s; dt {dts[0]:g}: {errs[0]:.1e} .. {dts[-1]:g}: "
                f"{errs[-1]:.1e}; order {order:.2f}")
        if case == "friction":
            rows.append(_row("trajectory", label + ", stick-slip ODE", what, errs[-1],
                             TOL_TRAJ_FRICTION[plant], unit="rad/m", reason=REASON_TRAJ_FRICTION,
                             order=order))
            # The same at the finest step with a stiff frictionloss constraint: the gap
            # above closes, so it is the constraint's softness, not the model.
            tc = 2.0 * dts[-1]  # the stiffest MuJoCo allows (solref >= 2 dt)
            sim = _mujoco_open_loop(plant, p, tau_fn, q0, qd0, dts[-1], t_grid, per_stage=True,
                                    friction_timeconst=tc)
            e_stiff = float(np.abs(sim - ref)[:, :2].max())
            details["cases"][label]["stiff_solref"] = {"timeconst": tc, "max_q_err": e_stiff}
            rows.append(_row("trajectory", f"{label}, solref {tc:g} s",
                             f"as above, frictionloss time constant {tc:g} s (default 0.02)",
                             e_stiff, TOL_TRAJ_FRICTION_STIFF_PER_TC[plant] * tc, unit="rad/m",
                             reason=REASON_TRAJ_FRICTION_STIFF))
        elif per_stage:
            rows.append(_row("trajectory", label, what, errs[-1], TOL_TRAJ_SMOOTH, unit="rad/m",
                             reason=REASON_TRAJ_SMOOTH))
            rows.append(_row("order", label, ORDER_WHAT,
                             order, MIN_ORDER_SMOOTH, reason=REASON_ORDER, lower_bound=True))
        else:
            rows.append(_row("trajectory", label, what, errs[-1],
                             TOL_TRAJ_HELD_PER_DT[plant] * dts[-1],
                             unit="rad/m", reason=REASON_TRAJ_HELD))
            rows.append(_row("order", label, ORDER_WHAT,
                             order, MIN_ORDER_HELD, reason=REASON_TRAJ_HELD, lower_bound=True))
    return {"plant": plant, "check": "trajectories", "rows": rows, "details": details}


# =================================================================================================
# =================================================================================================
# c. the cart's friction: creep and net travel under a prescribed pendulum motion
# =================================================================================================


@dataclasses.dataclass(frozen=True)
class PendulumMotion:
    """theta(t) = theta_c + s(t) (Q / w^2) [sin(w t) + (beta / 4) cos(2 w t)] - s(t) Q beta/(4w^2).

    Its acceleration (after the ramp s) is -Q [sin(w t) + beta cos(2 w t)]: with
    beta > 0 the positive peaks of the drive force m l theta_ddot (1 + beta) are
    larger than the negative ones (1 - beta): a slow stroke and a fast return.
    ``s`` is a C2 quintic ramp from 0 to 1 over ``ramp`` seconds, so the motion
    starts at rest at theta_c.
    """

    Q: float  # rad/s^2, acceleration amplitude
    w: float = 2.0 * np.pi  # rad/s
    beta: float = 0.0  # 1, asymmetry
    theta_c: float = 0.0  # rad, centre (upright)
    ramp: float = 1.0  # s

    def sample(self, t):
        """(theta, theta_dot, theta_ddot) on an array of times (the same formulas as ``__call__``)."""
        t = np.asarray(t, dtype=float)
        w, Q, b = self.w, self.Q, self.beta
        u = w * t
        A = Q / w**2
        h = A * (np.sin(u) + 0.25 * b * (np.cos(2 * u) - 1.0))
        hd = A * w * (np.cos(u) - 0.5 * b * np.sin(2 * u))
        hdd = -Q * (np.sin(u) + b * np.cos(2 * u))
        r = np.clip(t / self.ramp, 0.0, 1.0)
        s = r**3 * (10 - 15 * r + 6 * r**2)
        sd = 30 * r**2 * (1 - r) ** 2 / self.ramp
        sdd = 60 * r * (1 - r) * (1 - 2 * r) / self.ramp**2
        return (self.theta_c + s * h, sd * h + s * hd, sdd * h + 2 * sd * hd + s * hdd)

    def __call__(self, t: float):
        """(theta, theta_dot, theta_ddot) at t."""
        w, Q, b = self.w, self.Q, self.beta
        u = w * t
        A = Q / w**2
        h = A * (math.sin(u) + 0.25 * b * (math.cos(2 * u) - 1.0))
        hd = A * w * (math.cos(u) - 0.5 * b * math.sin(2 * u))
        hdd = -Q * (math.sin(u) + b * math.cos(2 * u))
        if t >= self.ramp:
            s, sd, sdd = 1.0, 0.0, 0.0
        elif t <= 0.0:
            s, sd, sdd = 0.0, 0.0, 0.0
        else:
            r = t / self.ramp
            s = r**3 * (10 - 15 * r + 6 * r**2)
            sd = 30 * r**2 * (1 - r) ** 2 / self.ramp
            sdd = 60 * r * (1 - r) * (1 - 2 * r) / self.ramp**2
        return (self.theta_c + s * h, sd * h + s * hd, sdd * h + 2 * sd * hd + s * hdd)


def cart_motions(p: VibroCartParams | None = None) -> dict[str, PendulumMotion]:
    """The two prescribed motions, drive force peaks at nominally 0.8x and 2x mu (M + m) g.

    The ramp and the theta_dot^2 term raise the peaks to 0.89x and 2.13x (reported
    by :func:`check_cart_friction`); the supra-threshold motion's negative peaks stay
    at 0.67x, so the cart slides one way only.
    """
    p = p or VibroCartParams()
    ml = p.m * p.l
    limit = p.coulomb_force
    return {
        "sub-threshold": PendulumMotion(Q=0.8 * limit / ml, beta=0.0),
        "supra-threshold": PendulumMotion(Q=2.0 * limit / (ml * 1.5), beta=0.5),
    }


@dataclasses.dataclass(frozen=True)
class ReferenceMotion:
    """The cart's theta_d (:func:`umsnn_mj.sim.reference.theta_reference`) as a prescribed motion."""

    config: CartReferenceConfig = CartReferenceConfig()
    theta0: float = float(np.pi / 3)

    def sample(self, t):
        return theta_reference(np.asarray(t, dtype=float), self.theta0, self.config)

    def __call__(self, t: float):
        th, thd, thdd = self.sample(np.array([float(t)]))
        return float(th[0]), float(thd[0]), float(thdd[0])


SS_STEP = 2e-5  # s, grid of the stick-slip reference (the cart runner's step); error O(h^2)


def analytic_stick_slip_cart(motion, p: VibroCartParams, duration: float, *,
                             normal: str = "contact", step: float = SS_STEP) -> dict:
    """The cart row of eq (52) with dry friction, theta(t) prescribed: the package's one
    stick-slip integrator (:mod:`umsnn_mj.plants.stick_slip`, the one that builds x_d).

    (M + m) xdd = P(t) - f, P = drive_force(theta, thd, thdd); the cart sticks while
    xdot = 0 and |P| <= mu N, else slides with f = mu N sgn(xdot). N is
    ``normal_force(...)`` (``normal="contact"``) or (M + m) g (``"constant"``).
    ``motion.sample(t)`` gives theta and its derivatives on the grid of ``step``.
    Returns x(T), its max |x|, the number of slips, and the grid and x on it.
    """
    if normal not in ("contact", "constant"):
        raise ConfigError(f"normal = {normal!r}: allowed contact, constant")
    n = int(round(duration / step))
    t = np.arange(n + 1) * (duration / n)
    th, thd, thdd = motion.sample(t)
    x, _, _, slips = stick_slip.integrate(t, th, thd, thdd, p,
                                          normal="dynamic" if normal == "contact" else "static")
    return {"x_end": float(x[-1]), "x_max": float(np.abs(x).max()), "slips": slips, "t": t, "x": x}


# Friction settings for the MuJoCo cart: (label, friction_model, cone, noslip_iterations)
CART_SETTINGS = (
    ("contact elliptic+noslip20 (default)", "contact", None, None),
    ("contact elliptic, noslip 0", "contact", "elliptic", 0),
    ("contact pyramidal, noslip 0", "contact", "pyramidal", 0),
    ("contact pyramidal+noslip20", "contact", "pyramidal", 20),
    ("coulomb variant (frictionloss)", "coulomb", None, None),
)
KP, KD = 1e4, 2e2  # 1/s^2, 1/s: computed-torque gains (critically damped, 100 rad/s)


def simulate_prescribed_cart(motion, p: VibroCartParams, duration: float, *, cone=None,
                             noslip_iterations=None, timestep=None, settle: float = 0.3) -> dict:
    """MuJoCo cart whose pendulum follows ``motion`` (``motion.sample(t)`` on the step grid) by a
    stiff computed-torque law.

    tau = m l^2 (thdd_r + Kp e + Kd e_dot) - m l cos(th) xdd - m g l sin(th) + k th + c thd,
    the pendulum row of eq (52) with the cart acceleration of the previous step.
    The cart first settles on the floor for ``settle`` s with the pendulum held
    at theta_r(0); x is then measured from where it is.
    """
    import mujoco

    pl = get_plant("vibro-cart")
    model = pl.load_model(p, timestep=timestep, cone=cone, noslip_iterations=noslip_iterations)
    data = mujoco.MjData(model)
    (qth, qx), (vth, vx) = pl.addresses(model)
    dt = model.opt.timestep
    th0 = motion(0.0)[0]
    data.qpos[qth] = th0
    mujoco.mj_forward(model, data)
    ml, ml2, mgl = p.m * p.l, p.m * p.l**2, p.m * p.g * p.l

    def torque(ref, xdd):
        th, thd = data.qpos[qth], data.qvel[vth]
        v = ref[2] + KP * (ref[0] - th) + KD * (ref[1] - thd)
        return ml2 * v - ml * math.cos(th) * xdd - mgl * math.sin(th) + p.k * th + p.c * thd

    hold = (th0, 0.0, 0.0)
    for _ in range(int(round(settle / dt))):
        data.ctrl[0] = torque(hold, data.qacc[vx])
        mujoco.mj_step(model, data)
    x0 = float(data.qpos[qx])
    n = int(round(duration / dt))
    xs = np.empty(n + 1)
    xs[0] = 0.0
    track = 0.0
    th_r, thd_r, thdd_r = (a.tolist() for a in motion.sample(np.arange(n + 1) * dt))
    for k in range(n):
        data.ctrl[0] = torque((th_r[k], thd_r[k], thdd_r[k]), data.qacc[vx])
        mujoco.mj_step(model, data)
        xs[k + 1] = data.qpos[qx] - x0
        track = max(track, abs(th_r[k + 1] - data.qpos[qth]))
    return {"x_end": float(xs[-1]), "x_max": float(np.abs(xs).max()), "track_err": track,
            "timestep": dt, "t": np.arange(n + 1) * dt, "x": xs}


def _drift(t, x, period, ramp):
    """Change of the cycle-mean of x from the first full cycle after the ramp to the last one.

    Separates creep (a cumulative drift) from the soft contact's elastic, periodic
    excursion at the drive frequency.
    """
    t_first = ramp
    t_last = t[-1] - period
    if t_last < t_first + period - 1e-9:
        return float("nan")
    first = x[(t >= t_first) & (t < t_first + period)].mean()
    last = x[(t >= t_last) & (t <= t[-1])].mean()
    return float(last - first)


def check_cart_friction(*, duration: float = 5.0, settings=CART_SETTINGS, timestep=None) -> dict:
    """Creep (sub-threshold motion) and net travel (supra-threshold) of each friction model.

    Rows with a tolerance are the defaults (the contact model as shipped and the
    Coulomb variant); the other cone/noslip settings are reported for comparison.
    """
    p = VibroCartParams()
    motions = cart_motions(p)
    rows = []
    details = {"duration": duration, "limit_N": p.coulomb_force, "gains": [KP, KD], "motions": {},
               "models": {}}
    for mname, motion in motions.items():
        ts = np.linspace(0.0, duration, 20001)
        Pmax = float(np.abs(vibro_cart.drive_force(*motion.sample(ts), p)).max())
        Nmin = float(vibro_cart.normal_force(*motion.sample(ts), p).min())
        details["motions"][mname] = {"Q": motion.Q, "w": motion.w, "beta": motion.beta,
                                     "ramp": motion.ramp, "max_drive_N": Pmax,
                                     "max_drive_over_limit": Pmax / p.coulomb_force,
                                     "min_normal_N": Nmin}
    sub_ratio = details["motions"]["sub-threshold"]["max_drive_over_limit"]
    sup_ratio = details["motions"]["supra-threshold"]["max_drive_over_limit"]
    analytic = {}
    for normal in ("contact", "constant"):
        for mname, motion in motions.items():
            r = analytic_stick_slip_cart(motion, p, duration, normal=normal)
            analytic[(normal, mname)] = r
            details["models"].setdefault(f"analytic stick-slip, N {normal}", {})[mname] = {
                "x_end": r["x_end"], "x_max": r["x_max"], "slips": r["slips"]}
    for label, fm, cone, noslip in settings:
        pp = dataclasses.replace(p, friction_model=fm)
        normal = "contact" if fm == "contact" else "constant"
        res = {}
        for mname, motion in motions.items():
            r = simulate_prescribed_cart(motion, pp, duration, cone=cone,
                                         noslip_iterations=noslip, timestep=timestep)
            ref = analytic[(normal, mname)]
            res[mname] = {"x_end": r["x_end"], "x_max": r["x_max"],
                          "drift": _drift(r["t"], r["x"], 2 * np.pi / motion.w, motion.ramp),
                          "track_err": r["track_err"], "timestep": r["timestep"],
                          "analytic_x_end": ref["x_end"],
                          "diff_vs_analytic": r["x_end"] - ref["x_end"]}
        details["models"][label] = res
        sub, sup = res["sub-threshold"], res["supra-threshold"]
        checked = label in CART_CHECKED
        info = "reported for comparison (not a default)"
        rows.append(_row("cart creep", label,
                         f"drift of the cycle mean of x, drive <= {sub_ratio:.2f} limit",
                         abs(sub["drift"]), TOL_DRIFT if checked else float("inf"), unit="m",
                         reason=REASON_DRIFT if checked else info))
        rows.append(_row("cart excursion", label,
                         f"max|x| over {duration:g} s, x({duration:g} s) = {sub['x_end']:+.2e} m",
                         sub["x_max"], CART_CHECKED.get(label, float("inf")), unit="m",
                         reason=REASON_EXCURSION if checked else info))
        ref = analytic[(normal, "supra-threshold")]["x_end"]
        tol = TOL_TRAVEL_REL * abs(ref) + 1e-5
        rows.append(_row("cart travel", label,
                         f"x(T) {sup['x_end']:+.5f} m vs stick-slip N {normal} {ref:+.5f} m "
                         f"(drive {sup_ratio:.2f} limit)",
                         abs(sup["x_end"] - ref), tol if checked else float("inf"), unit="m",
                         reason=REASON_TRAVEL if checked else info))
    # one cycle of the default reference (its reversal is what the sinusoids above do not have)
    cyc = ReferenceMotion()
    period = cyc.config.period
    for label, fm, cone, noslip in settings:
        if label not in CART_CHECKED:
            continue
        normal = "contact" if fm == "contact" else "constant"
        ref = analytic_stick_slip_cart(cyc, p, period, normal=normal)
        r = simulate_prescribed_cart(cyc, dataclasses.replace(p, friction_model=fm), period,
                                     cone=cone, noslip_iterations=noslip, timestep=timestep)
        rel = r["x_end"] / ref["x_end"] - 1.0
        details["models"][label]["default cycle"] = {
            "x_end": r["x_end"], "analytic_x_end": ref["x_end"], "slips": ref["slips"],
            "rel_diff_vs_analytic": rel, "track_err": r["track_err"]}
        rows.append(_row("cart travel", f"{label}, default theta_d",
                         f"one {period:g} s cycle: x {r['x_end']:+.5f} m vs stick-slip N {normal} "
                         f"{ref['x_end']:+.5f} m (relative)", abs(rel), TOL_CYCLE_REL,
                         reason=REASON_CYCLE))
    a_c = analytic[("contact", "supra-threshold")]["x_end"]
    a_k = analytic[("constant", "supra-threshold")]["x_end"]
    details["analytic_contact_minus_constant"] = a_c - a_k
    for normal in ("contact", "constant"):
        r = analytic[(normal, "sub-threshold")]
        rows.append(_row("cart creep", f"analytic stick-slip, N {normal}",
                         "max|x| (drive below mu N: must stay 0)", r["x_max"], 1e-12, unit="m",
                         reason="the stick-slip model sticks exactly below the limit"))
    return {"plant": "vibro-cart", "check": "cart_friction", "rows": rows, "details": details}


# =================================================================================================
# the command
# =================================================================================================


def run_checks(*, plants, n_states: int = 200, seed: int = 0, fast: bool = False) -> list[dict]:
    """All checks for ``plants``; ``fast`` shortens the trajectory and friction runs (tests)."""
    n_states = _validate_n_states(n_states)
    results = []
    for name in plants:
        get_plant(name)  # ConfigError naming the allowed plants
        results.append(check_random_states(name, n_states=n_states, seed=seed))
        if fast:
            results.append(check_trajectories(name, duration=1.6, dts=(2e-2, 1e-2, 5e-3, 2.5e-3),
                                              report_times=(1.0,)))
        else:
            results.append(check_trajectories(name))
        if name == "vibro-cart":
            # >= 3 s: the creep figure compares the first and the last full cycle after the ramp
            results.append(check_cart_friction(duration=3.0 if fast else 5.0))
    return results


def _fmt(x: float) -> str:
    if x == float("inf"):
        return "-"
    if not np.isfinite(x):
        return "nan"
    return f"{x:.2e}"


def format_table(results: list[dict]) -> str:
    """The human-readable table: one line per row, the reasons listed once below."""
    lines = []
    reasons: dict[str, int] = {}
    header = f"{'check':<14} {'case':<44} {'value':>9} {'':2} {'tol':>9} {'':4} {'':>2}  what"
    for res in results:
        lines.append(f"== {res['plant']}: {res['check']} ==")
        lines.append(header)
        for r in res["rows"]:
            key = reasons.setdefault(r["reason"], len(reasons) + 1)
            status = "info" if r["tol"] == float("inf") else ("pass" if r["passed"] else "FAIL")
            lines.append(
                f"{r['check']:<14} {r['case']:<44} {_fmt(r['error']):>9} {r['bound']:2} "
                f"{_fmt(r['tol']):>9} {status:4} [{key}] {r['what']}")
        lines.append("")
    lines.append("Tolerance reasons:")
    for text, key in reasons.items():
        lines.append(f"  [{key}] {text}")
    return "\n".join(lines)


def _jsonable(obj):
    """Plain JSON types, NaN/inf as null (they are not valid JSON)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_json(path, payload) -> None:
    """Write atomically: a temp file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "x") as fh:  # ordinary permissions (umask), unlike mkstemp's 0600
            json.dump(_jsonable(payload), fh, indent=1, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def crosscheck_cli(*, plants, json_path=None, n_states: int = 200, seed: int = 0,
                   fast: bool = False) -> int:
    """``umsnn-mj crosscheck``: print the table, write JSON if asked, 0 or ToleranceError."""
    n_states = _validate_n_states(n_states)
    plants = list(plants)
    results = run_checks(plants=plants, n_states=n_states, seed=seed, fast=fast)
    print(format_table(results))
    failed = [f"{res['plant']} {r['check']} ({r['case']}): {_fmt(r['error'])} vs {_fmt(r['tol'])}"
              for res in results for r in res["rows"] if not r["passed"]]
    if json_path is not None:
        write_json(json_path, {"plants": plants, "n_states": n_states, "seed": seed,
                               "passed": not failed, "results": results})
    if failed:
        more = f" (+{len(failed) - 1} more)" if len(failed) > 1 else ""
        raise ToleranceError(f"tolerance exceeded: {failed[0]}{more}")
    print(f"all {sum(len(r['rows']) for r in results)} checks passed")
    return 0
