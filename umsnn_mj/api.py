"""The Python API: one call runs a law on a plant and hands back numpy arrays.

::

    import umsnn_mj

    res = umsnn_mj.simulate("manipulator", duration=10.0)              # the paper's law
    res = umsnn_mj.simulate("manipulator", law="pd", set={"law.kp": 50})
    res = umsnn_mj.simulate("vibro-cart", law=MyLaw, log="runs/my-law")  # a Controller subclass
    res.t, res.q, res.q_d, res.tau, res.metrics["rms_q1"], res.to_pandas()

It is the same loop, config, log and metrics as ``umsnn-mj run`` (which is this call with
``log=`` a run folder): nothing here is a second implementation.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from umsnn_mj.errors import ConfigError


@dataclasses.dataclass
class Result:
    """What :func:`simulate` returns.

    ``topics``: per log topic and field, the arrays of the steps kept (every
    ``log.rate_hz`` sample, the same samples as the log; ``/state`` ``q`` has shape (N, 2),
    scalars (N,)); ``metrics``: from every control step; ``config``: the resolved RunConfig;
    ``log``: the run folder when one was written (its ``log.mcap``, ``config.json``,
    ``metrics.json``), else None."""

    config: object
    topics: dict
    metrics: dict
    diverged: bool
    reason: str
    log: Path | None = None

    # the arrays a notebook reaches for first
    @property
    def t(self) -> np.ndarray:
        return self.topics["/state"]["t"]

    @property
    def q(self) -> np.ndarray:
        return self.topics["/state"]["q"]

    @property
    def qdot(self) -> np.ndarray:
        return self.topics["/state"]["qdot"]

    @property
    def q_d(self) -> np.ndarray:
        return self.topics["/reference"]["q_d"]

    @property
    def tau(self) -> np.ndarray:
        """The law's command (N m); ``tau_applied`` is what the actuator applied."""
        return self.topics["/control"]["tau"]

    @property
    def tau_applied(self) -> np.ndarray:
        return self.topics["/control"]["tau_applied"]

    @property
    def diagnostics(self) -> dict:
        """The law's side of the record: /errors, /control, /adaptation, /nn."""
        return {k: v for k, v in self.topics.items() if k in ("/errors", "/control", "/adaptation", "/nn")}

    def to_pandas(self):
        """One DataFrame, one row per kept step, columns ``topic/field[/i]`` (pandas needed)."""
        try:
            import pandas as pd
        except ImportError:
            raise ConfigError("to_pandas() needs pandas: pip install pandas") from None
        cols = {"t": self.t}
        for topic, fields in self.topics.items():
            for name, v in fields.items():
                if name == "t":
                    continue
                if v.ndim == 1:
                    cols[f"{topic.strip('/')}/{name}"] = v
                else:
                    for i in range(v.shape[1]):
                        cols[f"{topic.strip('/')}/{name}/{i}"] = v[:, i]
        return pd.DataFrame(cols)


def make_config(
    plant: str = "manipulator",
    *,
    law=None,
    preset: str = "default",
    duration: float | None = None,
    set: dict | list | None = None,
    seed: int | None = None,
):
    """The RunConfig that :func:`simulate` runs (the same one ``umsnn-mj run`` builds)."""
    from umsnn_mj.control.base import Controller
    from umsnn_mj.control.registry import resolve_law
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    cfg = get_preset(plant, preset)
    items: list[tuple[str, object]] = []
    if law is not None:
        params = None
        if isinstance(law, Controller):  # an instance: its class and its parameters
            params = law.params
            law = type(law)
        spec = resolve_law(law)
        items.append(("law", spec.spec))
        if params is not None:
            items += [(f"law.{k}", v) for k, v in dataclasses.asdict(params).items()]
    if set:
        if isinstance(set, dict):
            items += list(set.items())
        else:
            from umsnn_mj.sim.config import _split

            items += [_split(s) for s in set]
    if duration is not None:
        items.append(("sim.duration", duration))
    if seed is not None:
        items.append(("seed", seed))
    return apply_overrides(cfg, dict(items)) if items else cfg


def simulate(
    plant: str = "manipulator",
    *,
    law=None,
    preset: str = "default",
    duration: float | None = None,
    set: dict | list | None = None,
    seed: int | None = None,
    log: str | Path | None = None,
    keep: bool = True,
    progress: bool = False,
) -> Result:
    """Run ``law`` on ``plant`` and return its arrays and metrics.

    ``plant``: "manipulator" or "vibro-cart". ``law``: a registry name ("adaptive-nn", the
    default, "pd", "computed-torque", an installed entry point), ``"file.py:Class"``,
    ``"module:Class"``, a :class:`umsnn_mj.Controller` subclass or an instance of one (its
    ``params`` are used). ``preset``: the plant's preset ("default", "paper-literal", ...).
    ``set``: overrides as ``--set`` takes them (``{"controller.K1": 3, "law.kp": 50}`` or
    ``["sim.duration=5"]``). ``log``: a run folder to write (as ``umsnn-mj run --out``; it must
    not exist); None writes nothing. ``keep=False`` keeps no arrays (metrics only: for runs
    too long to hold in memory). A run that diverges returns normally with ``diverged`` True
    and ``reason`` set; bad input raises :class:`umsnn_mj.errors.ConfigError`."""
    from umsnn_mj.sim.runner import Recorder, Simulation

    cfg = make_config(plant, law=law, preset=preset, duration=duration, set=set, seed=seed)
    stride = cfg.log.stride(cfg.sim.control_period)
    rec = Recorder(stride) if keep else None
    sinks = [rec] if rec is not None else []
    folder = None
    if log is not None:
        from umsnn_mj.sim.run import run_to_dir

        folder, rollout, metrics = run_to_dir(cfg, out=log, progress=progress, sinks=sinks)
    else:
        sim = Simulation(cfg)
        rollout = sim.run(sinks=sinks, progress=progress)
        metrics = rollout.metrics
    if rec is not None:
        from umsnn_mj.sim.runner import layout

        cols = layout(len(cfg.params.alpha()))
        width = max(s.stop for s in cols.values())
        topics = rec.topics(width, cols)
    else:
        topics = {}
    return Result(
        config=cfg, topics=topics, metrics=metrics, diverged=rollout.diverged, reason=rollout.reason, log=folder
    )
