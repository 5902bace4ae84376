"""Perturbation channels: each does what it says, a zero level changes nothing, both loops agree."""

import math

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.sim import runner
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.perturb import Perturbations
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.runner import simulate


def run(*extra, plant="manipulator", duration=2.0, fast=None, preset="default"):
    cfg = apply_overrides(get_preset(plant, preset), [f"sim.duration={duration}", *extra])
    return simulate(cfg, keep=True, fast=fast)


def arrays(r):
    return {(tp, k): v for tp, d in r.topics.items() for k, v in d.items()}


def assert_same(a, b):
    for key, v in arrays(a).items():
        np.testing.assert_array_equal(v, arrays(b)[key], err_msg=str(key))


def test_measurement_noise_has_the_statistics_asked_for():
    sq, sqd = (1e-3, 2e-3), (0.01, 0.03)
    r = run(f"perturb.q_noise={sq[0]},{sq[1]}", f"perturb.qd_noise={sqd[0]},{sqd[1]}", duration=4.0)
    S, R, E = r.topics["/state"], r.topics["/reference"], r.topics["/errors"]
    nq = E["q_tilde"] - (S["q"] - R["q_d"])  # what the law saw minus the truth
    nqd = E["qdot_tilde"] - (S["qdot"] - R["qdot_d"])
    n = len(nq)
    for noise, sigma in ((nq, sq), (nqd, sqd)):
        for j in range(2):
            # 4000 samples: the mean within 4 standard errors, the std within 5 % (3 of its
            # standard errors, 1 / sqrt(2 n) = 1.1 %)
            assert abs(noise[:, j].mean()) < 4 * sigma[j] / math.sqrt(n)
            assert noise[:, j].std() == pytest.approx(sigma[j], rel=0.05)
        assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 0.1  # independent joints
    # seeded: the same config, the same noise; another seed, other noise
    again = run(f"perturb.q_noise={sq[0]},{sq[1]}", f"perturb.qd_noise={sqd[0]},{sqd[1]}", duration=4.0)
    assert_same(r, again)
    other = run(f"perturb.q_noise={sq[0]},{sq[1]}", "seed=1", duration=0.1)
    assert not np.array_equal(other.topics["/errors"]["q_tilde"], r.topics["/errors"]["q_tilde"][:100])


@pytest.mark.parametrize("k", [1, 3, 17])
def test_measurement_delay_is_exactly_k_steps(k):
    r = run(f"perturb.meas_delay={k}", duration=1.0)
    q, q_d, qt = r.topics["/state"]["q"], r.topics["/reference"]["q_d"], r.topics["/errors"]["q_tilde"]
    np.testing.assert_array_equal(qt[k:], q[:-k] - q_d[k:])  # the law saw q from k steps back
    np.testing.assert_array_equal(qt[:k], q[0] - q_d[:k])  # before that: the first measurement
    qd, qdd, qdt = r.topics["/state"]["qdot"], r.topics["/reference"]["qdot_d"], r.topics["/errors"]["qdot_tilde"]
    np.testing.assert_array_equal(qdt[k:], qd[:-k] - qdd[k:])


@pytest.mark.parametrize("k", [1, 4])
def test_torque_delay_is_exactly_k_steps(k):
    r = run(f"perturb.tau_delay={k}", duration=1.0)
    tau, applied = r.topics["/control"]["tau"], r.topics["/control"]["tau_applied"]
    np.testing.assert_array_equal(applied[k:], tau[:-k])
    np.testing.assert_array_equal(applied[:k], 0.0)  # nothing has arrived yet


def test_saturation_clips_the_applied_torque():
    r = run("perturb.tau_limit=1.5", duration=3.0)
    tau, applied = r.topics["/control"]["tau"], r.topics["/control"]["tau_applied"]
    assert np.abs(tau).max() > 1.5  # the law asks for more (measured up to ~8 N m while ramping)
    np.testing.assert_array_equal(applied, np.clip(tau, -1.5, 1.5))


def test_lag_is_first_order_with_its_time_constant():
    T, dt = 0.05, 1e-3
    r = run(f"perturb.tau_lag={T}", duration=1.0)
    tau, applied = r.topics["/control"]["tau"], r.topics["/control"]["tau_applied"]
    a = 1 - math.exp(-dt / T)
    want, lag = np.empty_like(tau), 0.0
    for k, u in enumerate(tau):
        lag = lag + a * (u - lag)
        want[k] = lag
    np.testing.assert_array_equal(applied, want)
    # a unit step reaches 1 - 1/e after T: the discrete filter is exact at the sample times
    cfg = apply_overrides(get_preset("manipulator"), [f"perturb.tau_lag={T}"])
    p = Perturbations(cfg, dt)
    out = [p.actuate(k, 1.0, np.zeros(7)) for k in range(200)]
    assert out[int(round(T / dt)) - 1] == pytest.approx(1 - math.exp(-1), rel=1e-12)


def test_torque_noise_is_added_after_the_limit():
    r = run("perturb.tau_noise=0.2", "perturb.tau_limit=1.0", duration=4.0)
    tau, applied = r.topics["/control"]["tau"], r.topics["/control"]["tau_applied"]
    noise = applied - np.clip(tau, -1.0, 1.0)
    assert noise.std() == pytest.approx(0.2, rel=0.05)  # 4000 samples: 3 standard errors
    assert abs(noise.mean()) < 4 * 0.2 / math.sqrt(len(noise))


def test_pushes_are_gaussian_pulses_at_seeded_random_times():
    amp, interval, width = 2.0, 1.0, 0.05
    extra = [f"perturb.push={amp},0", f"perturb.push_interval={interval}", f"perturb.push_width={width}"]
    r = run(*extra, duration=10.0)
    p = r.topics["/disturbance"]["push"]
    t = r.topics["/disturbance"]["t"]
    assert np.all(p[:, 1] == 0.0) and np.abs(p[:, 0]).max() > 0
    # peaks: local maxima of |p| above half the amplitude
    a = np.abs(p[:, 0])
    peaks = np.nonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (a[1:-1] > amp / 2))[0] + 1
    assert 5 <= len(peaks) <= 20  # 10 s at one pulse per 0.5 .. 1.5 s
    np.testing.assert_allclose(a[peaks], amp, rtol=1e-3)  # sampled at most 0.5 ms from the centre
    gaps = np.diff(t[peaks])
    assert gaps.min() >= 0.5 * interval - 2e-3 and gaps.max() <= 1.5 * interval + 2e-3
    assert {np.sign(p[i, 0]) for i in peaks} == {-1.0, 1.0}  # random signs
    # the shape: a Gaussian of the given width around the first peak
    c = peaks[0]
    near = slice(c - 100, c + 101)
    fit = np.polyfit(t[near] - t[c], np.log(np.abs(p[near, 0])), 2)
    assert -1 / (2 * fit[0]) == pytest.approx(width**2, rel=1e-2)  # log of a Gaussian: a parabola
    # the plant feels them: the same run without pushes differs
    assert not np.array_equal(run(duration=10.0).topics["/state"]["q"], r.topics["/state"]["q"])


def test_pushes_do_not_depend_on_chunking(monkeypatch):
    extra = ["perturb.push=1,0.5", "perturb.push_interval=0.3", "perturb.q_noise=1e-4,1e-4", "perturb.tau_noise=0.1"]
    a = run(*extra, duration=1.5)
    monkeypatch.setattr(runner, "CHUNK_STEPS", 211)
    assert_same(a, run(*extra, duration=1.5))


ZERO = [
    "perturb.q_noise=0,0",
    "perturb.qd_noise=0,0",
    "perturb.meas_delay=0",
    "perturb.tau_delay=0",
    "perturb.tau_lag=0",
    "perturb.tau_limit=0",
    "perturb.tau_noise=0",
    "perturb.push=0,0",
    "model_error_pct.m2=0",
]
SMALL = [
    "perturb.q_noise=1e-6,0",
    "perturb.qd_noise=0,1e-5",
    "perturb.meas_delay=1",
    "perturb.tau_delay=1",
    "perturb.tau_lag=1e-4",
    "perturb.tau_limit=100",
    "perturb.tau_noise=1e-6",
    "perturb.push=1e-3,0 perturb.push_interval=0.2",
    "model_error_pct.m2=1e-6",
]


@pytest.mark.parametrize("zero,small", list(zip(ZERO, SMALL)))
def test_a_zero_level_changes_nothing_and_a_small_one_does(zero, small):
    base = run(duration=1.0)
    assert_same(base, run(zero, duration=1.0))
    if small == "perturb.tau_limit=100":  # a limit the run never reaches: nothing changes either
        assert_same(base, run(small, duration=1.0))
        small = "perturb.tau_limit=1"
    changed = run(*small.split(), duration=1.0)
    assert not np.array_equal(changed.topics["/state"]["q"], base.topics["/state"]["q"])


@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_compiled_and_readable_loops_apply_the_same_perturbations(plant):
    extra = [
        "perturb.q_noise=1e-4,2e-4",
        "perturb.qd_noise=1e-3,1e-3",
        "perturb.meas_delay=2",
        "perturb.tau_delay=1",
        "perturb.tau_lag=0.01",
        "perturb.tau_limit=5",
        "perturb.tau_noise=0.01",
        "perturb.push=0.5,0.2",
        "perturb.push_interval=0.1",
        "model_error_pct.m2=5",
    ]
    if plant == "vibro-cart":
        extra[-1] = "model_error_pct.m=5"
    dur = 0.4 if plant == "manipulator" else 0.05
    a, b = run(*extra, plant=plant, duration=dur, fast=True), run(*extra, plant=plant, duration=dur, fast=False)
    assert a.extra["fast"] and not b.extra["fast"] and a.n_steps == b.n_steps
    for key, v in arrays(a).items():
        # the same equations; only the order of floating-point sums differs (BLAS dot vs loop)
        np.testing.assert_allclose(v, arrays(b)[key], rtol=1e-9, atol=1e-11, err_msg=str(key))


def test_baselines_get_the_same_channels():
    r = run("law=pd", "perturb.tau_limit=2", "perturb.tau_delay=3", duration=1.0)
    tau, applied = r.topics["/control"]["tau"], r.topics["/control"]["tau_applied"]
    np.testing.assert_array_equal(applied[3:], np.clip(tau[:-3], -2, 2))


@pytest.mark.parametrize(
    "bad,needle",
    [
        ("perturb.q_noise=-1,0", "two finite numbers >= 0"),
        ("perturb.meas_delay=1.5", "an integer"),
        ("perturb.tau_lag=-0.1", "perturb.tau_lag"),
        ("perturb.push_width=0", "perturb.push_width"),
        ("perturb.bogus=1", "perturb has"),
    ],
)
def test_bad_perturbation_values_name_the_key(bad, needle):
    with pytest.raises(ConfigError) as e:
        apply_overrides(get_preset("manipulator"), [bad])
    assert needle in str(e.value) and "\n" not in str(e.value)
