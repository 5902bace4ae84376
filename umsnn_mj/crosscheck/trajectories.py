"""Open-loop trajectories: MuJoCo RK4 vs the analytic ODE solved tightly, and RK4's order.

From the paper's initial states, with a small open-loop torque, MuJoCo's RK4 runs
at several time steps (:data:`DEFAULT_DTS`) and is compared with the analytic
model integrated by scipy's DOP853 at rtol 1e-12 (:func:`integrate_stick_slip`,
which also integrates exact Coulomb stick and slip). Cases: no friction or
disturbance ("smooth"), with the disturbance, and with Coulomb friction plus the
disturbance. The forcing is either evaluated at every RK4 stage time (RK4 then
stays 4th order) or set once per ``mj_step`` as the runner does (a first-order
hold: the error is ~dt).

The tolerances follow from that: RK4's C dt^4 at the finest step for the smooth
cases, C dt per unit of the finest step for the held forcing, and for friction a
gap that does not shrink with dt, because MuJoCo's ``frictionloss`` is a soft
constraint (shown by cutting its time constant: the gap falls in proportion).
Each ``REASON_*`` gives the measured figures and the margin.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp

from umsnn_mj.crosscheck.common import row, unmodelled_inertia
from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import get_plant
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.plants.vibro_cart import VibroCartParams

# Open-loop trajectories over a few seconds (positions, max over a 0.2 s grid):
TOL_TRAJ_SMOOTH = 1e-7
REASON_TRAJ_SMOOTH = (
    "RK4 global error C dt^4 at the finest step (measured 3e-14 arm, 1e-9 cart); the reference itself is good to ~1e-12"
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

DEFAULT_DTS = (2e-2, 1e-2, 5e-3, 2.5e-3, 1e-3, 5e-4)  # s; the runner's 1e-3 among them
ORDER_FLOOR = 1e-11  # errors below this are the reference's own accuracy, left out of the slope


def _traj_setup(plant: str):
    """Paper's initial state, an open-loop torque and the run length."""
    if plant == "manipulator":
        # q(0) = [0.09, -0.09], qd(0) = 0 (Sec. 4.1)
        return np.array([0.09, -0.09]), np.zeros(2), (lambda t: 2.0 * math.sin(1.3 * t)), 3.0
    # theta(0) = pi/3, x(0) = 0, at rest (Sec. 4.2): the pendulum falls, swings through the bottom
    return np.array([np.pi / 3, 0.0]), np.zeros(2), (lambda t: 0.05 * math.sin(2.0 * t)), 3.0


TRAJ_TORQUE = {"manipulator": "tau = 2 sin(1.3 t) N m", "vibro-cart": "tau = 0.05 sin(2 t) N m"}


def _traj_params(plant: str, case: str):
    """(params of the MuJoCo run, Coulomb forces c_i on [q_c, q_n], the same params without
    Coulomb friction: what :func:`integrate_stick_slip` integrates between its events)."""
    p = ManipulatorParams() if plant == "manipulator" else VibroCartParams(friction_model="coulomb")
    if case not in ("disturbance", "friction"):
        p = dataclasses.replace(p, a1=0.0, a2=0.0)
    if plant == "manipulator":
        smooth, coulomb = dataclasses.replace(p, c1=0.0, c2=0.0), np.array([p.c1, p.c2])
    else:
        smooth, coulomb = dataclasses.replace(p, mu=0.0), np.array([0.0, p.coulomb_force])
    if case != "friction":
        return smooth, np.zeros(2), smooth
    return p, coulomb, smooth


def integrate_stick_slip(
    mod,
    p_smooth,
    coulomb,
    tau_fn,
    y0,
    t_grid,
    *,
    with_disturbance,
    extra_inertia=None,
    rtol=1e-12,
    atol=1e-13,
    max_step=5e-3,
):
    """The analytic ODE with exact Coulomb friction (stick and slip), by event-based DOP853.

    D qdd + h(q, qd, t) + F = [tau, 0] with F_i = c_i sgn(qd_i) while joint i slides
    and |F_i| <= c_i (whatever holds it, qdd_i = 0) while it sticks. ``p_smooth`` are
    the params without Coulomb friction (viscous, stiffness, disturbance stay in
    ``forward_dynamics``); ``coulomb`` the c_i. With all c_i = 0 this is one plain
    solve_ivp run. ``extra_inertia`` (2x2) is added to D(q) on the left-hand side
    (MuJoCo's bob inertia for the cart, see :func:`unmodelled_inertia`). Returns the
    states at ``t_grid``, shape (len(t_grid), 4), and the number of stick/slip events.
    """
    n = 2
    coulomb = np.asarray(coulomb, dtype=float)
    extra = np.zeros((n, n)) if extra_inertia is None else np.asarray(extra_inertia, dtype=float)

    def smooth_accel(t, q, qd):
        return mod.forward_dynamics(
            q, qd, tau_fn(t), t, p_smooth, with_friction=True, with_disturbance=with_disturbance
        )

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
        sol = solve_ivp(
            rhs,
            (t0, t_end),
            y,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            events=evs or None,
            dense_output=True,
            max_step=max_step,
        )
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


def _mujoco_open_loop(
    plant, p, tau_fn, q0, qd0, dt, t_grid, *, per_stage: bool, friction_timeconst: float | None = None
):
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


def check_trajectories(
    plant: str, *, duration: float | None = None, dts=DEFAULT_DTS, report_times=(1.0, 2.0, 3.0)
) -> dict:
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
    rows, details = (
        [],
        {
            "duration": T,
            "dts": list(dts),
            "q0": q0.tolist(),
            "torque": TRAJ_TORQUE[plant],
            "error_floor": ORDER_FLOOR,
            "reference": "DOP853 rtol 1e-12 atol 1e-13, event-based stick-slip",
            "cases": {},
        },
    )
    refs = {}
    extra = None
    for case, per_stage in TRAJ_CASES:
        p, coulomb, p_smooth = _traj_params(plant, case)
        if extra is None:
            extra = unmodelled_inertia(plant, pl.load_model(p))
        if case not in refs:
            refs[case] = integrate_stick_slip(
                pl.module,
                p_smooth,
                coulomb,
                tau_fn,
                np.concatenate([q0, qd0]),
                t_grid,
                with_disturbance=case != "smooth",
                extra_inertia=extra,
            )
        ref, n_events = refs[case]
        errs, errs_v, at_times = [], [], {}
        for dt in dts:
            sim = _mujoco_open_loop(plant, p, tau_fn, q0, qd0, dt, t_grid, per_stage=per_stage)
            e = np.abs(sim - ref)
            errs.append(float(e[:, :2].max()))
            errs_v.append(float(e[:, 2:].max()))
            at_times[f"{dt:g}"] = {f"{r:g}": float(e[np.argmin(np.abs(t_grid - r)), :2].max()) for r in report_times}
        order = _order(dts, errs, ORDER_FLOOR)
        forcing = "per RK4 stage" if per_stage else "held per step"
        label = f"{case}, {forcing}"
        details["cases"][label] = {
            "max_q_err": dict(zip([f"{d:g}" for d in dts], errs)),
            "max_qd_err": dict(zip([f"{d:g}" for d in dts], errs_v)),
            "q_err_at": at_times,
            "order": order,
            "stick_slip_events": n_events,
            "pairwise_order": {
                f"{a:g}->{b:g}": _order((a, b), (ea, eb), ORDER_FLOOR)
                for a, b, ea, eb in zip(dts, dts[1:], errs, errs[1:])
            },
        }
        what = f"max|q-q_ode| {T:g} s; dt {dts[0]:g}: {errs[0]:.1e} .. {dts[-1]:g}: {errs[-1]:.1e}; order {order:.2f}"
        if case == "friction":
            rows.append(
                row(
                    "trajectory",
                    label + ", stick-slip ODE",
                    what,
                    errs[-1],
                    TOL_TRAJ_FRICTION[plant],
                    unit="rad/m",
                    reason=REASON_TRAJ_FRICTION,
                    order=order,
                )
            )
            # The same at the finest step with a stiff frictionloss constraint: the gap
            # above closes, so it is the constraint's softness, not the model.
            tc = 2.0 * dts[-1]  # the stiffest MuJoCo allows (solref >= 2 dt)
            sim = _mujoco_open_loop(plant, p, tau_fn, q0, qd0, dts[-1], t_grid, per_stage=True, friction_timeconst=tc)
            e_stiff = float(np.abs(sim - ref)[:, :2].max())
            details["cases"][label]["stiff_solref"] = {"timeconst": tc, "max_q_err": e_stiff}
            rows.append(
                row(
                    "trajectory",
                    f"{label}, solref {tc:g} s",
                    f"as above, frictionloss time constant {tc:g} s (default 0.02)",
                    e_stiff,
                    TOL_TRAJ_FRICTION_STIFF_PER_TC[plant] * tc,
                    unit="rad/m",
                    reason=REASON_TRAJ_FRICTION_STIFF,
                )
            )
        elif per_stage:
            rows.append(
                row("trajectory", label, what, errs[-1], TOL_TRAJ_SMOOTH, unit="rad/m", reason=REASON_TRAJ_SMOOTH)
            )
            rows.append(row("order", label, ORDER_WHAT, order, MIN_ORDER_SMOOTH, reason=REASON_ORDER, lower_bound=True))
        else:
            rows.append(
                row(
                    "trajectory",
                    label,
                    what,
                    errs[-1],
                    TOL_TRAJ_HELD_PER_DT[plant] * dts[-1],
                    unit="rad/m",
                    reason=REASON_TRAJ_HELD,
                )
            )
            rows.append(
                row("order", label, ORDER_WHAT, order, MIN_ORDER_HELD, reason=REASON_TRAJ_HELD, lower_bound=True)
            )
    return {"plant": plant, "check": "trajectories", "rows": rows, "details": details}
