"""Random states: MuJoCo's mass matrix, bias and forward acceleration vs the analytic model.

At ``n_states`` seeded random (q, qdot, tau, t), with gravity on and off,
``mj_fullM`` is compared with D(q), ``qfrc_bias`` with C(q, qdot) qdot + G(q), and
``qacc`` with the analytic ``forward_dynamics`` (friction and disturbance off,
then viscous/spring terms and the disturbance on, the latter fed to MuJoCo as
``qfrc_applied = -tau_d``). These are the same equations evaluated twice, so
the tolerance (:data:`TOL_TERMS`, 1e-8 absolute) is round-off with a wide margin;
:data:`REASON_TERMS` says why, and why the cart's tiny bob inertia does not eat it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from umsnn_mj.crosscheck.common import row, unmodelled_inertia
from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import get_plant
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.plants.vibro_cart import VibroCartParams

MIN_STATES = 100

TOL_TERMS = 1e-8
REASON_TERMS = (
    "double round-off on O(1..100) terms is ~1e-13; the cart's 1e-12 kg m^2 bob inertia (MuJoCo "
    "needs one; eq 52 has a point mass) shows as 1e-12 in D and is carried by the qacc reference"
)


def validate_n_states(n_states) -> int:
    """``n_states`` as an int, or a ConfigError: fewer than :data:`MIN_STATES` is not a check."""
    if not isinstance(n_states, (int, np.integer)) or n_states < MIN_STATES:
        raise ConfigError(f"n_states = {n_states!r}: need an integer >= {MIN_STATES}")
    return int(n_states)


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

    n_states = validate_n_states(n_states)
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
            extra = unmodelled_inertia(plant, model)
            raw = 0.0
            for i in range(n_states):
                # The paper's disturbance is on the left-hand side: MuJoCo gets -tau_d(t).
                qfrc = -mod.disturbance(t[i], p) if kw["with_disturbance"] else None
                _set_state(model, data, vadr, qadr, q[i], qd[i], tau=tau[i], qfrc=qfrc, t=t[i])
                ref = _analytic_accel(mod, q[i], qd[i], tau[i], t[i], p, gravity_on=gravity_on, **kw)
                raw = max(raw, np.abs(data.qacc[vadr] - ref).max())
                # D_an qdd_an = rhs, so the same rhs with MuJoCo's extra bob inertia gives:
                D = mod.mass_matrix(q[i], p)
                ref = np.linalg.solve(D + extra, D @ ref)
                err[key] = max(err[key], np.abs(data.qacc[vadr] - ref).max())
            err[key + "_point_mass_D"] = raw
        kw = dict(reason=REASON_TERMS)
        rows += [
            row("mass matrix", case, "mj_fullM vs D(q)", err["D"], TOL_TERMS, **kw),
            row("bias", case, "qfrc_bias vs C(q,qd)qd + G(q)", err["bias"], TOL_TERMS, **kw),
            row(
                "forward accel",
                case,
                "qacc vs forward_dynamics (friction, dist. off)" + _raw_note(plant, err["fwd_point_mass_D"]),
                err["fwd"],
                TOL_TERMS,
                **kw,
            ),
            row(
                "forward accel",
                case + ", viscous+dist",
                f"qacc vs forward_dynamics ({PASSIVE_TERMS[plant]}, qfrc_applied=-tau_d)"
                + _raw_note(plant, err["passive_point_mass_D"]),
                err["passive"],
                TOL_TERMS,
                **kw,
            ),
        ]
        details[case] = {k: float(v) for k, v in err.items()}
    return {"plant": plant, "check": "random_states", "rows": rows, "details": details}
