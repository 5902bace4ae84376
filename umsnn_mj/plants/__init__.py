"""The two plants, behind one small interface.

A :class:`Plant` bundles what the rest of the package needs of a plant: its
parameter dataclass, the analytic model (pure functions), the MJCF loader and
the map from MuJoCo's qpos/qvel to the paper's q = [q_c, q_n].
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Callable

import numpy as np

from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import manipulator, vibro_cart


@dataclass(frozen=True)
class Plant:
    name: str  # CLI name
    module: ModuleType  # analytic model: mass_matrix, bias, friction, disturbance, regressor_c, chi
    params_cls: type
    joints: tuple[str, str]  # MJCF joint names of q_c, q_n
    actuator: str
    labels: tuple[str, str]  # human names of q_c, q_n
    units: tuple[str, str]

    def load_model(self, params=None, **kw):
        return self.module.load_model(params, **kw)

    def addresses(self, model) -> tuple[np.ndarray, np.ndarray]:
        """qpos and qvel indices of [q_c, q_n] in ``model``."""
        import mujoco

        qadr, vadr = [], []
        for name in self.joints:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                from umsnn_mj.errors import ModelError

                raise ModelError(f"model has no joint named {name!r} (plant {self.name})")
            qadr.append(model.jnt_qposadr[jid])
            vadr.append(model.jnt_dofadr[jid])
        return np.array(qadr), np.array(vadr)


PLANTS: dict[str, Plant] = {
    "manipulator": Plant(
        name="manipulator",
        module=manipulator,
        params_cls=manipulator.ManipulatorParams,
        joints=manipulator.JOINTS,
        actuator=manipulator.ACTUATOR,
        labels=("q1", "q2"),
        units=("rad", "rad"),
    ),
    "vibro-cart": Plant(
        name="vibro-cart",
        module=vibro_cart,
        params_cls=vibro_cart.VibroCartParams,
        joints=vibro_cart.JOINTS,
        actuator=vibro_cart.ACTUATOR,
        labels=("theta", "x"),
        units=("rad", "m"),
    ),
}


def get_plant(name: str) -> Plant:
    try:
        return PLANTS[name]
    except KeyError:
        raise ConfigError(f"unknown plant {name!r}: allowed {', '.join(PLANTS)}") from None
