"""The built-in laws as :class:`~umsnn_mj.control.base.Controller` subclasses.

``adaptive-nn`` (:class:`AdaptiveNN`) is the paper's law: its equations are in
:mod:`umsnn_mj.control.adaptive` (read that first), its parameters ``controller.*``
(:class:`~umsnn_mj.control.adaptive.ControllerConfig`). ``pd`` and ``computed-torque`` are
the baselines of :mod:`umsnn_mj.control.baselines`, parameters ``baseline.*``. Each also has a
compiled step (:mod:`umsnn_mj.control.fast`) that the runner takes when it can; both give the
same trajectory bit for bit (``check_controller`` and tests/test_fast.py check it).
"""

from __future__ import annotations

import numpy as np

from umsnn_mj.control.adaptive import AdaptiveNNController, ControllerConfig
from umsnn_mj.control.base import Controller
from umsnn_mj.control.baselines import BaselineConfig, computed_torque, pd_torque
from umsnn_mj.control.equations import w_norm

_ERRORS = ("/errors/q_tilde", "/errors/qdot_tilde", "/errors/delta")


class AdaptiveNN(Controller):
    """The paper's adaptive NN law, Theorem 1 or 2 (``controller.theorem``)."""

    name = "adaptive-nn"
    Params = ControllerConfig
    config_section = "controller"
    diagnostics_keys = _ERRORS + (
        "/control/tau_c",
        "/control/tau_n",
        "/control/xi",
        "/adaptation/alpha_hat",
        "/adaptation/w_hat_norm",
        "/adaptation/eta",
        "/adaptation/kappa",
        "/nn/chi_hat",
        "rho",
        "rho_dot",
    )

    def reset(self, plant, config) -> None:
        super().reset(plant, config)
        self.law = AdaptiveNNController(
            self.params,
            regressor=plant.regressor_c,
            n_alpha=len(plant.alpha),
            dt=config.sim.control_period,
            alpha_nominal=plant.alpha,
        )
        self._out = None

    def step(self, t, q, qdot, ref) -> float:
        self._out = out = self.law.step(t, q, qdot, ref.q_d, ref.qdot_d, ref.qddot_d)
        return out.tau

    def diagnostics(self) -> dict:
        out, st = self._out, self.law.state
        return {
            "/errors/q_tilde": out.q_tilde,
            "/errors/qdot_tilde": out.qdot_tilde,
            "/errors/delta": out.delta,
            "/control/tau_c": out.tau_c,
            "/control/tau_n": out.tau_n,
            "/control/xi": out.xi,
            "/adaptation/alpha_hat": st.alpha_hat,
            "/adaptation/w_hat_norm": w_norm(st.W_hat),
            "/adaptation/eta": st.eta,
            "/adaptation/kappa": st.kappa,
            "/nn/chi_hat": out.chi_hat,
            "rho": out.rho,
            "rho_dot": out.rho_dot,
        }

    def compiled(self):
        from umsnn_mj.control import fast

        if type(self).step is not AdaptiveNN.step:  # a subclass with a step of its own
            return None
        law = self.law
        return fast.CompiledLaw(
            code=fast.LAW_CODE["adaptive-nn"],
            gains=fast.pack_gains(self.params),
            state=fast.pack_state(law),
            centres=law.centres,
            zmap=np.vstack((law.z_offset, law.z_scale)),
            bgains=np.zeros(3),
        )


class _Baseline(Controller):
    """A baseline: a fixed law on the driven joint; logs its filtered errors with the paper's
    Lambda (``controller.Lambda``) so that /errors and /nn chi mean the same for every law."""

    Params = BaselineConfig
    config_section = "baseline"
    diagnostics_keys = _ERRORS + ("rho", "rho_dot")

    def reset(self, plant, config) -> None:
        super().reset(plant, config)
        self.Lambda = np.asarray(config.controller.Lambda, dtype=float)
        self._d = None

    def torque(self, q, qdot, q_tilde, qdot_tilde, qddot_d) -> float:
        raise NotImplementedError

    def step(self, t, q, qdot, ref) -> float:
        q_tilde = q - ref.q_d
        qdot_tilde = qdot - ref.qdot_d
        rho = ref.qdot_d - self.Lambda * q_tilde
        rho_dot = ref.qddot_d - self.Lambda * qdot_tilde
        self._d = {
            "/errors/q_tilde": q_tilde,
            "/errors/qdot_tilde": qdot_tilde,
            "/errors/delta": qdot - rho,
            "rho": rho,
            "rho_dot": rho_dot,
        }
        return self.torque(q, qdot, q_tilde, qdot_tilde, ref.qddot_d)

    def diagnostics(self) -> dict:
        return self._d

    def compiled(self):
        from umsnn_mj.control import fast

        if type(self) not in (PD, ComputedTorque):  # a subclass may change the torque
            return None
        g = fast.pack_gains(self.config.controller)
        return fast.CompiledLaw(
            code=fast.LAW_CODE[self.name],
            gains=g,
            state=np.zeros(2 + 2 * len(self.plant.alpha) + self.config.controller.n_nodes),
            centres=np.zeros((self.config.controller.n_nodes, 10)),
            zmap=np.vstack((np.zeros(10), np.ones(10))),
            bgains=np.array(
                [fast.LAW_CODE[self.name], self.params.kp, self.params.kd, self.params.stick_speed], dtype=float
            ),
        )


class PD(_Baseline):
    """PD on the driven joint: tau = -kp q_tilde_c - kd qdot_tilde_c."""

    name = "pd"

    def torque(self, q, qdot, q_tilde, qdot_tilde, qddot_d) -> float:
        return pd_torque(q_tilde, qdot_tilde, self.params)


class ComputedTorque(_Baseline):
    """Collocated partial feedback linearisation with the nominal model (Spong)."""

    name = "computed-torque"

    def torque(self, q, qdot, q_tilde, qdot_tilde, qddot_d) -> float:
        return computed_torque(q, qdot, q_tilde, qdot_tilde, qddot_d, self.params, self.plant)
