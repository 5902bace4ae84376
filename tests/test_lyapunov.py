"""The long-horizon study: perturbations of the reference start, eq 51 alone, growth fits."""

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.reference import cart_reference, manipulator_reference
from umsnn_mj.sim.runner import simulate
from umsnn_mj.studies.lyapunov import (
    ZeroDynamics,
    ablation,
    benettin_starts,
    fit_growth,
    friction_law_vs_plant,
    lyapunov_benettin,
    perturbed,
    positive_floor,
    reduce_rollout,
    rk4_stable_eps,
    zero_dynamics_separation,
)


def test_q2d0_offset_moves_only_the_reference_start():
    cfg = get_preset("manipulator")
    t = np.arange(2001) * 1e-3
    r = manipulator_reference(t, cfg.q0, apply_overrides(cfg, ["reference.q2d0_offset=1e-3"]).reference, cfg.params)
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
    cfg = apply_overrides(
        get_preset("manipulator"), ["reference.amplitude=0", "reference.ramp=0", "params.c2=0", "q0=0,-0.09"]
    )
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


# Linearised about a rest point of eq 51 (q1d = 0, the printed gravity G2 = m2 lc2 g cos(q1 + q2),
# viscous fv2, no Coulomb term, no disturbance), the tangent dynamics are
# a3 x'' + fv2 x' +- k x = 0 with k = m2 lc2 g: their exponents are known in closed form.
KNOWN = [
    "reference.amplitude=0",
    "reference.ramp=0",
    "params.gravity=printed",
    "params.fv2=0.5",
    "params.c2=0",
    "reference.q2d_disturbance=false",
]


def test_benettin_recovers_the_decay_rate_of_a_damped_oscillator():
    """Hanging at rest (q2 = -pi/2): underdamped, both exponents -fv2 / (2 a3) = -0.1814 1/s."""
    cfg = apply_overrides(get_preset("manipulator"), KNOWN + [f"q0=0,{-np.pi / 2!r}"])
    p = cfg.params
    a3, k = p.I2 + p.m2 * p.lc2**2, p.m2 * p.lc2 * p.g
    assert p.fv2 / (2 * np.sqrt(a3 * k)) < 1  # underdamped (zeta = 0.056)
    b = lyapunov_benettin(cfg, duration=200.0, dt=1e-3, n_dirs=4)
    # |(x, x')| of a tangent vector swings within a factor omega0 = sqrt(k / a3) along its
    # ellipse, so the log sum is off by at most ln(omega0) over the 190 s averaged (0.0062)
    tol = np.log(np.sqrt(k / a3)) / (200.0 - 10.0)
    np.testing.assert_allclose(b["lambda_per_direction"], -p.fv2 / (2 * a3), atol=tol)


def test_benettin_recovers_the_growth_rate_of_a_saddle():
    """Upright at rest (q2 = +pi/2): a saddle, largest exponent (-fv2 + sqrt(fv2^2 + 4 a3 k)) / (2 a3)."""
    cfg = apply_overrides(get_preset("manipulator"), KNOWN + [f"q0=0,{np.pi / 2!r}"])
    p = cfg.params
    a3, k = p.I2 + p.m2 * p.lc2**2, p.m2 * p.lc2 * p.g
    lam = (-p.fv2 + np.sqrt(p.fv2**2 + 4 * a3 * k)) / (2 * a3)  # 3.0916 1/s
    # 8 s: before the round-off offset of cos(pi/2) has grown the base solution off the point
    b = lyapunov_benettin(cfg, duration=8.0, dt=1e-3, n_dirs=4, t_skip=1.0, renorm=0.5, block=1.0)
    # after 1 s the stable component has shrunk by exp(-6.5) relative; what is left is RK4's
    # error at h lambda = 3e-3 and that transient over 7 s: measured 2e-5 .. 5e-4
    np.testing.assert_allclose(b["lambda_per_direction"], lam, atol=1e-3)


def test_starts_integrated_together_equal_one_at_a_time():
    cfg = get_preset("manipulator")
    starts = [(-0.09, 0.0), (0.5, 0.5)]
    both = benettin_starts(cfg, starts, duration=30.0, dt=1e-3, n_dirs=2, checkpoints=(20.0,))
    for (x, v), b in zip(starts, both):
        one = lyapunov_benettin(
            apply_overrides(cfg, [f"reference.q2d0_offset={cfg.q0[1] - x!r}"]),
            duration=30.0,
            dt=1e-3,
            n_dirs=2,
            q2d_dot0=v,
        )
        assert b["lambda_per_direction"] == one["lambda_per_direction"]
        assert b["start"] == [x, v] and set(b["lambda_at"]) == {20.0}


def test_ablation_reports_a_spread_per_variant():
    variants = {"sgn": [], "tanh 1e-6": ["reference.q2d_friction=tanh", "reference.q2d_friction_eps=1e-6"]}
    r = ablation(
        duration=40.0, n_dirs=1, variants=variants, ramps=(0.0, 3.0), q2d0=(-0.09, 1.0), q2ddot0=(0.0,), long_duration=0
    )
    for v in r["variants"].values():
        lam = [row["lambda"] for row in v["rows"]]
        assert v["n"] == 4 and len(lam) == 4 and v["min"] <= v["q25"] <= v["median"] <= v["q75"] <= v["max"]
        assert v["frac_positive"] == np.mean(np.array(lam) > positive_floor(40.0)) and r["positive"] > 0
        assert v["default_start_short"]["ramp"] == 3.0 and "default_start" not in v
    assert not r["variants"]["sgn"]["rk4_unstable"] and r["variants"]["tanh 1e-6"]["rk4_unstable"]
    from umsnn_mj.viz.report import ablation_lines

    text = "\n".join(ablation_lines(r))
    for name, v in r["variants"].items():  # one row per variant, its median and range
        row = next(line for line in text.splitlines() if line.startswith(f"| {name}"))
        assert f"{v['median']:+.4f}" in row and f"{v['min']:+.4f} .. {v['max']:+.4f}" in row
    assert "RK4 unstable" in text and "4 starts" in text
    assert rk4_stable_eps(get_preset("manipulator"), 1e-3) == pytest.approx(5.2e-6, rel=0.01)


def test_fit_friction_law_recovers_a_tanh_width():
    from umsnn_mj.crosscheck.friction import ARM_FRICTION_EPS, fit_friction_law

    v = np.linspace(-1e-3, 1e-3, 2001)
    fit = fit_friction_law(v, -0.02 * np.tanh(v / 3e-5), 0.02)
    step = ARM_FRICTION_EPS[1] / ARM_FRICTION_EPS[0]  # the grid's ratio, 10^(1/8)
    assert 3e-5 / step < fit["eps_best"] < 3e-5 * step
    assert fit["rms_tanh_best"] < fit["rms_sgn"]
    assert fit_friction_law(v, -0.02 * np.sign(v), 0.02)["rms_sgn"] == 0.0


@pytest.mark.slow
def test_mujoco_elbow_friction_is_bounded_and_soft():
    """The elbow's frictionloss: |force| <= c2, below c2 it creeps instead of sticking, and a
    narrow tanh fits it better than sgn (8 s of each motion; ~10 s on a loaded 2-core machine)."""
    from umsnn_mj.crosscheck.friction import passive_joint_friction

    r = passive_joint_friction(duration=8.0)
    c2 = r["c2"]
    for k in ("reversal", "sticking", "reference"):
        assert r[k]["max_abs_f"] <= c2 * (1 + 1e-9)
        assert r[k]["rms_tanh_best"] < r[k]["rms_sgn"]
    s = r["sticking"]  # 0.015 N m < c2: an exact Coulomb joint would not move
    assert s["frac_unsaturated"] == 1.0 and 0 < s["max_abs_v"] < 1e-4  # measured 6.1e-5 rad/s
    assert r["reversal"]["n_reversals"] >= 1 and r["reference"]["n_reversals"] >= 1
    # the widths that fit (measured 7.5e-5 creeping, 1.8e-5 along the reference): 1e-5 .. 1e-4
    for k in ("sticking", "reference"):
        assert 1e-5 <= r[k]["eps_best"] <= 1e-4


@pytest.mark.slow
def test_eq51_with_sgn_follows_mujocos_passive_joint():
    """Driven by the q1 MuJoCo measured, eq 51 with c2 sgn(v) stays on MuJoCo's q2 (the two
    integrators' error at 1 ms, measured 2.5e-4 rad over 5 s; tanh 1e-3: 1.3e-3) while eq 51
    without friction is off by 0.28 rad (~5 s on a loaded machine)."""
    r = friction_law_vs_plant(
        duration=5.0,
        times=(5.0,),
        laws={
            "sgn": [],
            "none": ["reference.q2d_friction=none"],
            "tanh 1e-3": ["reference.q2d_friction=tanh", "reference.q2d_friction_eps=1e-3"],
        },
    )
    e = {k: v["5"] for k, v in r["laws"].items()}
    assert e["sgn"] < 1e-3 and e["none"] > 0.1 and e["sgn"] < e["tanh 1e-3"]
