"""Baselines beside the paper's law, with the same step() interface and the same logs.

``pd``: PD on the driven joint only,
    tau = qddot_cd-free PD:  tau = -kp q_tilde_c - kd qdot_tilde_c.
``computed-torque``: collocated partial feedback linearisation (Spong) with the
nominal model. With h = C qdot + G + K q + F_v qdot (nominal), eliminate qddot_n
from the passive row, D_nc qddot_c + D_nn qddot_n + h_n = 0, and impose
qddot_c = v = qddot_cd - kd qdot_tilde_c - kp q_tilde_c:
    tau = (D_cc - D_cn D_nc / D_nn) v + h_c - D_cn h_n / D_nn.
Neither steers q_n; neither adapts (alpha_hat, W_hat, eta, kappa are logged as zeros).
Ablations of the paper's law are ControllerConfig switches (use_nn, use_tau_n, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from umsnn_mj.control.adaptive import ControllerState, ControlOutput
from umsnn_mj.errors import ConfigError

LAWS = ("adaptive-nn", "pd", "computed-torque")


@dataclass(frozen=True)
class BaselineConfig:
    """Gains of the baselines (used when RunConfig.law is "pd" or "computed-torque")."""

    kp: float = 100.0  # 1/s^2 (computed torque) or N m/rad (PD)
    kd: float = 20.0  # 1/s (computed torque) or N m s/rad (PD)

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"baseline.{name} = {v!r}: must be a finite number >= 0")


class _Baseline:
    def __init__(self, cfg: BaselineConfig, *, Lambda, n_alpha: int):
        self.cfg = cfg
        self.Lambda = np.asarray(Lambda, dtype=float)
        self.n_alpha = n_alpha
        z = np.zeros(n_alpha)
        self.state = ControllerState(alpha_hat=z, W_hat=np.zeros(1), eta=0.0, kappa=0.0,
                                     alpha_anchor=z)

    def torque(self, q, qd, q_tilde, qdot_tilde, qddot_d) -> float:
        raise NotImplementedError

    def step(self, t, q, qd, q_d, qdot_d, qddot_d) -> ControlOutput:
        q_tilde = q - q_d
        qdot_tilde = qd - qdot_d
        rho = qdot_d - self.Lambda * q_tilde
        rho_dot = qddot_d - self.Lambda * qdot_tilde
        tau = self.torque(q, qd, q_tilde, qdot_tilde, qddot_d)
        return ControlOutput(tau=tau, tau_c=tau, tau_n=0.0, xi=0.0, q_tilde=q_tilde,
                             qdot_tilde=qdot_tilde, delta=qd - rho, rho=rho, rho_dot=rho_dot,
                             chi_hat=0.0)


class PDController(_Baseline):
    def torque(self, q, qd, q_tilde, qdot_tilde, qddot_d) -> float:
        return float(-self.cfg.kp * q_tilde[0] - self.cfg.kd * qdot_tilde[0])


class ComputedTorqueController(_Baseline):
    def __init__(self, cfg: BaselineConfig, *, Lambda, n_alpha: int, module, nominal):
        super().__init__(cfg, Lambda=Lambda, n_alpha=n_alpha)
        self.module = module
        self.nominal = nominal

    def torque(self, q, qd, q_tilde, qdot_tilde, qddot_d) -> float:
        m, p = self.module, self.nominal
        D = m.mass_matrix(q, p)
        h = m.bias(q, qd, p)
        if hasattr(m, "stiffness"):
            h = h + m.stiffness(q, p)
        h = h + m.friction(qd, p)
        v = qddot_d[0] - self.cfg.kd * qdot_tilde[0] - self.cfg.kp * q_tilde[0]
        return float((D[0, 0] - D[0, 1] * D[1, 0] / D[1, 1]) * v + h[0] - D[0, 1] * h[1] / D[1, 1])
