"""Baselines beside the paper's law, with the same step() interface and the same logs.

``pd``: PD on the driven joint only,
    tau = qddot_cd-free PD:  tau = -kp q_tilde_c - kd qdot_tilde_c.
``computed-torque``: collocated partial feedback linearisation (Spong) with the
nominal model. With h = C qdot + G + K q + F_v qdot (nominal), eliminate qddot_n
from the passive row, D_nc qddot_c + D_nn qddot_n + h_n = 0, and impose
qddot_c = v = qddot_cd - kd qdot_tilde_c - kp q_tilde_c:
    tau = (D_cc - D_cn D_nc / D_nn) v + h_c - D_cn h_n / D_nn.
Neither steers q_n; neither adapts (alpha_hat, W_hat, eta, kappa are logged as zeros).
Their Controller classes are :class:`umsnn_mj.control.laws.PD` and ``ComputedTorque``.
Ablations of the paper's law are ControllerConfig switches (use_nn, use_tau_n, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from umsnn_mj.errors import ConfigError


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


def pd_torque(q_tilde, qdot_tilde, gains: BaselineConfig) -> float:
    """PD on the driven joint."""
    return float(-gains.kp * q_tilde[0] - gains.kd * qdot_tilde[0])


def computed_torque(q, qd, q_tilde, qdot_tilde, qddot_d, gains: BaselineConfig, nominal) -> float:
    """Collocated partial feedback linearisation on the nominal model ``nominal``
    (:class:`umsnn_mj.plants.NominalModel`): the passive row eliminated, qddot_c = v."""
    D, h = nominal.terms(q, qd)
    v = qddot_d[0] - gains.kd * qdot_tilde[0] - gains.kp * q_tilde[0]
    return float((D[0, 0] - D[0, 1] * D[1, 0] / D[1, 1]) * v + h[0] - D[0, 1] * h[1] / D[1, 1])
