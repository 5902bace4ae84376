"""The cart's friction: Coulomb stick-slip travel and creep under prescribed pendulum motions.

The vibro-driven cart moves only through friction: the pendulum's reaction
(``drive_force``) either stays below the floor's limit mu N, and an exact
Coulomb contact does not move, or breaks it and the cart slides. Here the
pendulum follows a prescribed motion (a stiff computed-torque law,
:func:`simulate_prescribed_cart`) and MuJoCo's cart is compared with the
package's one stick-slip integrator (:func:`analytic_stick_slip_cart`, the one
that also builds x_d):

* below the limit (``cart_motions()["sub-threshold"]``): the creep, i.e. the drift
  of x's cycle mean, and the elastic excursion of the soft friction;
* above it (``"supra-threshold"``, a slow stroke and a fast return): the net travel;
* one cycle of the default theta_d (:class:`ReferenceMotion`): its travel, which
  is what x_d predicts for the closed loop.

Each for several cone / noslip settings of the contact model and for the
constant-Coulomb variant (``frictionloss``); only the shipped contact setting
and the variant (:data:`CART_CHECKED`) carry tolerances, the rest are reported
for comparison. The tolerances are set by the soft friction's give (solref
0.02 s), measured and explained in each ``REASON_*``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from umsnn_mj.crosscheck.common import row
from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import get_plant, stick_slip, vibro_cart
from umsnn_mj.plants.vibro_cart import VibroCartParams
from umsnn_mj.sim.reference import CartReferenceConfig, theta_reference

# The vibro-cart friction study (sub-threshold creep, supra-threshold travel).
TOL_DRIFT = 1e-8  # m
REASON_DRIFT = (
    "an exact Coulomb contact below its limit does not move; 1e-8 m over the run is 1e-6 of "
    "the supra-threshold travel (measured 9.8e-10 m contact, 3.4e-9 m frictionloss)"
)
TOL_TRAVEL_REL = 0.01
REASON_TRAVEL = (
    "net travel vs analytic stick-slip (same normal-force reading): 1 % (+1e-5 m); the soft "
    "contact's tangential give (~2.5e-6 m per stroke) over 14 slips is ~0.2 % (measured)"
)
REASON_EXCURSION = (
    "elastic, periodic give of the soft friction (solref 0.02 s) at the drive frequency, "
    "not creep: measured 4.9e-6 m contact (its two spheres' contacts; 2.5e-6 m with the box's "
    "four), 1.7e-5 m frictionloss; ~2x / 3x margin"
)
TOL_CYCLE_REL = 0.03
REASON_CYCLE = (
    "one cycle of the default theta_d vs stick-slip (same normal-force reading): the soft friction "
    "(solref 0.02 s) turns round ~11 ms (at 8 mm/s) before x_dot reaches 0 at the cycle's reversal, "
    "so the cart slides back less: measured +1.48 % contact (+1.68 % at 2e-5 s), +1.73 % frictionloss, "
    "in proportion to the contact time constant (+0.84 % at 0.01 s, +0.17 % at 0.002 s); 3 % leaves "
    "room for the contact's softness"
)
# Settings whose figures are checked, with their excursion tolerance (m).
CART_CHECKED = {"contact as shipped (default)": 1e-5, "coulomb variant (frictionloss)": 5e-5}


class _Motion:
    """A prescribed theta(t). Subclasses hold the formulas once, in ``sample(t)`` (on an array
    of times); ``motion(t)`` is the same at one time, as floats."""

    def __call__(self, t: float):
        """(theta, theta_dot, theta_ddot) at t."""
        th, thd, thdd = self.sample(np.array([float(t)]))
        return float(th[0]), float(thd[0]), float(thdd[0])


@dataclasses.dataclass(frozen=True)
class PendulumMotion(_Motion):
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
        """(theta, theta_dot, theta_ddot) on an array of times."""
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
class ReferenceMotion(_Motion):
    """The cart's theta_d (:func:`umsnn_mj.sim.reference.theta_reference`) as a prescribed motion."""

    config: CartReferenceConfig = CartReferenceConfig()
    theta0: float = float(np.pi / 3)

    def sample(self, t):
        return theta_reference(np.asarray(t, dtype=float), self.theta0, self.config)


SS_STEP = 2e-5  # s, grid of the stick-slip reference (the cart runner's step); error O(h^2)


def analytic_stick_slip_cart(
    motion, p: VibroCartParams, duration: float, *, normal: str = "contact", step: float = SS_STEP
) -> dict:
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
    x, _, _, slips = stick_slip.integrate(t, th, thd, thdd, p, normal="dynamic" if normal == "contact" else "static")
    return {"x_end": float(x[-1]), "x_max": float(np.abs(x).max()), "slips": slips, "t": t, "x": x}


# Friction settings for the MuJoCo cart: (label, friction_model, cone, noslip_iterations)
CART_SETTINGS = (
    ("contact as shipped (default)", "contact", None, None),  # models/vibro_cart.xml's numerics
    ("contact elliptic+noslip20", "contact", "elliptic", 20),
    ("contact pyramidal, noslip 0", "contact", "pyramidal", 0),
    ("contact pyramidal+noslip20", "contact", "pyramidal", 20),
    ("coulomb variant (frictionloss)", "coulomb", None, None),
)
KP, KD = 1e4, 2e2  # 1/s^2, 1/s: computed-torque gains (critically damped, 100 rad/s)


def simulate_prescribed_cart(
    motion,
    p: VibroCartParams,
    duration: float,
    *,
    cone=None,
    noslip_iterations=None,
    timestep=None,
    settle: float = 0.3,
    model_options: dict | None = None,
) -> dict:
    """MuJoCo cart whose pendulum follows ``motion`` (``motion.sample(t)`` on the step grid) by a
    stiff computed-torque law.

    tau = m l^2 (thdd_r + Kp e + Kd e_dot) - m l cos(th) xdd - m g l sin(th) + k th + c thd,
    the pendulum row of eq (52) with the cart acceleration of the previous step.
    The cart first settles on the floor for ``settle`` s with the pendulum held
    at theta_r(0); x is then measured from where it is. ``model_options``: more keyword
    arguments of ``load_model`` (integrator, contact, solver iterations, ...).
    """
    import mujoco

    pl = get_plant("vibro-cart")
    model = pl.load_model(p, timestep=timestep, cone=cone, noslip_iterations=noslip_iterations, **(model_options or {}))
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
    return {
        "x_end": float(xs[-1]),
        "x_max": float(np.abs(xs).max()),
        "track_err": track,
        "timestep": dt,
        "t": np.arange(n + 1) * dt,
        "x": xs,
    }


def _normal_reading(friction_model: str) -> str:
    """The stick-slip model's normal force for a MuJoCo friction model: the contact cart's
    varies with the pendulum's motion (``"contact"``, N(t)); the ``frictionloss`` variant's
    force is the constant mu (M + m) g (``"constant"``)."""
    return "contact" if friction_model == "contact" else "constant"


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


def _default_cycle_rows(p: VibroCartParams, settings, timestep, models: dict) -> list[dict]:
    """One cycle of the default theta_d for the checked settings: travel vs stick-slip.

    Its reversal (the cart sliding back at the end of the stroke) is what the
    sinusoids of :func:`cart_motions` do not have, and its travel is what x_d
    predicts for the closed loop. Figures go into ``models[label]["default cycle"]``.
    """
    rows = []
    cyc = ReferenceMotion()
    period = cyc.config.period
    for label, fm, cone, noslip in settings:
        if label not in CART_CHECKED:
            continue
        normal = _normal_reading(fm)
        ref = analytic_stick_slip_cart(cyc, p, period, normal=normal)
        r = simulate_prescribed_cart(
            cyc,
            dataclasses.replace(p, friction_model=fm),
            period,
            cone=cone,
            noslip_iterations=noslip,
            timestep=timestep,
        )
        rel = r["x_end"] / ref["x_end"] - 1.0
        models[label]["default cycle"] = {
            "x_end": r["x_end"],
            "analytic_x_end": ref["x_end"],
            "slips": ref["slips"],
            "rel_diff_vs_analytic": rel,
            "track_err": r["track_err"],
        }
        rows.append(
            row(
                "cart travel",
                f"{label}, default theta_d",
                f"one {period:g} s cycle: x {r['x_end']:+.5f} m vs stick-slip N {normal} "
                f"{ref['x_end']:+.5f} m (relative)",
                abs(rel),
                TOL_CYCLE_REL,
                reason=REASON_CYCLE,
            )
        )
    return rows


def check_cart_friction(*, duration: float = 5.0, settings=CART_SETTINGS, timestep=None) -> dict:
    """Creep (sub-threshold motion) and net travel (supra-threshold) of each friction model,
    then one cycle of the default theta_d (:func:`_default_cycle_rows`).

    Rows with a tolerance are the defaults (the contact model as shipped and the
    Coulomb variant); the other cone/noslip settings are reported for comparison.
    """
    p = VibroCartParams()
    motions = cart_motions(p)
    rows = []
    details = {"duration": duration, "limit_N": p.coulomb_force, "gains": [KP, KD], "motions": {}, "models": {}}
    ts = np.linspace(0.0, duration, 20001)
    for mname, motion in motions.items():
        sampled = motion.sample(ts)
        Pmax = float(np.abs(vibro_cart.drive_force(*sampled, p)).max())
        Nmin = float(vibro_cart.normal_force(*sampled, p).min())
        details["motions"][mname] = {
            "Q": motion.Q,
            "w": motion.w,
            "beta": motion.beta,
            "ramp": motion.ramp,
            "max_drive_N": Pmax,
            "max_drive_over_limit": Pmax / p.coulomb_force,
            "min_normal_N": Nmin,
        }
    sub_ratio = details["motions"]["sub-threshold"]["max_drive_over_limit"]
    sup_ratio = details["motions"]["supra-threshold"]["max_drive_over_limit"]
    analytic = {}
    for normal in ("contact", "constant"):
        for mname, motion in motions.items():
            r = analytic_stick_slip_cart(motion, p, duration, normal=normal)
            analytic[(normal, mname)] = r
            details["models"].setdefault(f"analytic stick-slip, N {normal}", {})[mname] = {
                "x_end": r["x_end"],
                "x_max": r["x_max"],
                "slips": r["slips"],
            }
    for label, fm, cone, noslip in settings:
        pp = dataclasses.replace(p, friction_model=fm)
        normal = _normal_reading(fm)
        res = {}
        for mname, motion in motions.items():
            r = simulate_prescribed_cart(motion, pp, duration, cone=cone, noslip_iterations=noslip, timestep=timestep)
            ref = analytic[(normal, mname)]
            res[mname] = {
                "x_end": r["x_end"],
                "x_max": r["x_max"],
                "drift": _drift(r["t"], r["x"], 2 * np.pi / motion.w, motion.ramp),
                "track_err": r["track_err"],
                "timestep": r["timestep"],
                "analytic_x_end": ref["x_end"],
                "diff_vs_analytic": r["x_end"] - ref["x_end"],
            }
        details["models"][label] = res
        sub, sup = res["sub-threshold"], res["supra-threshold"]
        checked = label in CART_CHECKED
        info = "reported for comparison (not a default)"
        rows.append(
            row(
                "cart creep",
                label,
                f"drift of the cycle mean of x, drive <= {sub_ratio:.2f} limit",
                abs(sub["drift"]),
                TOL_DRIFT if checked else float("inf"),
                unit="m",
                reason=REASON_DRIFT if checked else info,
            )
        )
        rows.append(
            row(
                "cart excursion",
                label,
                f"max|x| over {duration:g} s, x({duration:g} s) = {sub['x_end']:+.2e} m",
                sub["x_max"],
                CART_CHECKED.get(label, float("inf")),
                unit="m",
                reason=REASON_EXCURSION if checked else info,
            )
        )
        ref = analytic[(normal, "supra-threshold")]["x_end"]
        tol = TOL_TRAVEL_REL * abs(ref) + 1e-5
        rows.append(
            row(
                "cart travel",
                label,
                f"x(T) {sup['x_end']:+.5f} m vs stick-slip N {normal} {ref:+.5f} m (drive {sup_ratio:.2f} limit)",
                abs(sup["x_end"] - ref),
                tol if checked else float("inf"),
                unit="m",
                reason=REASON_TRAVEL if checked else info,
            )
        )
    rows += _default_cycle_rows(p, settings, timestep, details["models"])
    a_c = analytic[("contact", "supra-threshold")]["x_end"]
    a_k = analytic[("constant", "supra-threshold")]["x_end"]
    details["analytic_contact_minus_constant"] = a_c - a_k
    for normal in ("contact", "constant"):
        r = analytic[(normal, "sub-threshold")]
        rows.append(
            row(
                "cart creep",
                f"analytic stick-slip, N {normal}",
                "max|x| (drive below mu N: must stay 0)",
                r["x_max"],
                1e-12,
                unit="m",
                reason="the stick-slip model sticks exactly below the limit",
            )
        )
    return {"plant": "vibro-cart", "check": "cart_friction", "rows": rows, "details": details}


# --- the arm's passive joint: the friction law MuJoCo applies ----------------------------------
#
# The elbow's Coulomb friction c2 is MJCF ``frictionloss``: a soft constraint (solref 0.02 s,
# solimp 0.9..0.95 by default) whose force is bounded by c2 and, inside the bound, grows with the
# velocity over a narrow band. eq 51 integrates c2 sgn(v) instead (or c2 tanh(v / eps), or none:
# reference.q2d_friction). :func:`passive_joint_friction` reads the elbow's qfrc_constraint
# against its velocity in three prescribed motions and fits both laws to it.

ARM_FRICTION_EPS = np.logspace(-8, -1, 57)  # rad/s, the tanh widths tried (8 per decade)


def _arm_friction_run(p, *, duration: float, elbow_torque, shoulder, dist: bool, timestep: float, states: bool = False):
    """Step the arm with the shoulder held on ``shoulder(t)`` (a stiff PD on qfrc_applied) and
    ``elbow_torque(t)`` applied at the elbow (plus -tau_d2 when ``dist``); returns t, v2 and the
    elbow's constraint force (qfrc_constraint[1]) after each step, and with ``states`` also
    qpos and qvel (n + 1, 2) from t = 0."""
    import mujoco

    from umsnn_mj.plants import manipulator as arm

    model = arm.load_model(p, timestep=timestep)
    data = mujoco.MjData(model)
    kp, kd = 1e4, 200.0  # N m/rad, N m s/rad: shoulder error ~1e-4 rad, omega dt = 0.05
    n = int(round(duration / timestep))
    t = np.empty(n)
    v2 = np.empty(n)
    f2 = np.empty(n)
    q1, _, _ = shoulder(np.array([0.0]))
    data.qpos[0] = q1[0]
    mujoco.mj_forward(model, data)
    qpos, qvel = np.empty((n + 1, 2)), np.empty((n + 1, 2))
    qpos[0], qvel[0] = data.qpos, data.qvel
    for k in range(n):
        tk = data.time
        q1, dq1, _ = shoulder(np.array([tk]))
        data.qfrc_applied[0] = kp * (q1[0] - data.qpos[0]) + kd * (dq1[0] - data.qvel[0])
        data.qfrc_applied[1] = elbow_torque(tk) - (p.a2 * math.sin(p.dist_freq * tk) if dist else 0.0)
        mujoco.mj_step(model, data)
        t[k], v2[k], f2[k] = data.time, data.qvel[1], data.qfrc_constraint[1]
        qpos[k + 1], qvel[k + 1] = data.qpos, data.qvel
    return (t, v2, f2, qpos, qvel) if states else (t, v2, f2)


def fit_friction_law(v, f, c: float, eps_grid=ARM_FRICTION_EPS) -> dict:
    """RMS of f - (-c law(v)) for law = sgn and tanh(v / eps) over ``eps_grid``; the best eps."""
    v, f = np.asarray(v), np.asarray(f)
    rms_sgn = float(np.sqrt(np.mean((f + c * np.sign(v)) ** 2)))
    rms = np.array([np.sqrt(np.mean((f + c * np.tanh(v / e)) ** 2)) for e in eps_grid])
    i = int(np.argmin(rms))
    return {
        "rms_sgn": rms_sgn,
        "rms_none": float(np.sqrt(np.mean(f**2))),
        "eps_best": float(eps_grid[i]),
        "rms_tanh_best": float(rms[i]),
        "rms_tanh": dict(zip(map(float, eps_grid), map(float, rms))),
    }


def passive_joint_friction(*, duration: float = 40.0, timestep: float = 1e-3) -> dict:
    """The elbow's friction torque against its velocity in MuJoCo, three motions:

    * ``"reversal"``: shoulder held at 0, 0.1 sin(0.5 t) N m at the elbow (5 c2: slides, reverses);
    * ``"sticking"``: the same at 0.015 sin(0.5 t) N m (below c2: an exact Coulomb joint stays put);
    * ``"reference"``: the shoulder on q1d (default reference), tau_d2 at the elbow and no
      control there: the passive row of eq 50 along q1d, i.e. what eq 51 integrates.

    Per motion: the fit of sgn and tanh(v / eps) (:func:`fit_friction_law`), |v| while
    |f| < c2 / 2 (the width of the band in which the soft constraint is not saturated), and
    the effective slope |f| / |v| there (as an eps: c2 |v| / |f|)."""
    from umsnn_mj.plants.manipulator import ManipulatorParams
    from umsnn_mj.sim.reference import ManipulatorReferenceConfig, _q1d

    p = ManipulatorParams()

    def hold(t):
        return np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)

    ref_c = ManipulatorReferenceConfig()
    motions = {
        "reversal": dict(elbow_torque=lambda t: 0.1 * math.sin(0.5 * t), shoulder=hold, dist=False),
        "sticking": dict(elbow_torque=lambda t: 0.015 * math.sin(0.5 * t), shoulder=hold, dist=False),
        "reference": dict(elbow_torque=lambda t: 0.0, shoulder=lambda t: _q1d(t, 0.0, ref_c), dist=True),
    }
    out = {
        "c2": p.c2,
        "timestep": timestep,
        "duration": duration,
        "motions": {
            "reversal": "shoulder held at 0, 0.1 sin(0.5 t) N m at the elbow",
            "sticking": "shoulder held at 0, 0.015 sin(0.5 t) N m at the elbow",
            "reference": "shoulder on q1d (ramp 3 s from 0), tau_d2 at the elbow, no elbow control",
        },
    }
    for name, kw in motions.items():
        t, v, f = _arm_friction_run(p, duration=duration, timestep=timestep, **kw)
        fit = fit_friction_law(v, f, p.c2)
        band = np.abs(f) < 0.5 * p.c2
        fit.update(
            max_abs_f=float(np.abs(f).max()),
            frac_unsaturated=float(np.mean(np.abs(f) < 0.99 * p.c2)),
            band_max_abs_v=float(np.abs(v[band]).max()) if band.any() else None,
            eps_slope_median=float(np.median(p.c2 * np.abs(v[band]) / np.maximum(np.abs(f[band]), 1e-12)))
            if band.any()
            else None,
            max_abs_v=float(np.abs(v).max()),
            n_reversals=int(np.sum(np.diff(np.sign(v)) != 0)),
        )
        fit["samples"] = {"t": t[::10].tolist(), "v": v[::10].tolist(), "f": f[::10].tolist()}
        out[name] = fit
    return out


def reference_motion_states(*, duration: float, timestep: float = 1e-3):
    """The "reference" motion of :func:`passive_joint_friction` (shoulder on q1d from q1 = 0,
    tau_d2 at the elbow): t from 0 (n + 1,), qpos and qvel (n + 1, 2)."""
    from umsnn_mj.plants.manipulator import ManipulatorParams
    from umsnn_mj.sim.reference import ManipulatorReferenceConfig, _q1d

    c = ManipulatorReferenceConfig()
    t, _, _, qpos, qvel = _arm_friction_run(
        ManipulatorParams(),
        duration=duration,
        timestep=timestep,
        elbow_torque=lambda t: 0.0,
        shoulder=lambda t: _q1d(t, 0.0, c),
        dist=True,
        states=True,
    )
    return np.concatenate(([0.0], t)), qpos, qvel
