"""The dm_control environments: dm_env's and Gymnasium's own checks, honest specs, the reward.

Episodes here are a few control steps long (``environment_kwargs={"time_limit": ...}``): the
cart steps at 2e-5 s, and the checks are about the interface, not about long runs.
"""

from __future__ import annotations

import warnings

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_control.utils import rewards
from dm_env import test_utils

from umsnn_mj import envs
from umsnn_mj.errors import ConfigError
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.reference import reference_stream

PLANTS = ("manipulator", "vibro-cart")
N_STEPS = 10  # control steps in a test episode
RANGE = {"manipulator": 100.0, "vibro-cart": 2.0}  # N m, the MJCF motors' ctrlrange


def short_env(plant, n=N_STEPS, **kw):
    """An episode of n control steps (half a step of slack: time_limit / dt is a float)."""
    dt = get_preset(plant).sim.control_period
    return envs.load(plant, environment_kwargs={"time_limit": (n - 0.5) * dt}, **kw)


def random_actions(spec, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield rng.uniform(spec.minimum, spec.maximum).astype(spec.dtype)


# --- dm_env's own conformance suite ---------------------------------------------------------


class _Conformance(test_utils.EnvironmentTestMixin):
    plant = ""

    def make_object_under_test(self):
        return short_env(self.plant)

    def make_action_sequence(self):
        # random in-spec actions, long enough to reach LAST and the FIRST after it
        yield from random_actions(self.environment.action_spec(), 3 * N_STEPS)


class TestManipulatorConformance(_Conformance, absltest.TestCase):
    plant = "manipulator"


class TestVibroCartConformance(_Conformance, absltest.TestCase):
    plant = "vibro-cart"


# --- Gymnasium, through shimmy -----------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
def test_gymnasium_check_env(plant):
    from gymnasium.utils.env_checker import check_env
    from shimmy import DmControlCompatibilityV0

    env = DmControlCompatibilityV0(short_env(plant))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    # What Gymnasium only recommends, and we do not follow: finite observation bounds (angles,
    # speeds and the cart's x are unbounded, dm_control's Array specs say so) and a [-1, 1]
    # action Box (ours is in N m, as MuJoCo's ctrl; gymnasium.wrappers.RescaleAction gives
    # [-1, 1] to those who want it). Any other warning fails.
    advice = (
        "observation space minimum value is -infinity",
        "observation space maximum value is infinity",
        "we recommend using a symmetric and normalized space",
    )
    other = [str(w.message) for w in caught if not any(a in str(w.message) for a in advice)]
    assert other == []
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert 0.0 <= reward <= 1.0 and not terminated


# --- specs that tell the truth -----------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
def test_action_spec_is_the_actuator_range(plant):
    env = short_env(plant)
    spec = env.action_spec()
    assert spec.shape == (1,) and spec.dtype == np.float64
    np.testing.assert_array_equal(spec.minimum, [-RANGE[plant]])
    np.testing.assert_array_equal(spec.maximum, [RANGE[plant]])
    m = env.physics.model
    np.testing.assert_array_equal(m.actuator_ctrlrange[0], [-RANGE[plant], RANGE[plant]])


@pytest.mark.parametrize("plant", PLANTS)
def test_observations_are_as_specified(plant):
    env = short_env(plant)
    spec = env.observation_spec()
    assert tuple(spec) == envs.OBSERVATIONS
    ts = env.reset()
    ref = reference_stream(env.task.cfg)
    dt = env.task.cfg.sim.control_period
    for k in range(N_STEPS):
        obs = ts.observation
        assert tuple(obs) == envs.OBSERVATIONS
        for name, s in spec.items():
            assert np.shape(obs[name]) == s.shape and np.asarray(obs[name]).dtype == np.float64, name
            s.validate(obs[name])
        row = ref.next(1)[0]  # the run's reference, row k
        np.testing.assert_array_equal(obs["q_d"], row[0:2])
        np.testing.assert_array_equal(obs["qdot_d"], row[2:4])
        np.testing.assert_array_equal(obs["qddot_d"], row[4:6])
        assert obs["time"] == k * dt
        qadr, vadr = env.task.plant.addresses(env.physics.model.ptr)
        np.testing.assert_array_equal(obs["q"], env.physics.data.qpos[qadr])
        np.testing.assert_array_equal(obs["qdot"], env.physics.data.qvel[vadr])
        ts = env.step(np.zeros(1))


@pytest.mark.parametrize("plant", PLANTS)
def test_episode_ends_at_the_time_limit(plant):
    env = short_env(plant)
    ts, n = env.reset(), 0
    while not ts.last():
        ts = env.step(np.zeros(1))
        n += 1
    assert n == N_STEPS and ts.discount == 1.0
    assert env.step(np.zeros(1)).first()


@pytest.mark.parametrize("plant", PLANTS)
def test_random_actions_at_the_bounds_are_fine(plant):
    """Honest bounds: bang-bang and uniform random torques within the range for 500 steps
    give finite states and no MuJoCo warning (a bad qacc would raise PhysicsError)."""
    env = short_env(plant, n=500)
    spec = env.action_spec()
    for seed, acts in enumerate((random_actions(spec, 500), (spec.maximum * s for s in [1, -1] * 250))):
        ts = env.reset()
        for a in acts:
            ts = env.step(a)
        assert ts.last() and ts.discount == 1.0, seed
        assert np.all(np.isfinite(ts.observation["q"])) and np.all(np.isfinite(ts.observation["qdot"]))
        assert env.physics.data.warning.number.sum() == 0


# --- the reward ---------------------------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
def test_reward_falls_with_the_tracking_error(plant):
    env = short_env(plant)
    env.reset()
    task, physics = env.task, env.physics
    qadr, _ = task.plant.addresses(physics.model.ptr)
    q_d = env.task._row[0]
    errors = [0.0, 0.01, 0.05, 0.1, 0.2, -0.05]
    got = []
    for e in errors:
        physics.data.qpos[qadr[0]] = q_d + e
        got.append(task.get_reward(physics))
    # u = 0 after reset: the torque term is 1, the tracking term 0.1 ** ((e / margin) ** 2)
    np.testing.assert_allclose(got, [0.1 ** ((e / envs.ERROR_MARGIN) ** 2) for e in errors], rtol=1e-12)
    assert got[0] == 1.0 and got[1] > got[2] > got[3] > got[4] > 0.0
    assert got[3] == pytest.approx(0.1) and got[5] == pytest.approx(got[2], rel=1e-12)


@pytest.mark.parametrize("plant", PLANTS)
def test_reward_is_its_definition(plant):
    """r = 0.1 ** ((q_tilde_c / margin) ** 2) * (4 + 1 - (u / u_max) ** 2) / 5 at every step."""
    env = short_env(plant, n=30, task_kwargs={"error_margin": 0.02})
    spec = env.action_spec()
    ts = env.reset()
    for a in random_actions(spec, 30, seed=1):
        ts = env.step(a)
        e = ts.observation["q"][0] - ts.observation["q_d"][0]
        u = float(np.clip(a[0], spec.minimum[0], spec.maximum[0]))
        expected = 0.1 ** ((e / 0.02) ** 2) * (4 + 1 - (u / spec.maximum[0]) ** 2) / 5
        assert ts.reward == pytest.approx(expected, rel=1e-12, abs=1e-300)
        assert 0.0 <= ts.reward <= 1.0


def test_reward_is_dm_controls_tolerance():
    """The closed form equals dm_control's rewards.tolerance, inside and beyond the margins."""
    rng = np.random.default_rng(2)
    for e, u in zip(rng.normal(0, 0.15, 200), rng.uniform(-3, 3, 200)):
        expected = (
            rewards.tolerance(e, margin=0.1, sigmoid="gaussian", value_at_margin=0.1)
            * (4 + rewards.tolerance(u, margin=2.0, sigmoid="quadratic", value_at_margin=0.0))
            / 5
        )
        assert envs.reward(e, u, error_margin=0.1, u_max=2.0) == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert envs.reward(0.0, 0.0, error_margin=0.1, u_max=2.0) == 1.0
    assert envs.reward(0.0, 2.0, error_margin=0.1, u_max=2.0) == 0.8


def test_our_law_earns_more_than_random():
    """0.3 s of the arm: the law tracks (reward ~1 per step); random torques do not."""
    env = short_env("manipulator", n=300)
    law = envs.ControllerPolicy(env.task.cfg)
    noise = random_actions(env.action_spec(), 300)
    returns = []
    for policy in (law, lambda ts: next(noise)):
        ts, total = env.reset(), 0.0
        while not ts.last():
            ts = env.step(policy(ts))
            total += ts.reward
        returns.append(total)
    assert returns[0] > 0.99 * 300 and returns[1] < 0.9 * returns[0]


# --- termination, load(), errors -----------------------------------------------------------------


def test_state_beyond_state_max_ends_the_episode_with_discount_0():
    env = envs.load("manipulator", sim={"state_max": 0.05})  # q(0) = (0.09, -0.09) is beyond
    env.reset()
    ts = env.step(np.zeros(1))
    assert ts.last() and ts.discount == 0.0


@pytest.mark.parametrize("plant", PLANTS)
def test_non_finite_state_is_a_failure(plant):
    env = short_env(plant)
    env.reset()
    task, physics = env.task, env.physics
    assert task.get_termination(physics) is None
    physics.data.qvel[-1] = np.nan  # any dof, as the runner's check: the cart's z too
    assert task.get_termination(physics) == 0.0


def test_load_applies_preset_and_overrides():
    env = envs.load(
        "manipulator", preset="theorem1", overrides=["controller.K1=3"], seed=4, sim={"duration": 2.0}, q0=(0.1, -0.1)
    )
    expected = apply_overrides(
        get_preset("manipulator", "theorem1"), ["controller.K1=3", "seed=4", "sim.duration=2", "q0=0.1,-0.1"]
    )
    assert env.task.cfg == expected
    assert envs.ALL_TASKS == (("manipulator", "track"), ("vibro-cart", "track"))


@pytest.mark.parametrize("plant", PLANTS)
def test_same_actions_same_episode(plant):
    a, b = short_env(plant), short_env(plant)
    ta, tb = a.reset(), b.reset()
    for act in random_actions(a.action_spec(), N_STEPS):
        ta, tb = a.step(act), b.step(act)
        for k in ta.observation:
            np.testing.assert_array_equal(ta.observation[k], tb.observation[k])
        assert ta.reward == tb.reward


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: envs.load("acrobot"), "allowed manipulator, vibro-cart"),
        (lambda: envs.load("manipulator", "swingup"), "allowed track"),
        (lambda: envs.load("manipulator", preset="nope"), "allowed default"),
        (lambda: envs.load("manipulator", duration=3), "allowed seed"),
        (lambda: envs.load("manipulator", sim=3), "a dict of sim fields"),
        (lambda: envs.load("manipulator", sim={"durration": 3}), "sim has"),
        (lambda: envs.load("manipulator", environment_kwargs={"n_sub_steps": 5}), "sim.control_every"),
        (lambda: envs.load("manipulator", task_kwargs={"error_margin": 0}), "error_margin"),
    ],
)
def test_bad_arguments_raise_config_error(call, needle):
    with pytest.raises(ConfigError) as e:
        call()
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_first_timestep_has_no_reward():
    ts = short_env("manipulator").reset()
    assert ts.step_type is dm_env.StepType.FIRST and ts.reward is None and ts.discount is None
