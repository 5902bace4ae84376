"""The two plants, behind one small interface.

A :class:`Plant` bundles what the rest of the package needs of a plant: its
parameter dataclass, the analytic model (pure functions), the MJCF loader, the map
from MuJoCo's qpos/qvel to the paper's q = [q_c, q_n], and what differs between plants
(labels, units, the reference's config class, whether the passive joint is revolute,
whether the task has a motion cycle). A plant's name is resolved once, by
:func:`get_plant`, at the edge (CLI, config, Python API); below it, code asks the
object, never compares the name. :class:`NominalModel` is what a control law may know
of a plant: the designer's parameters and the analytic model evaluated on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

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
    code: int  # the compiled loop's plant code (umsnn_mj.control.fast)
    reference: str  # "module:Class" of the reference's config dataclass (resolved lazily)
    passive_revolute: bool  # the passive joint is a hinge (its angle error may be wrapped)
    cyclic: bool  # the task repeats a motion cycle (metrics per cycle, cart travel)
    n_alpha: int  # entries of the paper's parameter vector alpha
    headline_figure: str  # the paper's figure that shows the task best (umsnn-mj plot's file stem)

    @property
    def reference_cls(self) -> type:
        import importlib

        mod, _, cls = self.reference.partition(":")
        return getattr(importlib.import_module(mod), cls)

    def nominal(self, cfg) -> NominalModel:
        """What a law may know of this plant in run ``cfg``: its nominal parameters."""
        return NominalModel(self, cfg.params)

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

    def actuator_id(self, model) -> int:
        """The id of the plant's one actuator in ``model``; ModelError when it has none."""
        import mujoco

        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, self.actuator)
        if aid < 0:
            from umsnn_mj.errors import ModelError

            raise ModelError(
                f"model has no actuator named {self.actuator!r} (plant {self.name}): "
                f'add <motor name="{self.actuator}" joint="{self.joints[0]}"/> to <actuator>'
            )
        return aid


class NominalModel:
    """The designer's model of a plant, as a law sees it: ``params`` (the nominal parameter
    dataclass, never the simulated plant's), ``alpha`` (the paper's parameter vector of them),
    and the analytic model on them, in the paper's order [q_c, q_n]:

    * ``mass_matrix(q)`` D(q) (2, 2);
    * ``bias(q, qdot)`` h = C(q, qdot) qdot + G(q) + K q + F(qdot) (2,), friction included;
    * ``terms(q, qdot)`` both at once, (D, h);
    * ``regressor_c(q, qdot, rho, rho_dot, g)`` the collocated regressor Y_c (eq 22).

    D and h are the plant module's compiled ``terms`` (the same numbers the built-in
    computed-torque law's compiled step uses), checked against its matrices in the tests.

    ``name``, ``labels``, ``units``: the plant's name and its joints' names and units."""

    def __init__(self, plant: Plant, params):
        self.plant = plant
        self.name, self.labels, self.units = plant.name, plant.labels, plant.units
        self.params = params
        self.alpha = np.asarray(params.alpha(), dtype=float)
        self._m = plant.module
        self._pk = self.packed = plant.module.pack_params(params)
        self._zero = np.zeros(2)

    def terms(self, q, qdot) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty(6)
        self._m.terms(np.asarray(q, dtype=float), np.asarray(qdot, dtype=float), self._pk, out)
        return out[0:4].reshape(2, 2), out[4:6]

    def mass_matrix(self, q) -> np.ndarray:
        return self.terms(q, self._zero)[0]

    def bias(self, q, qdot) -> np.ndarray:
        return self.terms(q, qdot)[1]

    def regressor_c(self, q, qdot, rho, rho_dot, g: float = 0.0) -> np.ndarray:
        return self._m.regressor_c(q, qdot, rho, rho_dot, g)


PLANTS: dict[str, Plant] = {
    "manipulator": Plant(
        name="manipulator",
        module=manipulator,
        params_cls=manipulator.ManipulatorParams,
        joints=manipulator.JOINTS,
        actuator=manipulator.ACTUATOR,
        labels=("q1", "q2"),
        units=("rad", "rad"),
        code=0,
        reference="umsnn_mj.sim.reference:ManipulatorReferenceConfig",
        passive_revolute=True,
        cyclic=False,
        n_alpha=5,
        headline_figure="fig03_tracking",
    ),
    "vibro-cart": Plant(
        name="vibro-cart",
        module=vibro_cart,
        params_cls=vibro_cart.VibroCartParams,
        joints=vibro_cart.JOINTS,
        actuator=vibro_cart.ACTUATOR,
        labels=("theta", "x"),
        units=("rad", "m"),
        code=1,
        reference="umsnn_mj.sim.reference:CartReferenceConfig",
        passive_revolute=False,
        cyclic=True,
        n_alpha=4,
        headline_figure="fig11_cart_position",
    ),
}


def get_plant(name) -> Plant:
    """The Plant of a name (or the Plant itself); ConfigError naming the allowed ones."""
    if isinstance(name, Plant):
        return name
    try:
        return PLANTS[name]
    except KeyError:
        raise ConfigError(f"unknown plant {name!r}: allowed {', '.join(PLANTS)}") from None
