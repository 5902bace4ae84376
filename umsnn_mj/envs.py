"""Both plants as dm_control environments, and the adaptive NN law as a policy for them.

In the style of ``dm_control.suite.load``::

    from umsnn_mj import envs
    env = envs.load("manipulator")                 # or "vibro-cart"; task "track"
    env = envs.load("vibro-cart", sim={"duration": 1.0}, environment_kwargs={"time_limit": 0.5})
    policy = envs.ControllerPolicy(env.task.cfg)   # the paper's law; sees only the observations
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts))

The environment is a ``dm_control.rl.control.Environment`` (a ``dm_env.Environment``); wrap it
with ``shimmy.DmControlCompatibilityV0`` for Gymnasium. One control step of the config
(``sim.timestep * sim.control_every``: 1 ms for the arm, 2e-5 s for the cart) is one
environment step; an episode lasts ``sim.duration`` (60 s, 6.6 s) unless
``environment_kwargs={"time_limit": ...}`` says otherwise.

Action: the motor's torque in N m, shape (1,), bounded by the actuator's ``ctrlrange`` in the
MJCF (arm +-100 N m, cart +-2 N m; MuJoCo clamps to it).

Observations (an OrderedDict of float64 arrays), at the start of control step k, t = k dt:

* ``q``, ``qdot`` (2,): the state in the paper's order [q_c, q_n] (driven joint first);
* ``q_d``, ``qdot_d``, ``qddot_d`` (2,): the reference at t, from the run's reference stream
  (generated chunk by chunk as the episode goes, never precomputed);
* ``time`` (): t in s.

Reward, for the step that ends in the observed state (in [0, 1])::

    r = tracking * small_control
    tracking      = tolerance(q_c - q_d,c, margin=error_margin, gaussian, value_at_margin=0.1)
                  = 0.1 ** ((q_tilde_c / error_margin) ** 2)
    small_control = (4 + tolerance(u, margin=u_max, quadratic, value_at_margin=0)) / 5
                  = (4 + max(0, 1 - (u / u_max) ** 2)) / 5                 in [0.8, 1]

with dm_control's ``rewards.tolerance`` (as in its cartpole and acrobot), q_tilde_c the tracking
error of the driven joint (rad), u the torque applied in the step (the action clipped to the
actuator's range) and u_max the range's bound. ``error_margin`` defaults to 0.1 rad
(``task_kwargs={"error_margin": ...}``). The passive joint is not rewarded: the law steers it
only through its zero dynamics.

Termination: the episode ends with discount 0 when the state is non-finite or beyond
``sim.state_max`` (the runner's own divergence bound on the state), otherwise at the time limit
with discount 1. MuJoCo's bad-acceleration warning raises dm_control's ``PhysicsError``.

The task steps through the runner's own per-step plumbing (:class:`umsnn_mj.sim.runner.PlantIO`):
the observations ``q``, ``qdot`` are what a law measures (every ``perturb.*`` measurement
channel: noise, delay), the action goes through the actuation channels (delay, lag, limit,
noise) and the disturbance tau_d(t) and the pushes through qfrc_applied, exactly as in
:func:`umsnn_mj.sim.runner.simulate`; with :class:`ControllerPolicy` both paths give the same
trajectory (tests/test_runner.py). The reward and the termination read the plant's true state.
"""

from __future__ import annotations

import collections
import math

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from umsnn_mj.control.base import Reference
from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import PLANTS, get_plant
from umsnn_mj.sim.config import RunConfig, apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.reference import reference_stream
from umsnn_mj.sim.runner import PlantIO, build_controller, build_model

OBSERVATIONS = ("q", "qdot", "q_d", "qdot_d", "qddot_d", "time")  # names, in order
ERROR_MARGIN = 0.1  # rad, |q_tilde_c| at which the tracking term of the reward is 0.1

# keyword sections of load(**config_overrides): a dict of key -> value each
_SECTIONS = ("params", "controller", "baseline", "reference", "sim", "log", "perturb", "model_error_pct", "law_params")
_TOP_KEYS = ("seed", "q0", "qd0", "law", "mjcf", "mjcf_params")
# environment_kwargs that would change the control grid the reference and the law live on
_GRID_KWARGS = {"n_sub_steps": "sim.control_every", "control_timestep": "sim.control_every"}


class TrackingTask(base.Task):
    """Track the run's reference from cfg.q0, cfg.qd0 (see the module docstring).

    ``error_margin`` (rad): the driven joint's error at which the tracking term is 0.1.
    ``random``: the task draws nothing (the initial state is cfg's); kept for dm_control.
    """

    def __init__(self, cfg: RunConfig, *, error_margin: float = ERROR_MARGIN, random=None):
        if not (np.isfinite(error_margin) and error_margin > 0):
            raise ConfigError(f"error_margin = {error_margin!r}: a finite angle > 0 (rad)")
        super().__init__(random=random if random is not None else cfg.seed)
        self.cfg = cfg
        self.plant = get_plant(cfg.plant)
        self.error_margin = float(error_margin)
        self.dt = cfg.sim.control_period  # s, one environment step
        self._io = None
        self._qadr = self._vadr = None
        self._ref = None
        self._row = np.zeros(6)
        self.k = 0  # control steps done in this episode
        self._u = 0.0  # torque applied in the last step (N m)
        self._lo, self._hi, self._u_max = -np.inf, np.inf, cfg.sim.tau_max  # set from the model

    # --- specs ---------------------------------------------------------------------------------
    def observation_spec(self, physics):
        shapes = {"time": ()}
        return collections.OrderedDict(
            (name, specs.Array(shapes.get(name, (2,)), np.float64, name=name)) for name in OBSERVATIONS
        )

    # action_spec: base.Task's, i.e. dm_control.mujoco.action_spec(physics) from ctrlrange

    # --- episode -------------------------------------------------------------------------------
    def initialize_episode(self, physics):
        m = physics.model.ptr
        self._io = PlantIO(self.cfg, m)  # fresh channels: delays, lag and noise start over
        self._qadr, self._vadr = self._io.qadr, self._io.vadr
        a = self._io.act
        lo, hi = m.actuator_ctrlrange[a]
        self._lo, self._hi = (lo, hi) if m.actuator_ctrllimited[a] else (-np.inf, np.inf)
        self._u_max = max(abs(lo), abs(hi)) if m.actuator_ctrllimited[a] else self.cfg.sim.tau_max
        physics.data.qpos[self._qadr] = self.cfg.q0
        physics.data.qvel[self._vadr] = self.cfg.qd0
        self._ref = reference_stream(self.cfg)  # a new stream: rows come as the episode goes
        self.k = 0
        self._u = 0.0
        self._row = self._ref.sample(0)

    def before_step(self, action, physics):
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (1,) or not np.isfinite(action[0]):
            raise ConfigError(f"action {action!r}: one finite torque in N m")
        # the channels and the ctrlrange: what MuJoCo applies
        self._u = self._io.actuate(self.k, action[0], physics.data.ptr)

    def after_step(self, physics):
        self.k += 1
        self._row = self._ref.sample(self.k)

    # --- what the agent sees -------------------------------------------------------------------
    def get_observation(self, physics):
        row = self._row
        obs = collections.OrderedDict()
        y = self._io.measure(self.k, physics.data.ptr)  # what a law measures at step k
        obs["q"] = y[0:2].copy()
        obs["qdot"] = y[2:4].copy()
        obs["q_d"] = row[0:2].copy()
        obs["qdot_d"] = row[2:4].copy()
        obs["qddot_d"] = row[4:6].copy()
        obs["time"] = np.float64(self.k * self.dt)
        return obs

    def tracking_error(self, physics) -> float:
        """q_tilde_c = q_c - q_d,c at the current step (rad)."""
        return float(physics.data.qpos[self._qadr[0]] - self._row[0])

    def get_reward(self, physics):
        return reward(self.tracking_error(physics), self._u, error_margin=self.error_margin, u_max=self._u_max)

    def get_termination(self, physics):
        """0 (a failure) when q or qdot is non-finite or beyond sim.state_max, as the runner's
        divergence check on the state; None (go on) otherwise."""
        d, bound = physics.data, self.cfg.sim.state_max
        ok = (
            np.isfinite(d.qpos).all()
            and np.isfinite(d.qvel).all()
            and np.abs(d.qpos[self._qadr]).max() <= bound
            and np.abs(d.qvel[self._vadr]).max() <= bound
        )
        return None if ok else 0.0


_LN_01 = math.log(0.1)


def reward(q_tilde_c: float, u: float, *, error_margin: float, u_max: float) -> float:
    """The reward of the module docstring, in closed form (2 us instead of the 90 us of two
    ``dm_control.utils.rewards.tolerance`` calls, equal to them: tests/test_envs.py)::

        tolerance(q_tilde_c, margin=error_margin, sigmoid="gaussian", value_at_margin=0.1)
        * (4 + tolerance(u, margin=u_max, sigmoid="quadratic", value_at_margin=0)) / 5
    """
    tracking = math.exp(_LN_01 * (q_tilde_c / error_margin) ** 2)
    x = u / u_max
    small_control = (4.0 + (1.0 - x * x if abs(x) < 1.0 else 0.0)) / 5.0
    return tracking * small_control


TASKS = {"track": TrackingTask}
ALL_TASKS = tuple((plant, task) for plant in PLANTS for task in TASKS)  # as dm_control.suite's


def make_env(
    cfg: RunConfig,
    *,
    task: str = "track",
    task_kwargs: dict | None = None,
    environment_kwargs: dict | None = None,
    random=None,
) -> control.Environment:
    """A dm_control Environment for ``cfg`` (the model with cfg's true parameters).

    ``task_kwargs`` go to the task (``error_margin``); ``environment_kwargs`` to
    ``control.Environment`` (``time_limit`` in s, default ``cfg.sim.duration``;
    ``flat_observation``; ``legacy_step``). The control step is cfg's and cannot be set here:
    ``n_sub_steps`` / ``control_timestep`` raise ConfigError naming ``sim.control_every``.
    """
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r} for {cfg.plant}: allowed {', '.join(TASKS)}")
    env_kw = dict(environment_kwargs or {})
    for key, instead in _GRID_KWARGS.items():
        if key in env_kw:
            raise ConfigError(
                f"environment_kwargs {key}: the control step is the config's; set {instead} (and sim.timestep) instead"
            )
    env_kw.setdefault("time_limit", cfg.sim.duration)
    _, xml = build_model(cfg, return_xml=True)
    physics = dm_mujoco.Physics.from_xml_string(xml)
    the_task = TASKS[task](cfg, random=random, **(task_kwargs or {}))
    return control.Environment(physics, the_task, n_sub_steps=cfg.sim.control_every, **env_kw)


def _flatten_overrides(config_overrides: dict) -> dict:
    """``sim={"duration": 2}, seed=3`` -> ``{"sim.duration": 2, "seed": 3}``."""
    flat = {}
    for key, value in config_overrides.items():
        if key in _SECTIONS:
            if not isinstance(value, dict):
                raise ConfigError(f"{key}={value!r}: a dict of {key} fields, e.g. {key}={{'name': value}}")
            prefix = "law" if key == "law_params" else key  # a law's own parameters: law.<name>
            flat.update({f"{prefix}.{k}": v for k, v in value.items()})
        elif key in _TOP_KEYS:
            flat[key] = value
        else:
            raise ConfigError(f"unknown keyword {key!r}: allowed {', '.join(_TOP_KEYS + _SECTIONS)}")
    return flat


def load(
    plant: str,
    task: str = "track",
    *,
    preset: str = "default",
    overrides=(),
    task_kwargs: dict | None = None,
    environment_kwargs: dict | None = None,
    random=None,
    **config_overrides,
) -> control.Environment:
    """The environment of ``plant`` ("manipulator", "vibro-cart") and ``task`` ("track"), as
    ``dm_control.suite.load(domain_name, task_name, task_kwargs, environment_kwargs)``.

    The run config is ``get_preset(plant, preset)`` with ``overrides`` (``"key=value"``
    strings, as ``--set``) and then ``config_overrides`` applied: top-level keys
    (``seed=3``, ``q0=(0.1, -0.1)``, ``law`` (any law of the registry), ``mjcf``) or one dict per
    section (``sim={"duration": 2.0}``, ``controller={"K1": 3}``, ``perturb={"q_noise": (1e-3,
    1e-3)}``, ``law_params={"k": 30}`` for the law's own parameters, ``params``, ...).
    ``random`` is the task's (dm_control's int seed or RandomState; default cfg.seed).
    Unknown plants, tasks, presets and keys raise ConfigError naming what is allowed.
    """
    get_plant(plant)
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r} for {plant}: allowed {', '.join(TASKS)}")
    cfg = get_preset(plant, preset)
    if overrides:
        if isinstance(overrides, str):
            overrides = [overrides]
        cfg = apply_overrides(cfg, list(overrides))
    if config_overrides:
        cfg = apply_overrides(cfg, _flatten_overrides(config_overrides))
    return make_env(cfg, task=task, task_kwargs=task_kwargs, environment_kwargs=environment_kwargs, random=random)


class ControllerPolicy:
    """The law of ``cfg.law`` (the paper's by default, or any law of the registry) as a dm_control
    policy: TimeStep -> action (1,).

    It reads q, qdot, the reference and the time from the observation (so not with
    ``flat_observation=True``), and returns the law's torque clipped to the actuator's range
    (MuJoCo would clip it the same way). ``record=True`` keeps every unclipped command in
    ``.outputs`` (the runner's logged tau; memory grows with the episode).
    """

    def __init__(self, cfg: RunConfig, *, record: bool = False):
        self.cfg = cfg
        self.record = record
        m = build_model(cfg)
        lo, hi = m.actuator_ctrlrange[0]
        self.low, self.high = (lo, hi) if m.actuator_ctrllimited[0] else (-np.inf, np.inf)
        self.reset()

    def reset(self):
        from umsnn_mj.plants import get_plant

        self.controller = build_controller(self.cfg)
        self.controller.reset(get_plant(self.cfg.plant).nominal(self.cfg), self.cfg)
        self.outputs = [] if self.record else None

    def __call__(self, timestep) -> np.ndarray:
        if timestep.first():
            self.reset()
        o = timestep.observation
        ref = Reference.of(o["q_d"], o["qdot_d"], o["qddot_d"])
        tau = float(self.controller.step(float(o["time"]), o["q"].copy(), o["qdot"].copy(), ref))
        if self.outputs is not None:
            self.outputs.append(tau)
        return np.clip(np.array([tau]), self.low, self.high)
