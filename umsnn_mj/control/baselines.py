"""Baselines beside the paper's law, with the same step() interface and the same logs.

``pd``: PD on the driven joint only,
    tau = qddot_cd-free PD:  tau = -kp q_tilde_c - kd qdot_tilde_c.
``computed-torque``: collocated partial feedback linearisation (Spong) with the
nominal model (stick/slip-aware with ``baseline.stick_speed`` > 0: while the passive joint
rests and its Coulomb friction can hold it, qddot_n = 0; see
:func:`umsnn_mj.control.equations.ct_torque`). With h = C qdot + G + K q + F_v qdot (nominal), eliminate qddot_n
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

from umsnn_mj.control import equations as eq
from umsnn_mj.errors import ConfigError


@dataclass(frozen=True)
class BaselineConfig:
    """Gains of the baselines (used when RunConfig.law is "pd" or "computed-torque")."""

    kp: float = 100.0  # 1/s^2 (computed torque) or N m/rad (PD)
    kd: float = 20.0  # 1/s (computed torque) or N m s/rad (PD)
    stick_speed: float = (
        0.0  # rad/s or m/s; > 0: computed torque holds the passive joint stuck below it while friction can
    )

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "stick_speed"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"baseline.{name} = {v!r}: must be a finite number >= 0")


def pd_torque(q_tilde, qdot_tilde, gains: BaselineConfig) -> float:
    """PD on the driven joint (:func:`umsnn_mj.control.equations.pd_torque`)."""
    return float(eq.pd_torque(gains.kp, gains.kd, float(q_tilde[0]), float(qdot_tilde[0])))


def computed_torque(q, qd, q_tilde, qdot_tilde, qddot_d, gains: BaselineConfig, nominal) -> float:
    """Collocated partial feedback linearisation on the nominal model ``nominal``
    (:class:`umsnn_mj.plants.NominalModel`), stick/slip-aware with ``stick_speed`` > 0
    (:func:`umsnn_mj.control.equations.ct_torque`)."""
    return float(
        eq.ct_torque(
            nominal.plant.code,
            np.asarray(q, dtype=float),
            np.asarray(qd, dtype=float),
            float(q_tilde[0]),
            float(qdot_tilde[0]),
            float(qddot_d[0]),
            gains.kp,
            gains.kd,
            gains.stick_speed,
            nominal.packed,
            np.zeros(8),
        )
    )
