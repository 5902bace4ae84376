"""Run configuration: frozen dataclasses, ``--set key=value`` overrides, JSON round trip.

A run is fixed by its RunConfig (and the seed inside it): same config, same bytes
of results.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from umsnn_mj.control.adaptive import ControllerConfig
from umsnn_mj.control.baselines import BaselineConfig
from umsnn_mj.errors import ConfigError
from umsnn_mj.models import INTEGRATORS
from umsnn_mj.plants import get_plant
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.sim.reference import ManipulatorReferenceConfig


@dataclass(frozen=True)
class SimConfig:
    """Simulation and safety settings."""

    duration: float = 60.0  # s
    timestep: float = 1e-3  # s, MuJoCo physics step
    integrator: typing.Literal["euler", "rk4", "implicit", "implicitfast"] = "rk4"  # MuJoCo's integrator
    control_every: int = 1  # physics steps per control step (control period = timestep * this)
    disturbance: bool = True  # apply tau_d(t) through qfrc_applied
    motor_limit: bool = True  # the MJCF motor's ctrlrange limits the torque; false: unlimited, as the paper's
    tau_max: float = 1e4  # N m, |tau| beyond this stops the run as diverged
    state_max: float = 1e3  # |q| or |qdot| beyond this stops the run as diverged
    settle_time: float = 4.0  # s, metrics after this window (the paper: "after about 4 s")
    band: float = 0.05  # rad (or m), settling band for the settling-time metric
    tau_alarm: float = 60.0  # N m, metric t_tau_alarm = first time |tau| exceeds this (run goes on)

    def __post_init__(self) -> None:
        for name in ("duration", "timestep", "tau_max", "state_max", "band", "tau_alarm"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"sim.{name} = {v!r}: must be a finite number > 0")
        if not (np.isfinite(self.settle_time) and self.settle_time >= 0):
            raise ConfigError(f"sim.settle_time = {self.settle_time!r}: must be >= 0")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"sim.integrator = {self.integrator!r}: allowed {', '.join(INTEGRATORS)}")
        if not (isinstance(self.control_every, int) and self.control_every >= 1):
            raise ConfigError(f"sim.control_every = {self.control_every!r}: an integer >= 1")

    @property
    def control_period(self) -> float:
        return self.timestep * self.control_every


@dataclass(frozen=True)
class PerturbConfig:
    """Perturbation channels between the plant and the law (robustness studies), all off.

    Measurements: the law sees q + N(0, q_noise) and qdot + N(0, qd_noise), meas_delay
    control steps late. Torque: the law's command, tau_delay steps late, through a
    first-order lag (tau_lag), clipped to +-tau_limit, plus N(0, tau_noise), is applied.
    Pushes: Gaussian torque pulses on the joints at seeded random times. Equations in
    :mod:`umsnn_mj.sim.perturb`; noise and pushes draw from streams seeded by ``seed``.
    """

    q_noise: tuple[float, float] = (0.0, 0.0)  # rad (cart: rad, m), sigma of the noise on measured q
    qd_noise: tuple[float, float] = (0.0, 0.0)  # rad/s (cart: rad/s, m/s), sigma on measured qdot
    meas_delay: int = 0  # control steps by which the law sees the measurements late
    tau_delay: int = 0  # control steps by which the torque reaches the actuator late
    tau_lag: float = 0.0  # s, first-order actuator lag time constant (0: none)
    tau_limit: float = 0.0  # N m, > 0: the applied torque is clipped to +-tau_limit
    tau_noise: float = 0.0  # N m, sigma of the noise added to the applied torque
    push: tuple[float, float] = (0.0, 0.0)  # N m (cart: N m, N), peak of the pulses on [q_c, q_n]
    push_interval: float = 5.0  # s, mean time between two pulses on a joint
    push_width: float = 0.05  # s, sigma of a pulse's Gaussian shape

    def __post_init__(self) -> None:
        for name in ("q_noise", "qd_noise", "push"):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(x) and x >= 0 for x in v):
                raise ConfigError(f"perturb.{name} = {v!r}: two finite numbers >= 0")
        for name in ("meas_delay", "tau_delay"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 100_000:
                raise ConfigError(f"perturb.{name} = {v!r}: an integer number of control steps >= 0")
        for name in ("tau_lag", "tau_limit", "tau_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"perturb.{name} = {v!r}: a finite number >= 0 (0: off)")
        for name in ("push_interval", "push_width"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"perturb.{name} = {v!r}: a finite number > 0")

    @property
    def any(self) -> bool:
        return self != PerturbConfig()


@dataclass(frozen=True)
class LogConfig:
    """What the MCAP log keeps. Metrics always come from every control step."""

    rate_hz: float | typing.Literal["full"] = 1000.0  # Hz, exact samples; "full" = every control step
    scene: bool = True  # Foxglove 3D scene in the log: /tf (bodies, reference ghost), /scene
    scene_rate_hz: float = 60.0  # Hz, frames of /tf (the video's frame rate), from logged samples

    def __post_init__(self) -> None:
        r = self.rate_hz
        if r != "full" and (isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0):
            raise ConfigError(f"log.rate_hz = {r!r}: a rate in Hz > 0, or full (every control step)")
        if not (math.isfinite(self.scene_rate_hz) and self.scene_rate_hz > 0):
            raise ConfigError(f"log.scene_rate_hz = {self.scene_rate_hz!r}: a rate in Hz > 0")

    def stride(self, control_period: float) -> int:
        """Control steps per logged sample: every stride-th step (k % stride == 0) is logged.
        The nearest integer to control rate / rate_hz, at least 1."""
        if self.rate_hz == "full":
            return 1
        return max(1, int(round(1.0 / (self.rate_hz * control_period))))


@dataclass(frozen=True)
class RunConfig:
    """Everything that fixes a run."""

    plant: str = "manipulator"
    preset: str = "default"
    seed: int = 0  # the run's seed (recorded; randomised studies and perturbations draw from it)
    params: Any = field(default_factory=ManipulatorParams)  # nominal plant (the designer's model)
    model_error_pct: dict = field(default_factory=dict)  # field -> % error applied to MuJoCo only
    law: str = (
        "adaptive-nn"  # adaptive-nn (the paper's), pd, computed-torque, an entry point, file.py:Class, module:Class
    )
    law_params: dict = field(default_factory=dict)  # a non-built-in law's parameters (--set law.<field>)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    reference: Any = field(default_factory=ManipulatorReferenceConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    log: LogConfig = field(default_factory=LogConfig)
    perturb: PerturbConfig = field(default_factory=PerturbConfig)
    q0: tuple[float, float] = (0.09, -0.09)  # rad (cart: rad, m), initial [q_c, q_n]
    qd0: tuple[float, float] = (0.0, 0.0)  # rad/s (cart: rad/s, m/s), initial velocities
    mjcf: str = ""  # path of a user MJCF for the plant ("" = the shipped model): simulated as written
    mjcf_params: bool = False  # with mjcf: apply params (and model_error_pct) to it too, each overwritten value named

    def __post_init__(self) -> None:
        plant = get_plant(self.plant)
        from umsnn_mj.control.registry import resolve_law

        spec = resolve_law(self.law)
        if spec.spec != self.law:  # stored canonical: a law file's absolute path
            object.__setattr__(self, "law", spec.spec)
        if spec.section == "law_params":
            spec.params(self)  # unknown or bad law.<field> values: one line
        elif self.law_params:
            raise ConfigError(
                f"law_params {sorted(self.law_params)}: law {self.law} keeps its parameters in {spec.section}.*"
            )
        if not isinstance(self.params, plant.params_cls):
            raise ConfigError(f"params must be {plant.params_cls.__name__} for plant {self.plant}")
        ref_cls = plant.reference_cls
        if not isinstance(self.reference, ref_cls):
            raise ConfigError(f"reference must be {ref_cls.__name__} for plant {self.plant}")
        allowed = {f.name for f in dataclasses.fields(plant.params_cls) if f.type in ("float", float)}
        for k, v in self.model_error_pct.items():
            if k not in allowed:
                raise ConfigError(f"model_error_pct.{k}: unknown; allowed {', '.join(sorted(allowed))}")
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > -100):
                raise ConfigError(f"model_error_pct.{k} = {v!r}: a finite percentage > -100")
        for name in ("q0", "qd0"):
            v = getattr(self, name)
            if len(v) != 2 or not all(np.isfinite(x) for x in v):
                raise ConfigError(f"{name} = {v!r}: two finite numbers")
        if self.controller.wrap_qn and not plant.passive_revolute:
            raise ConfigError(
                f"controller.wrap_qn = true: only for a revolute passive joint (the arm), not for {self.plant}'s slide"
            )
        if self.mjcf and self.model_error_pct and not self.mjcf_params:
            raise ConfigError(
                "model_error_pct with mjcf: your MJCF is the simulated plant as written; "
                "add mjcf_params=true (--mjcf-params) to apply params and the errors to it"
            )
        if self.mjcf_params and not self.mjcf:
            raise ConfigError("mjcf_params = true: only with mjcf (the shipped models always carry params)")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r}: a non-negative integer")

    def true_params(self):
        """The plant MuJoCo simulates: the nominal params with model_error_pct applied."""
        if not self.model_error_pct:
            return self.params
        changes = {k: getattr(self.params, k) * (1 + v / 100.0) for k, v in self.model_error_pct.items()}
        return dataclasses.replace(self.params, **changes)

    def to_dict(self) -> dict:
        return _to_jsonable(dataclasses.asdict(self))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, indent=2)


def _to_jsonable(x):
    if isinstance(x, dict):
        return {k: _to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_to_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def from_dict(d: dict) -> RunConfig:
    """Rebuild a RunConfig from :meth:`RunConfig.to_dict` (e.g. a log's metadata)."""
    plant = d.get("plant", "manipulator")
    pl = get_plant(plant)
    ref_cls = pl.reference_cls
    kw = {k: v for k, v in d.items() if k not in ("versions", "sampling")}  # a log's metadata also
    # holds the package versions and how it was sampled
    kw["params"] = _build(pl.params_cls, d.get("params", {}), "params")
    kw["controller"] = _build(ControllerConfig, d.get("controller", {}), "controller")
    kw["reference"] = _build(ref_cls, d.get("reference", {}), "reference")
    kw["sim"] = _build(SimConfig, d.get("sim", {}), "sim")
    kw["baseline"] = _build(BaselineConfig, d.get("baseline", {}), "baseline")
    kw["log"] = _build(LogConfig, d.get("log", {}), "log")
    kw["perturb"] = _build(PerturbConfig, d.get("perturb", {}), "perturb")
    for k in ("q0", "qd0"):
        if k in kw:
            kw[k] = tuple(kw[k])
    unknown = set(kw) - {f.name for f in dataclasses.fields(RunConfig)}
    if unknown:
        raise ConfigError(f"unknown config keys {sorted(unknown)}")
    return RunConfig(**kw)


@functools.cache
def _hints(cls) -> dict:
    """typing.get_type_hints, cached (it costs ~1 ms and sweeps build thousands of configs)."""
    return typing.get_type_hints(cls)


def _build(cls, values: dict, prefix: str):
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kw = {}
    for k, v in values.items():
        if k not in names:
            raise ConfigError(f"{prefix}.{k}: unknown; allowed {', '.join(sorted(names))}")
        kw[k] = _coerce(v, hints[k], f"{prefix}.{k}")
    return cls(**kw)


def _coerce(value, hint, key: str):
    """Convert a parsed value (str from --set, or JSON) to the field's type, or raise ConfigError."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):  # the first member the value converts to
        errors = []
        for member in typing.get_args(hint):
            try:
                return _coerce(value, member, key)
            except ConfigError as exc:
                errors.append(str(exc).split(": ", 1)[-1])
        raise ConfigError(f"{key} = {value!r}: {' or '.join(errors)}")
    if origin is typing.Literal:
        allowed = typing.get_args(hint)
        for a in allowed:
            if str(a) == str(value):
                return a
        raise ConfigError(f"{key} = {value!r}: allowed {', '.join(map(str, allowed))}")
    if origin is tuple:
        if isinstance(value, str):
            value = [v for v in value.strip("()[] ").split(",") if v.strip()]
        args = typing.get_args(hint)
        if len(value) != len(args):
            raise ConfigError(f"{key} = {value!r}: needs {len(args)} comma-separated values")
        return tuple(_coerce(v, a, key) for a, v in zip(args, value))
    if hint is bool:
        if isinstance(value, bool):
            return value
        s = str(value).lower()
        if s in ("1", "true", "yes", "on"):
            return True
        if s in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{key} = {value!r}: a boolean (true/false)")
    if hint is int:
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} = {value!r}: an integer") from None
        if not f.is_integer() or isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: an integer")
        return int(f)
    if hint is float:
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key} = {value!r}: a number") from None
        if isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: a number")
        return f
    if hint is str:
        return str(value)
    return value


def apply_overrides(cfg: RunConfig, overrides: list[str] | dict) -> RunConfig:
    """Apply ``key=value`` overrides (``controller.K1=3``, ``params.a2=0``, ``sim.timestep=1e-4``,
    ``model_error_pct.m2=10``, ``q0=0.1,-0.1``, ``seed=3``). Unknown keys and bad values raise
    ConfigError naming the key and what is allowed."""
    items = overrides.items() if isinstance(overrides, dict) else [_split(o) for o in overrides]
    d = cfg.to_dict()
    top_hints = _hints(RunConfig)
    sections = {
        "params": type(cfg.params),
        "controller": ControllerConfig,
        "reference": type(cfg.reference),
        "sim": SimConfig,
        "baseline": BaselineConfig,
        "log": LogConfig,
        "perturb": PerturbConfig,
    }
    items = list(items)
    items.sort(key=lambda kv: kv[0] != "law")  # the law first: law.<field> keys depend on it
    for key, raw in items:
        parts = key.split(".")
        if parts[0] == "law" and len(parts) == 2:  # the run's law's own parameters
            from umsnn_mj.control.base import build_params
            from umsnn_mj.control.registry import resolve_law

            spec = resolve_law(d["law"])
            if spec.section == "law_params":
                value = getattr(build_params(spec.cls, {parts[1]: raw}), parts[1])
                d["law_params"][parts[1]] = _to_jsonable(value)
                continue
            parts = [spec.section, parts[1]]
            key = ".".join(parts)
        if parts[0] in sections and len(parts) == 2:
            cls = sections[parts[0]]
            hints = _hints(cls)
            if parts[1] not in hints:
                names = sorted(f.name for f in dataclasses.fields(cls))
                raise ConfigError(f"unknown key {key!r}: {parts[0]} has {', '.join(names)}")
            d[parts[0]][parts[1]] = _to_jsonable(_coerce(raw, hints[parts[1]], key))
        elif parts[0] == "model_error_pct" and len(parts) == 2:
            d["model_error_pct"][parts[1]] = _coerce(raw, float, key)
        elif len(parts) == 1 and parts[0] in ("seed", "q0", "qd0", "law", "mjcf", "mjcf_params"):
            if parts[0] == "law":
                from umsnn_mj.control.registry import resolve_law

                new = resolve_law(_coerce(raw, str, key)).spec
                if new != d["law"]:
                    d["law_params"] = {}  # another law's parameters do not carry over
                d["law"] = new
                continue
            d[parts[0]] = _to_jsonable(_coerce(raw, top_hints[parts[0]], key))
        else:
            allowed = (
                "params.*, controller.*, baseline.*, reference.*, sim.*, log.*, perturb.*, "
                "model_error_pct.*, law, law.*, seed, q0, qd0, mjcf, mjcf_params"
            )
            raise ConfigError(f"unknown key {key!r}: allowed {allowed}")
    return from_dict(d)


def _split(item: str) -> tuple[str, str]:
    if "=" not in item:
        raise ConfigError(f"override {item!r}: expected key=value")
    k, v = item.split("=", 1)
    if not k.strip():
        raise ConfigError(f"override {item!r}: empty key")
    return k.strip(), v.strip()
