"""Both plants as dm_control environments, and the adaptive NN law as a policy for them.

    env = make_env(cfg)                 # control.Environment with a TrackingTask
    policy = ControllerPolicy(cfg)      # the paper's law; sees only the observations
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts))

Observations: ``q`` and ``qdot`` in the paper's order [q_c, q_n]. The task applies the
disturbance tau_d(t) through qfrc_applied (as -tau_d) before each step, exactly as
:func:`umsnn_mj.sim.runner.simulate` does, so both paths give the same trajectory.
"""

from __future__ import annotations

import collections

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.rl import control
from dm_control.suite import base

from umsnn_mj.plants import get_plant
from umsnn_mj.sim.config import RunConfig
from umsnn_mj.sim.reference import reference_stream
from umsnn_mj.sim.runner import build_controller, build_model


class TrackingTask(base.Task):
    """Sets the initial state, applies tau_d, observes q and qdot; reward -|q_tilde_c|."""

    def __init__(self, cfg: RunConfig, random=None):
        super().__init__(random=random if random is not None else cfg.seed)
        self.cfg = cfg
        self.plant = get_plant(cfg.plant)
        self._true = cfg.true_params()
        self._qadr = self._vadr = None

    def initialize_episode(self, physics):
        m = physics.model.ptr
        self._qadr, self._vadr = self.plant.addresses(m)
        physics.data.qpos[self._qadr] = self.cfg.q0
        physics.data.qvel[self._vadr] = self.cfg.qd0

    def _time(self, physics) -> float:
        dt_c = self.cfg.sim.control_period
        return round(physics.data.time / dt_c) * dt_c

    def before_step(self, action, physics):
        physics.set_control(action)
        if self.cfg.sim.disturbance:
            tau_d = self.plant.module.disturbance(self._time(physics), self._true)
            physics.data.qfrc_applied[self._vadr] = -tau_d

    def get_observation(self, physics):
        obs = collections.OrderedDict()
        obs["q"] = physics.data.qpos[self._qadr].copy()
        obs["qdot"] = physics.data.qvel[self._vadr].copy()
        return obs

    def get_reward(self, physics):
        return 0.0


def make_env(cfg: RunConfig) -> control.Environment:
    """A dm_control Environment for ``cfg`` (the model with cfg's true parameters)."""
    _, xml = build_model(cfg, return_xml=True)
    physics = dm_mujoco.Physics.from_xml_string(xml)
    task = TrackingTask(cfg)
    return control.Environment(physics, task, time_limit=cfg.sim.duration,
                               n_sub_steps=cfg.sim.control_every)


class ControllerPolicy:
    """The adaptive NN controller as a dm_control policy: TimeStep -> action (shape (1,))."""

    def __init__(self, cfg: RunConfig, *, record: bool = False):
        self.cfg = cfg
        self.record = record  # keep every torque in .outputs (memory grows with the episode)
        self.reset()

    def reset(self):
        self.controller = build_controller(self.cfg)
        self.ref = reference_stream(self.cfg)  # generated as the episode goes, like the runner's
        self.k = 0
        self.outputs = [] if self.record else None

    def __call__(self, timestep) -> np.ndarray:
        if timestep.first():
            self.reset()
        k = self.k
        row = self.ref.sample(k)
        q, qd = timestep.observation["q"], timestep.observation["qdot"]
        out = self.controller.step(k * self.cfg.sim.control_period, q, qd, row[0:2], row[2:4],
                                   row[4:6])
        if self.outputs is not None:
            self.outputs.append(out.tau)
        self.k += 1
        return np.array([out.tau])
