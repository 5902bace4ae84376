"""The references: the cart's theta_d shape and start, x_d per cycle; the arm's q2d friction laws;
config validation; chunks."""

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.plants.vibro_cart import VibroCartParams, drive_force, normal_force
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.reference import (
    CartReferenceConfig,
    CartXd,
    cart_reference,
    manipulator_reference,
    reference_stream,
    theta_reference,
)

P = VibroCartParams(a2=0.0)
TH0 = np.pi / 3
DT = 2e-5  # s, the default preset's control step


def grid(duration, dt=DT):
    return np.arange(int(round(duration / dt)) + 1) * dt


def test_default_starts_at_the_initial_state_at_rest():
    ref = cart_reference(grid(0.01), (TH0, 0.0), CartReferenceConfig(), P)
    assert ref.q_d[0, 0] == pytest.approx(TH0, abs=1e-15) and ref.q_d[0, 1] == 0.0
    assert ref.qdot_d[0, 0] == 0.0 and ref.qddot_d[0, 0] == 0.0 and ref.qdot_d[0, 1] == 0.0


def test_theta_d_is_c2_and_its_derivatives_are_consistent():
    c = CartReferenceConfig()
    T = c.period
    joints = [c.slow_fraction * T, (c.slow_fraction + c.fast_fraction) * T, T, 2 * T]
    eps = 1e-9
    for tj in joints:  # value, velocity and acceleration continuous at each junction
        a = np.array(theta_reference(np.array([tj - eps]), TH0, c))
        b = np.array(theta_reference(np.array([tj + eps]), TH0, c))
        np.testing.assert_allclose(a, b, atol=1e-6)  # |theta'''| <= 2e3 rad/s^3 times 2 eps
    h = 1e-6
    t = np.linspace(0.01, 2 * T, 997)
    th, d, dd = theta_reference(t, TH0, c)
    thp, dp, _ = theta_reference(t + h, TH0, c)
    thm, dm, _ = theta_reference(t - h, TH0, c)
    np.testing.assert_allclose((thp - thm) / (2 * h), d, atol=1e-6)  # central FD error ~h^2 theta'''
    np.testing.assert_allclose((dp - dm) / (2 * h), dd, atol=2e-5)


def test_slow_stroke_is_held_by_friction_and_the_fast_return_breaks_it():
    c = CartReferenceConfig()
    t = grid(c.period, 1e-4)
    th, d, dd = theta_reference(t, TH0, c)
    ratio = np.abs(drive_force(th, d, dd, P)) / (P.mu * normal_force(th, d, dd, P))
    slow = t < c.slow_fraction * c.period
    assert ratio[slow].max() < 0.4  # measured 0.36: the cart sticks with margin
    assert ratio[~slow].max() > 3.0  # measured 13: it slides


def test_x_d_travels_7_cm_per_cycle_and_every_cycle_alike():
    """x_d rests at the end of each cycle (the hold lets it slide out), so cycles repeat exactly."""
    c = CartReferenceConfig()
    n = int(round(c.period / DT))
    ref = cart_reference(grid(2 * c.period), (TH0, 0.0), c, P)
    x, v = ref.q_d[:, 1], ref.qdot_d[:, 1]
    first, second = x[n] - x[0], x[2 * n] - x[n]
    assert first == pytest.approx(0.0699, abs=1e-4)  # m; measured 6.98997 cm
    assert second == pytest.approx(first, rel=1e-9)  # the same cycle again, up to round-off
    moving = np.nonzero(v[:n] != 0)[0]
    assert 0.74 * c.period < DT * moving[0] and DT * moving[-1] < 0.96 * c.period  # 4.96-6.27 s


def test_static_normal_force_travels_less():
    c = CartReferenceConfig(normal="static")
    x = cart_reference(grid(6.6), (TH0, 0.0), c, P).q_d[-1, 1]
    assert x == pytest.approx(0.068932, abs=1e-6)  # m; the pendulum unloads the floor: 1.4 % less


def test_blend_from_another_initial_angle():
    c = CartReferenceConfig()
    th, d, dd = theta_reference(np.array([0.0, c.blend, 2.0]), 1.2, c)
    ref = theta_reference(np.array([0.0, c.blend, 2.0]), TH0, c)
    assert th[0] == pytest.approx(1.2) and d[0] == 0.0 and dd[0] == 0.0
    np.testing.assert_allclose(th[1:], ref[0][1:], atol=1e-15)  # after the blend: the cycle


def test_stroke_shape_swings_half_a_radian_about_theta0():
    c = CartReferenceConfig(shape="stroke")
    th, d, _ = theta_reference(np.array([0.0, 2.2, 2.7, 4.9]), TH0, c)
    np.testing.assert_allclose(th, [TH0, TH0 - 0.5, TH0 + 0.5, TH0 - 0.5], atol=1e-14)
    np.testing.assert_allclose(d, 0.0, atol=1e-14)
    x = cart_reference(
        grid(6.6),
        (TH0, 0.0),
        apply_overrides(get_preset("vibro-cart"), ["reference.shape=stroke", "reference.normal=static"]).reference,
        P,
    )
    # exact switching gives 3.88103 cm (semi-implicit Euler at this step: 3.8814 cm)
    assert x.q_d[-1, 1] == pytest.approx(0.0388103, abs=1e-7)


@pytest.mark.parametrize("extra", [{}, {"x_d_disturbance": True}, {"shape": "stroke"}])
def test_stream_in_chunks_equals_one_call(extra):
    c = CartReferenceConfig(**extra)
    p = VibroCartParams(a2=0.2)
    t = grid(6.6)
    whole = cart_reference(t, (TH0, 0.01), c, p)
    s = CartXd((TH0, 0.01), c, p)
    cuts = [0, 1, 5000, 248250, 250001, 330001]
    parts = [s.next(t[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    for f in ("q_d", "qdot_d", "qddot_d"):
        np.testing.assert_array_equal(np.concatenate([getattr(r, f) for r in parts]), getattr(whole, f))
    with pytest.raises(ValueError, match="not after"):
        s.next(t[10:20])


@pytest.mark.parametrize(
    "bad,needle",
    [
        ("reference.shape=square", "allowed cycle, stroke"),
        ("reference.slow_fraction=1.2", "slow_fraction = 1.2: must be in (0, 1)"),
        ("reference.fast_fraction=0.3", "slow_fraction + fast_fraction = 1.05: must be <= 1"),
        ("reference.theta_lo=1.0471975511965976", "must differ from theta_hi"),
        ("reference.period=-1", "period = -1.0"),
        ("reference.theta_hi=inf", "theta_hi = inf: must be finite"),
        ("reference.blend=-0.5", "blend = -0.5"),
        ("reference.normal=contact", "allowed dynamic, static"),
    ],
)
def test_bad_reference_values_name_the_key(bad, needle):
    with pytest.raises(ConfigError) as e:
        apply_overrides(get_preset("vibro-cart"), [bad])
    assert needle in str(e.value) and "\n" not in str(e.value)


# --- the arm: q2d's friction law in eq 51 -------------------------------------------------------

ARM_FRICTIONS = [
    [],
    ["reference.q2d_friction=none"],
    ["reference.q2d_friction=tanh", "reference.q2d_friction_eps=2e-5"],
    ["reference.q2d_friction=tanh", "reference.q2d_friction_eps=0.01", "reference.q2d_disturbance=false"],
]


@pytest.mark.parametrize("ov", ARM_FRICTIONS, ids=["sgn", "none", "tanh2e-5", "tanh1e-2-nodist"])
def test_arm_stream_in_chunks_equals_the_plain_integrator(ov):
    """Every friction law: the compiled stream, in uneven chunks, equals manipulator_reference bit for bit."""
    cfg = apply_overrides(get_preset("manipulator"), ov + ["sim.duration=5"])
    s = reference_stream(cfg)
    n = int(round(5.0 / s.dt))
    rows = np.concatenate([s.next(k) for k in (1, 999, 2500, n - 3500)])
    whole = manipulator_reference(np.arange(n) * s.dt, cfg.q0, cfg.reference, cfg.params)
    np.testing.assert_array_equal(rows[:, [0, 1]], whole.q_d)
    np.testing.assert_array_equal(rows[:, [2, 3]], whole.qdot_d)
    np.testing.assert_array_equal(rows[:, [4, 5]], whole.qddot_d)


def test_arm_friction_laws_differ_as_they_should():
    cfg = apply_overrides(get_preset("manipulator"), ["sim.duration=5"])
    t = np.arange(5001) * 1e-3

    def q2d(*ov):
        c = apply_overrides(cfg, list(ov))
        return manipulator_reference(t, c.q0, c.reference, c.params).q_d[:, 1]

    sgn = q2d()
    assert cfg.reference.q2d_friction == "sgn"  # the default: eq 51 as printed
    np.testing.assert_array_equal(q2d("reference.q2d_friction=true"), sgn)  # the old boolean spelling
    np.testing.assert_array_equal(q2d("reference.q2d_friction=false"), q2d("reference.q2d_friction=none"))
    np.testing.assert_array_equal(q2d("params.c2=0"), q2d("reference.q2d_friction=none"))  # fv2 = 0
    wide = q2d("reference.q2d_friction=tanh", "reference.q2d_friction_eps=1e4")
    # tanh(v / 1e4) ~ v / 1e4: |c2 tanh| < 4.4e-6 N m (|v| < 2.2 rad/s), 3.2e-6 rad/s^2 over a3,
    # which moves q2d by at most 3.2e-6 * 5^2 / 2 = 4e-5 rad in 5 s (measured 3.3e-5)
    assert np.abs(wide - q2d("reference.q2d_friction=none")).max() < 1e-4
    narrow = q2d("reference.q2d_friction=tanh", "reference.q2d_friction_eps=2e-5")
    # a narrow tanh is sgn but for the instants near v = 0: close over 5 s, not equal
    assert 0 < np.abs(narrow - sgn).max() < 1e-3


@pytest.mark.parametrize(
    "bad,needle",
    [
        ("reference.q2d_friction=coulomb", "allowed sgn, tanh, none"),
        ("reference.q2d_friction_eps=0", "q2d_friction_eps = 0.0: must be a finite number > 0"),
        ("reference.q2d_friction_eps=nan", "q2d_friction_eps = nan"),
    ],
)
def test_bad_arm_friction_values_name_the_key(bad, needle):
    with pytest.raises(ConfigError) as e:
        apply_overrides(get_preset("manipulator"), [bad])
    assert needle in str(e.value) and "\n" not in str(e.value)
