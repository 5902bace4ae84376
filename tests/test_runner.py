"""The closed loop: presets, divergence detection, determinism, overrides, dm_control path."""

import numpy as np
import pytest

from umsnn_mj.envs import ControllerPolicy, make_env
from umsnn_mj.errors import ConfigError
from umsnn_mj.sim.config import apply_overrides, from_dict
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.run import rollout_metrics
from umsnn_mj.sim.runner import simulate


def short(plant, preset="default", *extra, duration=1.0):
    return apply_overrides(get_preset(plant, preset), [f"sim.duration={duration}", *extra])


def test_manipulator_default_tracks_60s():
    """The paper's arm scenario: 60 s, default preset, errors small after the start."""
    r = simulate(get_preset("manipulator"))
    m = rollout_metrics(r)
    assert not r.diverged
    assert m["max_q1"] < 0.01  # rad after 4 s; measured 4e-4
    assert m["max_q2"] < 0.1  # rad after 4 s; measured 0.05 (q2 is only steered by its zero dynamics)
    assert -20 < m["tau_min"] and m["tau_max"] < 50  # the paper's torque envelope


@pytest.mark.slow
def test_cart_default_travels_7_cm_in_one_cycle():
    """The paper's cart: 7 cm +- 15 % in the paper's 6.6 s cycle, x_d within 3 % of the cart, tracking."""
    r = simulate(get_preset("vibro-cart"), keep=True)
    m = rollout_metrics(r)
    assert not r.diverged
    x = r.topics["/state"]["q"][:, 1]
    x_d = r.topics["/reference"]["q_d"][:, 1]
    assert 0.0595 <= m["cart_displacement"] <= 0.0805  # m; the paper's "about 7 cm"; measured 7.108 (RK4, box: 7.109)
    assert m["cart_cycles"] == 1 and m["cart_travel_cycle_mean"] == m["cart_displacement"]
    # the soft friction turns round early at the reversal (crosscheck.friction REASON_CYCLE): measured +1.69 %
    assert abs((x[-1] - x[0]) / (x_d[-1] - x_d[0]) - 1) < 0.03
    assert m["max_theta"] < 0.02  # rad after 1 s; measured 5.9e-5 (RK4: 6.7e-5)
    assert -1.0 < m["tau_min"] and m["tau_max"] < 1.0  # N m; measured [-0.65, 0.35]


@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_paper_literal_diverges_early_and_says_why(plant):
    # As printed, on the paper's unlimited motor (the preset's sim.motor_limit=false): 12 ms
    # (arm), 8 ms (cart). With the MJCF's motor the arm diverges at 30 ms, and the cart does not
    # diverge in 6.6 s: its +-2 N m clamp holds the state while the law's command chatters up
    # to 476 N m (measured).
    cfg = get_preset(plant, "paper-literal")
    assert cfg.sim.motor_limit is False
    r = simulate(cfg, keep=True)
    assert r.diverged
    assert r.t_diverged < 0.1  # s: the literal law blows up within milliseconds
    assert "tau" in r.reason or "state" in r.reason or "acceleration" in r.reason
    # what was recorded before the stop is finite
    assert np.all(np.isfinite(r.topics["/state"]["q"]))
    assert r.n_steps == len(r.topics["/control"]["tau"]) >= 1


@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_same_config_same_results(plant):
    cfg = short(plant, duration=0.3)
    a, b = simulate(cfg, keep=True), simulate(cfg, keep=True)
    for topic in a.topics:
        for k in a.topics[topic]:
            np.testing.assert_array_equal(a.topics[topic][k], b.topics[topic][k])


def test_control_period_is_integer_steps():
    cfg = short("manipulator", "default", "sim.control_every=2", "sim.timestep=5e-4", duration=0.2)
    r = simulate(cfg, keep=True)
    assert r.n_steps == 200
    np.testing.assert_allclose(np.diff(r.t), 1e-3)
    with pytest.raises(ConfigError):
        apply_overrides(cfg, ["sim.control_every=1.5"])


def test_state_bound_stops_run():
    cfg = short("manipulator", "default", "sim.tau_max=1.0", duration=2.0)
    r = simulate(cfg)
    assert r.diverged and "tau_max" in r.reason


def test_model_error_changes_plant_not_controller():
    base = short("manipulator", duration=0.5)
    err = apply_overrides(base, ["model_error_pct.m2=20"])
    assert err.true_params().m2 == pytest.approx(2.4) and err.params.m2 == 2.0
    a, b = simulate(base, keep=True), simulate(err, keep=True)
    np.testing.assert_array_equal(a.topics["/reference"]["q_d"], b.topics["/reference"]["q_d"])
    assert np.abs(a.topics["/state"]["q"] - b.topics["/state"]["q"]).max() > 0


@pytest.mark.parametrize(
    "bad,needle",
    [
        (["controller.K9=1"], "controller has"),
        (["controller.K1=abc"], "a number"),
        (["controller.sign=sign"], "allowed sgn, tanh"),
        (["sim.integrator=leapfrog"], "allowed euler"),
        (["params.m1=-2"], "m1"),
        (["nonsense=1"], "allowed params"),
        (["controller.K1"], "key=value"),
        (["model_error_pct.gravity=3"], "model_error_pct.gravity"),
    ],
)
def test_bad_overrides_name_the_key(bad, needle):
    with pytest.raises(ConfigError) as e:
        apply_overrides(get_preset("manipulator"), bad)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_config_round_trip():
    cfg = apply_overrides(get_preset("vibro-cart"), ["controller.theorem=1", "q0=1.0,0.1", "controller.Lambda=3,4"])
    assert from_dict(cfg.to_dict()) == cfg
    assert cfg.controller.Lambda == (3.0, 4.0) and cfg.q0 == (1.0, 0.1)


def test_unknown_preset():
    with pytest.raises(ConfigError, match="allowed default"):
        get_preset("manipulator", "nope")


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_dm_control_path_matches_runner(plant):
    cfg = short(plant, duration=0.2)
    env, policy = make_env(cfg), ControllerPolicy(cfg, record=True)
    ts = env.reset()
    qs = [ts.observation["q"]]
    while not ts.last():
        ts = env.step(policy(ts))
        qs.append(ts.observation["q"])
    r = simulate(cfg, fast=False, keep=True)  # the policy runs the readable law: bit-identical
    q = r.topics["/state"]["q"]
    np.testing.assert_array_equal(np.array(qs)[: len(q)], q)
    np.testing.assert_array_equal(np.array(policy.outputs[: len(q)]), r.topics["/control"]["tau"])


def test_theorem1_preset_runs():
    r = simulate(short("manipulator", "theorem1", duration=2.0), keep=True)
    assert not r.diverged
    assert np.any(r.topics["/adaptation"]["kappa"] > 0)  # kappa adapts only under Theorem 1


def test_printed_reference_step_is_what_breaks_the_default():
    """Deviation: with the printed q1d from t = 0 (1.48 rad step) the default diverges too."""
    r = simulate(short("manipulator", "default", "reference.ramp=0", duration=0.5))
    assert r.diverged and r.t_diverged < 0.05  # s; measured 13 ms


def test_nothing_in_the_law_steers_q2():
    """Deviation: tau_n acts through delta_c only. If q2d is not the zero-dynamics response
    (here: eq 51 without the disturbance), q2 drifts; the printed law then blows up, the
    default's saturated tau_n stays bounded, and neither brings q2 back."""
    # the printed law on the paper's unlimited motor (the MJCF's +-100 N m clamp keeps the state
    # bounded for the 8 s: the command still reaches 6.7e3 N m, measured)
    printed = short(
        "manipulator",
        "default",
        "reference.q2d_disturbance=false",
        "sim.motor_limit=false",
        "controller.tau_n_max=0",
        "controller.wrap_qn=false",
        duration=8.0,
    )
    default = short("manipulator", "default", "reference.q2d_disturbance=false", duration=8.0)
    for cfg in (printed, default):
        r = simulate(cfg, keep=True)
        e2 = np.abs(r.topics["/state"]["q"][:, 1] - r.topics["/reference"]["q_d"][:, 1])
        assert e2.max() > 0.5  # rad; with the disturbance in q2d it stays below 0.06
        if cfg is printed:
            assert r.diverged  # measured: |tau| > 1e4 N m at t = 4.97 s
        else:
            assert not r.diverged and max(abs(r.metrics["tau_min"]), abs(r.metrics["tau_max"])) < 60


@pytest.mark.slow
def test_the_long_horizon_switches_leave_the_first_minute_alone():
    """The default's tau_n saturation and wrapped q2 error act only once q2 has left q2d: over
    60 s the run is the printed law's (only the arithmetic of tau_n's formula differs)."""
    a = simulate(get_preset("manipulator"), keep=True)
    b = simulate(
        apply_overrides(get_preset("manipulator"), ["controller.tau_n_max=0", "controller.wrap_qn=false"]), keep=True
    )
    # measured 1.4e-20 rad and 1.3e-14 N m: rounding of the two forms of tau_n
    assert np.abs(a.topics["/state"]["q"] - b.topics["/state"]["q"]).max() < 1e-12
    assert np.abs(a.topics["/control"]["tau"] - b.topics["/control"]["tau"]).max() < 1e-10
