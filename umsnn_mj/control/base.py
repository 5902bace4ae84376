"""The one interface every control law implements, the paper's and a user's alike.

A law is a subclass of :class:`Controller` with one required method, :meth:`Controller.step`::

    import numpy as np
    import umsnn_mj

    class MyPD(umsnn_mj.Controller):
        '''PD on the driven joint.'''

        @dataclasses.dataclass(frozen=True)
        class Params:                       # the law's own parameters: --set law.kp=50
            kp: float = 100.0  # N m/rad
            kd: float = 20.0   # N m s/rad

        def step(self, t, q, qdot, ref):
            p = self.params
            return -p.kp * (q[0] - ref.q_d[0]) - p.kd * (qdot[0] - ref.qdot_d[0])

    umsnn_mj.simulate("manipulator", law=MyPD)        # or law="my_pd.py:MyPD" on the CLI

The runner calls :meth:`Controller.reset` once before the first step and :meth:`Controller.step`
once per control period with what the law measures: the time ``t`` (s), ``q`` and ``qdot``
in the paper's order [q_c, q_n] (driven joint first; after the run's measurement perturbations,
if any) and the reference ``ref`` (:class:`Reference`). It returns the motor torque (N m). A
law never sees the plant's true parameters: ``reset`` hands it the plant's *nominal* model
(:class:`umsnn_mj.plants.NominalModel`: the designer's D, h, Y_c, parameters) and the run's
config (``config.sim.control_period`` is the step's dt).

:meth:`Controller.diagnostics` (optional) names values the law computed in its last step that
belong in the log: keys are ``"/topic/field"`` of the log's schema
(:data:`umsnn_mj.log.schema.TOPICS`: e.g. ``"/control/tau_c"``, ``"/adaptation/eta"``,
``"/nn/chi_hat"``, ``"/errors/delta"``), values floats or arrays of the field's size. Fields a
law does not fill are logged as the runner's defaults: ``/errors`` q_tilde = q - q_d and
qdot_tilde = qdot - qdot_d, delta NaN; ``/control`` tau_c = tau, tau_n = xi = 0;
``/adaptation`` zeros; ``/nn`` NaN (no estimate). Two more keys are not logged but read:
``"rho"`` and ``"rho_dot"`` (2,), the law's reference velocity and acceleration (eq 19); with
them the runner evaluates the true passive-row term chi (eq 21) along them into ``/nn/chi``
(a diagnosis: the law never sees it). Declare the keys in :attr:`Controller.diagnostics_keys`
so a misspelt key fails before the run.

:func:`check_controller` tells a user whether their law is consistent: the interface, finite
torques on seeded random states, the same torques after a reset (a law's state lives in the
law), and, for a law with a compiled step, compiled against readable, step by step.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from umsnn_mj.errors import ConfigError


class Reference:
    """The reference at one control step: ``q_d``, ``qdot_d``, ``qddot_d`` (2,) each, views
    into one row that the runner refills every step (copy what you keep)."""

    __slots__ = ("row", "q_d", "qdot_d", "qddot_d")

    def __init__(self, row: np.ndarray | None = None):
        self.row = np.zeros(6) if row is None else row
        self.q_d, self.qdot_d, self.qddot_d = self.row[0:2], self.row[2:4], self.row[4:6]

    @classmethod
    def of(cls, q_d, qdot_d, qddot_d) -> Reference:
        return cls(np.concatenate((q_d, qdot_d, qddot_d)).astype(float))


class Controller:
    """Base class of a control law for a two-DOF plant with one actuator (see the module
    docstring). Subclasses set :attr:`Params` (a frozen dataclass: the law's parameters, each
    field a ``--set law.<field>`` key) and implement :meth:`step`."""

    #: the law's parameters: a frozen dataclass whose fields have defaults (None: no parameters)
    Params: ClassVar[type | None] = None
    #: the ``"/topic/field"`` keys :meth:`diagnostics` returns (checked against the log schema)
    diagnostics_keys: ClassVar[tuple[str, ...]] = ()
    #: the law's name in logs, tables and videos (default: the class name)
    name: ClassVar[str] = ""

    def __init__(self, params=None, **kw):
        if params is not None and kw:
            raise ConfigError(f"{type(self).__name__}: give params or keywords, not both")
        if self.Params is None:
            if params is not None or kw:
                raise ConfigError(f"law {self.label()} has no parameters")
            self.params = None
        else:
            self.params = params if params is not None else build_params(type(self), kw)
        self.plant = None  # the NominalModel, set by reset
        self.config = None  # the RunConfig, set by reset

    @classmethod
    def label(cls) -> str:
        return cls.name or cls.__name__

    def reset(self, plant, config) -> None:
        """Called once before the first step of a run: ``plant`` is the nominal model
        (:class:`umsnn_mj.plants.NominalModel`), ``config`` the run's RunConfig. Start the
        law's own state here. The default keeps both as ``self.plant``, ``self.config``."""
        self.plant, self.config = plant, config

    def step(self, t: float, q: np.ndarray, qdot: np.ndarray, ref: Reference) -> float:
        """The torque (N m) at time t for the measured q, qdot (2,) and the reference."""
        raise NotImplementedError(f"{type(self).__name__}.step(t, q, qdot, ref) -> tau")

    def diagnostics(self) -> dict:
        """Values of the last step to log, keyed ``"/topic/field"`` (see the module docstring)."""
        return {}

    # --- the compiled fast path (optional; the built-in laws have one) -----------------------
    def compiled(self):
        """A :class:`umsnn_mj.control.fast.CompiledLaw` that the compiled loop runs instead of
        :meth:`step` (bit for bit the same steps), or None: the loop then calls :meth:`step`."""
        return None


def build_params(cls: type, values: dict, *, prefix: str = "law"):
    """``cls.Params(**values)`` with each value coerced to its field's type; an unknown key or a
    bad value raises ConfigError naming the key and what is allowed."""
    from umsnn_mj.sim.config import _coerce, _hints

    P = cls.Params
    if P is None:
        if values:
            raise ConfigError(f"{prefix}.{next(iter(values))}: law {cls.label()} has no parameters")
        return None
    names = [f.name for f in dataclasses.fields(P)]
    hints = _hints(P)
    kw = {}
    for k, v in values.items():
        if k not in names:
            raise ConfigError(
                f"{prefix}.{k}: unknown parameter of law {cls.label()}; allowed {', '.join(names) or '(none)'}"
            )
        kw[k] = _coerce(v, hints[k], f"{prefix}.{k}")
    try:
        return P(**kw)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"law {cls.label()} parameters {kw}: {exc}") from None


def check_diagnostics_keys(cls: type) -> None:
    """Every declared diagnostics key is a ``"/topic/field"`` of the log schema."""
    from umsnn_mj.log.schema import TOPICS

    allowed = [
        f"{tp}/{f}"
        for tp, fields in TOPICS.items()
        for f in fields
        if tp not in ("/state", "/reference", "/disturbance")
        and (tp, f) not in (("/control", "tau"), ("/control", "tau_applied"), ("/nn", "chi"))
    ]
    allowed += ["rho", "rho_dot"]
    for key in cls.diagnostics_keys:
        if key not in allowed:
            raise ConfigError(
                f"law {cls.label()}: diagnostics key {key!r} is not a log field; allowed {', '.join(allowed)}"
            )


def check_controller(
    law,
    plant: str = "manipulator",
    *,
    preset: str = "default",
    n_states: int = 50,
    seed: int = 0,
    params: dict | None = None,
) -> dict:
    """Check a law against the interface, on ``n_states`` seeded random states of ``plant``.

    ``law`` is a Controller subclass or anything :func:`umsnn_mj.control.registry.resolve_law`
    takes. Checks: it is a Controller subclass; ``step`` returns a finite float on every state;
    :meth:`Controller.diagnostics` returns only its declared keys with values of the field's
    size; after :meth:`Controller.reset` the same sequence of states gives the same torques (the
    law's state lives in the law); and, for a law with a compiled step, the compiled loop gives
    the same trajectory as the readable one over 200 control steps. Raises ConfigError naming the
    first failure; returns a summary dict."""
    from umsnn_mj.control.registry import resolve_law
    from umsnn_mj.log.schema import TOPICS
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.presets import get_preset

    spec = resolve_law(law)
    cls = spec.cls
    pl = get_plant(plant)
    cfg = dataclasses.replace(get_preset(plant, preset), law=spec.spec, law_params=dict(params or {}))
    ctrl = spec.make(cfg)
    nominal = pl.nominal(cfg)
    rng = np.random.default_rng(seed)
    states = rng.uniform(-1.0, 1.0, (n_states, 10))
    dt = cfg.sim.control_period

    def roll():
        ctrl.reset(nominal, cfg)
        taus = []
        for k, s in enumerate(states):
            tau = ctrl.step(k * dt, s[0:2].copy(), s[2:4].copy(), Reference(s[4:10].copy()))
            if not isinstance(tau, (float, int, np.floating, np.integer)) or not np.isfinite(tau):
                raise ConfigError(f"law {cls.label()}: step returned {tau!r} at state {k}; a finite float is required")
            diag = ctrl.diagnostics()
            for key, v in diag.items():
                if key not in cls.diagnostics_keys:
                    raise ConfigError(f"law {cls.label()}: diagnostics key {key!r} not declared in diagnostics_keys")
                if not key.startswith("/"):
                    size = 2  # rho, rho_dot
                else:
                    tp, f = key.rsplit("/", 1)
                    size = TOPICS[tp][f]
                    size = len(nominal.alpha) if size == "alpha" else size
                if np.size(v) != size:
                    raise ConfigError(
                        f"law {cls.label()}: diagnostics {key} has {np.size(v)} values, the log field {size}"
                    )
            taus.append(float(tau))
        return np.array(taus)

    a = roll()
    b = roll()
    if not np.array_equal(a, b):
        k = int(np.nonzero(a != b)[0][0])
        raise ConfigError(
            f"law {cls.label()}: after reset() the same states give other torques "
            f"(first at state {k}): keep the law's state in the law and start it in reset"
        )
    out = {"law": cls.label(), "plant": plant, "states": n_states, "compiled": False}
    if ctrl.compiled() is not None:
        from umsnn_mj.sim.runner import simulate as run

        short = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, duration=200 * dt))
        fast = run(short, keep=True, fast=True)
        slow = run(short, keep=True, fast=False)
        for tp in ("/state", "/control"):
            for f, v in fast.topics[tp].items():
                if not np.array_equal(v, slow.topics[tp][f], equal_nan=True):
                    raise ConfigError(
                        f"law {cls.label()}: its compiled step and its readable step disagree on {tp} {f}"
                    )
        out["compiled"] = True
    return out


def check_law_cli(law: str, *, plant: str, overrides=()) -> int:
    """``umsnn-mj check-law LAW``: :func:`check_controller`, one line per check passed."""
    from umsnn_mj.sim.config import _split

    params = {}
    for item in overrides:
        k, v = _split(item)
        if not k.startswith("law."):
            raise ConfigError(f"--set {k}: check-law takes the law's parameters only (law.<name>)")
        params[k[4:]] = v
    out = check_controller(law, plant, params=params)
    print(
        f"{out['law']} on {plant}: interface ok; finite torques on {out['states']} random states; "
        f"same torques after reset"
        + ("; compiled step == readable step" if out["compiled"] else "; no compiled step (the loop calls its step)")
    )
    return 0
