"""The long-horizon study: perturbations of the reference start, eq 51 alone, growth fits."""

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.reference import cart_reference, manipulator_reference
from umsnn_mj.sim.runner import simulate
from umsnn_mj.studies.lyapunov import (ZeroDynamics, fit_growth, lyapunov_benettin, perturbed,
                                       reduce_rollout, zero_dynamics_separation)


def test_q2d0_offset_moves_only_the_reference_start():
    cfg = get_preset("manipulator")
    t = np.arange(2001) * 1e-3
    r = manipulator_reference(t, cfg.q0, apply_overrides(cfg, ["reference.q2d0_offset=1e-3"]).reference,
                              cfg.params)
    assert r.q_d[0, 1] == cfg.q0[1] - 1e-3
    # the same as integrating from a plant started 1e-3 lower (q1d unchanged)
    s = manipulator_reference(t, (cfg.q0[0], cfg.q0[1] - 1e-3), cfg.reference, cfg.params)
    np.testing.assert_array_equal(r.q_d, s.q_d)
    with pytest.raises(ConfigError):
        apply_overrides(cfg, ["reference.q2d0_offset=nan"])


def test_x_d0_offset_moves_the_cart_reference_start():
    cfg = get_preset("vibro-cart")
    t = np.arange(1001) * 1e-3
    c = apply_overrides(cfg, ["reference.x_d0_offset=2e-3"]).reference
    r = cart_reference(t, cfg.q0, c, cfg.params)
    s = cart_reference(t, cfg.q0, cfg.reference, cfg.params)
    np.testing.assert_allclose(r.q_d[:, 1], s.q_d[:, 1] - 2e-3, atol=1e-15)


@pytest.mark.parametrize("where", ["reference", "plant"])
def test_perturbed_sets_q2_minus_q2d_at_start(where):
    cfg = perturbed(get_preset("manipulator"), 1e-4, where)
    q2d0 = cfg.q0[1] - cfg.reference.q2d0_offset
    assert cfg.q0[1] - q2d0 == pytest.approx(1e-4, rel=1e-9)
    base = get_preset("manipulator")
    if where == "plant":  # same reference start for every eps
        assert q2d0 == pytest.approx(base.q0[1], abs=1e-15)
    else:
        assert cfg.q0 == base.q0


def test_zero_dynamics_equals_the_reference_integrator():
    """The compiled RK4 of eq 51 is manipulator_reference's integrator, bit for bit."""
    cfg = apply_overrides(get_preset("manipulator"), ["reference.q2d0_offset=1e-3"])
    t, sep, q2d = zero_dynamics_separation(cfg, [1e-6], duration=20.0, dt=1e-3)
    ref = manipulator_reference(np.arange(20001) * 1e-3, cfg.q0, cfg.reference, cfg.params)
    np.testing.assert_array_equal(q2d, ref.q_d[::1000, 1])
    assert t[-1] == 20.0 and sep.shape == (21, 1) and sep[0, 0] == pytest.approx(1e-6)


def test_benettin_without_coupling_is_neutral():
    """q1d constant and no friction: eq 51 is q2dd = -a2 sin(t) / a3, linear in the state, its
    tangent map [[1, t], [0, 1]] grows only linearly: over T seconds Benettin's estimate is
    about ln(T) / T (0.026 at 200 s), not an exponential rate."""
    cfg = apply_overrides(get_preset("manipulator"),
                          ["reference.amplitude=0", "reference.ramp=0", "params.c2=0", "q0=0,-0.09"])
    b = lyapunov_benettin(cfg, duration=200.0, dt=1e-3, n_dirs=2)
    assert 0.0 <= b["lambda"] < 1.5 * np.log(200.0) / 200.0
    again = lyapunov_benettin(cfg, duration=200.0, dt=1e-3, n_dirs=2)
    assert again["lambda_per_direction"] == b["lambda_per_direction"]


def test_fit_growth_recovers_a_slope():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 400.0)
    d = 1e-9 * np.exp(0.03 * t) * np.exp(rng.normal(0, 0.2, t.size))
    slope, se, t0, t1 = fit_growth(t, d, t_lo=20.0, d_hi=1e-2)
    assert slope == pytest.approx(0.03, abs=3 * se + 1e-4)
    assert t0 == 20.0 and d[int(t1)] < 1e-2
    assert fit_growth(t, d, t_lo=399.0, d_hi=1.0) is None


def test_reduce_rollout_first_torque_excursion():
    cfg = apply_overrides(get_preset("manipulator"), ["sim.duration=3"])
    r = simulate(cfg, keep=True)
    red = reduce_rollout(r, every=1.0, settle=1.0, tau_limit=1.0)
    tau = r.topics["/control"]["tau"]
    first = r.t[np.nonzero(np.abs(tau) > 1.0)[0][0]]
    assert red["summary"]["t_tau_over"] == first
    assert red["summary"]["max_tau"] == np.abs(tau).max()
    assert red["series"]["q2err"].shape == (3,)
    assert red["series"]["q2err"][0] == np.abs(r.topics["/errors"]["q_tilde"][:1000, 1]).max()
    late = r.t > 1.0
    assert red["summary"]["rms_q1"] == pytest.approx(np.sqrt(np.mean(r.topics["/errors"]["q_tilde"][late, 0] ** 2)))


def test_zero_dynamics_grid_matches_steps():
    zd = ZeroDynamics(get_preset("manipulator"), 1e-3, 1.0)
    assert zd.n == 1000 and zd.drive.shape == (1001, 3) and zd.mid.shape == (1000, 3)
