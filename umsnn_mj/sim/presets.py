"""Named configurations. Every deviation from the paper is listed in the preset's docstring.

``paper-literal``: everything as printed; expected to diverge (the runner detects
and records it). ``default``: a configuration that keeps the full Theorem 2 law
and tracks. ``theorem1``: the default with Theorem 1's laws.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from umsnn_mj.control.adaptive import ControllerConfig
from umsnn_mj.control.baselines import BaselineConfig
from umsnn_mj.errors import ConfigError
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.plants.vibro_cart import VibroCartParams
from umsnn_mj.sim.config import RunConfig, SimConfig
from umsnn_mj.sim.reference import CartReferenceConfig, ManipulatorReferenceConfig

# Paper, Sec. 4.1 and 4.2.
ARM_GAINS = dict(
    Lambda=(12.0, 30.0),
    K1=2.0,
    K2=5.0,
    K3=20.0,
    Gamma_p=8.0,
    Gamma=4.0,
    beta_m=20.0,
    rho=0.5,
    Upsilon=0.005,
    beta=0.1,
    eta_r=0.2785,
)
CART_GAINS = dict(
    Lambda=(15.0, 20.0),
    K1=10.0,
    K2=20.0,
    K3=50.0,
    Gamma_p=10.0,
    Gamma=6.0,
    beta_m=20.0,
    rho=0.5,
    Upsilon=0.005,
    beta=0.1,
    eta_r=0.2785,
)


def manipulator_paper_literal() -> RunConfig:
    """Sec. 4.1 as printed: gravity in G (the printed G(q)), sgn(), the printed reference
    q1d = 0.5 pi (1 + sin 0.1 t) from t = 0 (1.48 rad from q1(0) = 0.09), alpha_hat(0) = 0,
    the printed Y_c sign, the printed projection labels, RK4 at 1 ms, a1 = a2 = 0.2.
    Open choices that the print does not fix take the package defaults (eta(0) = 0.5, real
    odd root, n = 2, RBF layout, W_N = 10). The paper's motor has no torque limit
    (``sim.motor_limit=false``; the MJCF's is +-100 N m). Expected to diverge within tens of ms."""
    return RunConfig(
        plant="manipulator",
        preset="paper-literal",
        params=ManipulatorParams(gravity="printed"),
        controller=ControllerConfig(
            **ARM_GAINS, theorem=2, sign="sgn", g_model=9.81, regressor_sign=-1, projection="printed"
        ),
        reference=ManipulatorReferenceConfig(ramp=0.0),
        sim=SimConfig(duration=60.0, timestep=1e-3, motor_limit=False),
        q0=(0.09, -0.09),
    )


def manipulator_default() -> RunConfig:
    """The paper's Theorem 2 with its gains, deviating from the print where it must:

    * gravity off: the arm moves in the horizontal plane, as the text says (with the
      printed G, beta_m = 20 cannot hold the arm: |G1| reaches 58.7 N m);
    * the printed q1d is blended in from q1(0) over 3 s (quintic), instead of the 1.48 rad
      step at t = 0 on which the literal law diverges;
    * sgn() replaced by tanh(x / 0.05) in tau_n (less chattering; sgn stays a flag);
    * Y_c as derived from eq 22 (the printed one carries a stray overall minus sign);
    * the projection labels of the proof of Corollary 1, not of eq (40e);
    * for runs longer than about 4 minutes: tau_n's magnitude saturated at 40 N m,
      tau_n = -sgn(delta_c) min(|delta_n| (|eta| + K2), 40), and the passive angle error taken
      on the circle, q2_tilde = q2 - q2d wrapped into [-pi, pi) (``controller.tau_n_max``,
      ``controller.wrap_qn``). The printed law diverges at 340 s (466 s with the MJCF's motor
      limit): q2 follows its zero dynamics away from q2d, tau_n's gain |delta_n|(|eta| + K2) /
      sign_eps outgrows the 1 ms loop, and once q2 has slipped whole turns against q2d the
      collocated regressor (rho_n ~ -Lambda_n q2_tilde) does too. Neither switch alone holds
      the hour on every perturbation of q2(0); together they do (umsnn_mj/studies/lyapunov.py).
      Both act only once q2 has left q2d: over the first 60 s the run is the printed law's to
      1.4e-20 rad in q and 1.3e-14 N m in tau (measured; tests/test_runner.py).
    q2d follows eq (51) with friction and the disturbance, as printed."""
    return RunConfig(
        plant="manipulator",
        preset="default",
        params=ManipulatorParams(gravity="horizontal"),
        controller=ControllerConfig(
            **ARM_GAINS,
            theorem=2,
            sign="tanh",
            sign_eps=0.05,
            g_model=0.0,
            projection="proof",
            tau_n_max=40.0,
            wrap_qn=True,
        ),
        reference=ManipulatorReferenceConfig(ramp=3.0),
        sim=SimConfig(duration=60.0, timestep=1e-3),
        q0=(0.09, -0.09),
    )


def manipulator_theorem1() -> RunConfig:
    """The default with Theorem 1 (eqs 25a-25f, 28): no parameter leakage, zeta/kappa on."""
    c = manipulator_default()
    return dataclasses.replace(c, preset="theorem1", controller=dataclasses.replace(c.controller, theorem=1))


def cart_paper_literal() -> RunConfig:
    """Sec. 4.2 as printed: the paper's cart gains, sgn(), a1 = a2 = 0.2 (the mismatched 0.2 N
    exceeds the friction limit mu (M + m) g = 0.063 N), RK4 at 1 ms, 6.6 s. theta_d and x_d are
    the default's (the paper shows theta_d only in a figure). The paper's motor has no torque
    limit (``sim.motor_limit=false``; the MJCF's is +-2 N m). Expected to diverge: the loop is
    too stiff for 1 ms."""
    return RunConfig(
        plant="vibro-cart",
        preset="paper-literal",
        params=VibroCartParams(),
        controller=ControllerConfig(**CART_GAINS, theorem=2, sign="sgn", g_model=9.81, projection="printed"),
        reference=CartReferenceConfig(),
        sim=SimConfig(duration=6.6, timestep=1e-3, settle_time=1.0, band=0.02, motor_limit=False),
        q0=(np.pi / 3, 0.0),
        qd0=(0.0, 0.0),
    )


def cart_default() -> RunConfig:
    """The paper's cart gains with Theorem 2, deviating where the print must:

    * physics and control step 2e-5 s (the paper's gains make the loop too stiff for 1 ms),
      MuJoCo's Euler: at this step it gives RK4's answers (travel 7.1082 against 7.1087 cm) at
      a quarter to a fifth of the cost with the MJCF's numerics (docs/cart_numerics.md); the reference
      numerics are ``--mjcf models/vibro_cart_reference.xml --set sim.integrator=rk4``;
    * no cart disturbance (a2 = 0): 0.2 N exceeds the friction limit 0.063 N and pushes the
      cart backwards by metres whatever the pendulum does; a1 = 0.2 on the pendulum stays;
    * sgn() replaced by tanh(x / 0.05); the proof's projection labels;
    * theta_d is ours (the paper shows it only in a figure): one 6.6 s motion cycle, "one full
      motion cycle" as the paper says, repeated: a minimum-jerk stroke pi/3 -> -pi/3 over 75 %
      of it (4.95 s; the drive stays below 0.36 of the friction limit, the cart sticks), the
      return over 12.5 % (0.825 s; it breaks friction, the cart slides forward, reverses and
      slides back), and a hold at pi/3 for the last 12.5 % while the cart slides out and stops,
      so every cycle starts from rest and travels the same (7.11 cm; x_d 6.99 cm). theta_d(0) =
      pi/3 = theta(0) at rest. A single stroke (85 % / 15 %, no hold) travels 7.07 cm at 6.6 s
      but is still sliding back then: from the second cycle on it travels 5.73 cm per cycle.
      An asymmetric stroke with no hold is ``reference.shape=stroke`` (4.26 cm in 6.6 s);
    * x_d from the cart row with Coulomb friction, stiction and the normal force N(t) that
      theta_d gives (``reference.normal=dynamic``), the contact model's reading of mu = 0.01."""
    return RunConfig(
        plant="vibro-cart",
        preset="default",
        params=VibroCartParams(a2=0.0),
        controller=ControllerConfig(
            **CART_GAINS, theorem=2, sign="tanh", sign_eps=0.05, g_model=9.81, projection="proof"
        ),
        reference=CartReferenceConfig(),
        sim=SimConfig(duration=6.6, timestep=2e-5, integrator="euler", settle_time=1.0, band=0.02),
        q0=(np.pi / 3, 0.0),
        qd0=(0.0, 0.0),
    )


# The cart's baselines, by one rule (examples/cart_baselines.toml measures it): a critically
# damped pendulum loop of natural frequency wn, the same for both laws. Computed torque
# (1/s^2, 1/s): kp = wn^2, kd = 2 wn; PD (N m/rad, N m s/rad): kp = I wn^2, kd = 2 I wn with
# I = m l^2, the pendulum's inertia about the hinge while the cart sticks. wn is the smallest
# of 10, 20, 40, 80, 160 rad/s at which both keep the unperturbed RMS theta error after 1 s
# within a tenth of the task's 0.05 rad (measured: 2.1e-3 rad computed torque, 3.1e-3 PD).
CART_BASELINE_WN = 80.0  # rad/s


def cart_baseline_gains(law: str, p: VibroCartParams, wn: float = CART_BASELINE_WN) -> BaselineConfig:
    """The rule's (kp, kd) of ``law`` ("pd" or "computed-torque") for the cart ``p``."""
    scale = p.m * p.l**2 if law == "pd" else 1.0
    return BaselineConfig(kp=scale * wn**2, kd=scale * 2.0 * wn)


def _cart_baseline(law: str) -> RunConfig:
    c = cart_default()
    return dataclasses.replace(c, preset=law, law=law, baseline=cart_baseline_gains(law, c.params))


def cart_pd() -> RunConfig:
    """The default cart scenario under the PD baseline, gains by the rule above (wn = 80 rad/s:
    kp = 79.5 N m/rad, kd = 1.99 N m s/rad). The arm's gains (kp = 100, kd = 20, the default
    BaselineConfig) also meet the unperturbed task (RMS theta 2.2e-3 rad) but are no rule:
    an overdamped loop with poles at 5 and 1600 rad/s."""
    return _cart_baseline("pd")


def cart_computed_torque() -> RunConfig:
    """The default cart scenario under computed torque, gains by the rule above (wn = 80 rad/s:
    kp = 6400 1/s^2, kd = 160 1/s). With the arm's gains (wn = 10 rad/s) it misses the task
    (RMS theta 0.136 rad): the matched disturbance a1 = 0.2 N m, which it does not model, moves
    the pendulum by about a1 / (m l^2 wn^2) = 0.16 rad (without it: 1.8e-3 rad)."""
    return _cart_baseline("computed-torque")


PRESETS = {
    "manipulator": {
        "default": manipulator_default,
        "paper-literal": manipulator_paper_literal,
        "theorem1": manipulator_theorem1,
    },
    "vibro-cart": {
        "default": cart_default,
        "paper-literal": cart_paper_literal,
        "pd": cart_pd,
        "computed-torque": cart_computed_torque,
    },
}


def get_preset(plant: str, name: str = "default") -> RunConfig:
    from umsnn_mj.plants import get_plant

    get_plant(plant)
    try:
        return PRESETS[plant][name]()
    except KeyError:
        raise ConfigError(f"unknown preset {name!r} for {plant}: allowed {', '.join(PRESETS[plant])}") from None
