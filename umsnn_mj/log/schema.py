"""What a run log holds: one MCAP topic per stream, fixed fields, every control step.

Field sizes: 1 is a scalar double; k > 1 a fixed-length vector; ``"alpha"`` a
vector whose length is the plant's number of adapted parameters (5 for the
manipulator, 4 for the cart), fixed within one file. Every message also
carries ``t`` (simulated time, s); its MCAP ``log_time`` is t in integer ns.

``/state`` is the plant's true state; ``/errors`` what the law computed from its
measurements (the same unless measurement noise or delay is on, see
:mod:`umsnn_mj.sim.perturb`). ``/control`` ``tau`` is the law's command,
``tau_applied`` what the actuator applied (after delay, lag, saturation, noise and
the MJCF's ctrlrange). ``/disturbance`` ``matched``/``mismatched`` are the paper's
tau_d, ``push`` the external torque pulses on [q_c, q_n].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

TOPICS: dict[str, dict[str, int | str]] = {
    "/state": {"q": 2, "qdot": 2},
    "/reference": {"q_d": 2, "qdot_d": 2, "qddot_d": 2},
    "/errors": {"q_tilde": 2, "qdot_tilde": 2, "delta": 2},
    "/control": {"tau": 1, "tau_c": 1, "tau_n": 1, "xi": 1, "tau_applied": 1},
    "/adaptation": {"alpha_hat": "alpha", "w_hat_norm": 1, "eta": 1, "kappa": 1},
    "/nn": {"chi": 1, "chi_hat": 1},
    "/disturbance": {"matched": 1, "mismatched": 1, "push": 2},
}


@dataclass
class RunLog:
    """A log read back: numpy arrays per topic and field, plus the run's metadata.

    ``topics["/state"]["q"]`` has shape (N, 2); scalars have shape (N,);
    ``topics[topic]["t"]`` has shape (N,). ``config`` is the resolved config dict
    the run wrote, ``status`` how it ended (e.g. ``{"diverged": False, ...}``),
    ``attachments`` name -> bytes (the MJCF used), ``complete`` False when the
    file was cut short (a killed run) and read up to its last whole record.
    """

    path: str
    topics: dict[str, dict[str, np.ndarray]]
    config: dict = field(default_factory=dict)
    status: dict = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    complete: bool = True

    @property
    def plant(self) -> str:
        return str(self.config.get("plant", ""))

    def __getitem__(self, topic: str) -> dict[str, np.ndarray]:
        return self.topics[topic]
