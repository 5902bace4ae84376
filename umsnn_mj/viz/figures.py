"""The paper's figures (Sec. 4), redrawn from run logs; several logs overlay on one figure.

Manipulator (Sec. 4.1): Fig. 3 reference vs actual q1, q2; Fig. 4 tracking errors;
Fig. 5 torque; Fig. 6 chi(z) and chi_hat(z); Fig. 7 NN approximation error
chi - chi_hat. Cart (Sec. 4.2): Fig. 9 pendulum reference vs actual; Fig. 10
pendulum tracking error; Fig. 11 cart position; Fig. 12 torque.

One log is drawn in the paper's style (reference red solid, actual blue dashed);
several logs each get a colour, the reference once in black when all logs share
it. Figures are made with ``matplotlib.figure.Figure`` on the Agg canvas (no
pyplot, so no global figure state and nothing to close) and saved with fixed
metadata so the same log gives the same files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from umsnn_mj.errors import ConfigError, LogError
from umsnn_mj.log.schema import RunLog

FORMATS = ("png", "pdf", "svg")
REF_STYLE = dict(color="tab:red", linestyle="-", linewidth=1.6)
ACT_STYLE = dict(color="tab:blue", linestyle="--", linewidth=1.6)
_SAVE_META = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}


@dataclass(frozen=True)
class _Series:
    """One curve: ``get(log) -> (t, y) or None``, a legend name and whether it is a reference."""

    name: str
    get: Callable[[RunLog], tuple[np.ndarray, np.ndarray] | None]
    reference: bool = False


@dataclass(frozen=True)
class _Panel:
    ylabel: str
    series: tuple[_Series, ...]


@dataclass(frozen=True)
class FigureSpec:
    number: int
    stem: str  # file name without extension, e.g. "fig03_tracking"
    title: str  # the paper's caption
    panels: tuple[_Panel, ...]


def _field(topic: str, field: str, col: int | None = None, scale: float = 1.0):
    def get(log: RunLog):
        rec = log.topics.get(topic)
        if not rec or field not in rec or "t" not in rec:
            return None
        y = np.asarray(rec[field], dtype=float)
        if col is not None:
            if y.ndim != 2 or y.shape[1] <= col:
                return None
            y = y[:, col]
        elif y.ndim > 1:
            y = y.reshape(len(y), -1)[:, 0]
        return np.asarray(rec["t"], dtype=float), scale * y

    return get


def _nn_error(log: RunLog):
    rec = log.topics.get("/nn")
    if not rec or "chi" not in rec or "chi_hat" not in rec:
        return None
    return np.asarray(rec["t"], float), np.asarray(rec["chi"], float) - np.asarray(rec["chi_hat"], float)


def _tracking_error(col: int):
    """q_tilde from /errors, or q - q_d where /errors is missing."""
    logged = _field("/errors", "q_tilde", col)

    def get(log: RunLog):
        got = logged(log)
        if got is not None:
            return got
        s, r = _field("/state", "q", col)(log), _field("/reference", "q_d", col)(log)
        if s is None or r is None or len(s[0]) != len(r[0]):
            return None
        return s[0], s[1] - r[1]

    return get


def figure_specs(plant: str) -> tuple[FigureSpec, ...]:
    """The figures drawn for ``plant``, with the paper's numbers and captions."""
    if plant == "manipulator":
        return (
            FigureSpec(3, "fig03_tracking", "Trajectory tracking performance", (
                _Panel("$q_1$ (rad)", (_Series("$q_{1d}$ reference", _field("/reference", "q_d", 0), True),
                                       _Series("$q_1$", _field("/state", "q", 0)))),
                _Panel("$q_2$ (rad)", (_Series("$q_{2d}$ reference", _field("/reference", "q_d", 1), True),
                                       _Series("$q_2$", _field("/state", "q", 1)))),
            )),
            FigureSpec(4, "fig04_tracking_error", "Trajectory tracking error", (
                _Panel(r"$\tilde q_1$ (rad)", (_Series(r"$\tilde q_1$", _tracking_error(0)),)),
                _Panel(r"$\tilde q_2$ (rad)", (_Series(r"$\tilde q_2$", _tracking_error(1)),)),
            )),
            FigureSpec(5, "fig05_torque", "Control input torque", (
                _Panel(r"$\tau$ (N m)", (_Series(r"$\tau$", _field("/control", "tau")),)),
            )),
            FigureSpec(6, "fig06_chi", r"$\chi(z)$ and $\hat\chi(z)$", (
                _Panel(r"$\chi$, $\hat\chi$ (N m)", (
                    _Series(r"$\chi(z)$", _field("/nn", "chi"), True),
                    _Series(r"$\hat\chi(z)$", _field("/nn", "chi_hat")))),
            )),
            FigureSpec(7, "fig07_nn_error", "NN approximation error", (
                _Panel(r"$\chi - \hat\chi$ (N m)", (_Series(r"$\chi - \hat\chi$", _nn_error),)),
            )),
        )
    if plant == "vibro-cart":
        return (
            FigureSpec(9, "fig09_tracking", "Trajectory tracking performance", (
                _Panel(r"$\theta$ (rad)", (
                    _Series(r"$\theta_d$ reference", _field("/reference", "q_d", 0), True),
                    _Series(r"$\theta$", _field("/state", "q", 0)))),
            )),
            FigureSpec(10, "fig10_tracking_error", "Trajectory tracking error", (
                _Panel(r"$\tilde\theta$ (rad)", (_Series(r"$\tilde\theta$", _tracking_error(0)),)),
            )),
            FigureSpec(11, "fig11_cart_position", "Performance of the vibro-driven system", (
                _Panel("$x$ (cm)", (
                    _Series("$x_d$ reference", _field("/reference", "q_d", 1, scale=100.0), True),
                    _Series("$x$ cart", _field("/state", "q", 1, scale=100.0)))),
            )),
            FigureSpec(12, "fig12_torque", "Control torque", (
                _Panel(r"$\tau$ (N m)", (_Series(r"$\tau$", _field("/control", "tau")),)),
            )),
        )
    raise LogError(f"cannot plot plant {plant!r}: allowed manipulator, vibro-cart")


def _labels(logs: Sequence[RunLog], labels: Sequence[str] | None) -> list[str]:
    if labels is not None:
        labels = [str(x) for x in labels]
        if len(labels) != len(logs):
            raise ConfigError(f"labels: {len(labels)} given for {len(logs)} logs")
        return labels
    out = [str(log.config.get("preset") or Path(str(log.path)).parent.name or f"run {i + 1}")
           for i, log in enumerate(logs)]
    for i, lab in enumerate(out):  # make repeated presets distinguishable
        if out.count(lab) > 1:
            out[i] = f"{lab} #{out[:i + 1].count(lab)}"
    return out


def _check_plants(logs: Sequence[RunLog]) -> str:
    if not logs:
        raise ConfigError("no logs to plot")
    plants = []
    for log in logs:
        if not isinstance(log, RunLog):
            raise ConfigError(f"plot_logs takes RunLog objects, got {type(log).__name__}")
        if not log.plant:
            raise LogError(f"log {log.path}: config has no 'plant'")
        plants.append(log.plant)
    if len(set(plants)) > 1:
        mix = ", ".join(f"{lg.path} is {p}" for lg, p in zip(logs, plants))
        raise LogError(f"cannot overlay logs of different plants in one figure ({mix}): "
                       "plot each plant's logs separately")
    return plants[0]


def _same(a, b) -> bool:
    return (a is not None and b is not None and a[1].shape == b[1].shape
            and np.allclose(a[0], b[0]) and np.allclose(a[1], b[1], equal_nan=True))


def _draw(spec: FigureSpec, logs: Sequence[RunLog], labels: list[str], plant: str):
    from matplotlib.figure import Figure

    n = len(spec.panels)
    fig = Figure(figsize=(7.0, 2.4 + 2.0 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    drawn = False
    single = len(logs) == 1
    for ax, panel in zip(axes, spec.panels):
        for s in panel.series:
            got = [s.get(log) for log in logs]
            if s.reference and not single and all(_same(got[0], g) for g in got[1:]):
                ax.plot(got[0][0], got[0][1], color="k", linewidth=1.4, label=s.name)
                drawn = True
                continue
            for i, (g, lab) in enumerate(zip(got, labels)):
                if g is None:
                    continue
                if single:
                    style = REF_STYLE if s.reference else ACT_STYLE
                    name = s.name
                else:
                    style = dict(color=f"C{i % 10}", linewidth=1.3,
                                 linestyle=":" if s.reference else "-")
                    name = f"{s.name}, {lab}"
                ax.plot(g[0], g[1], label=name, **style)
                drawn = True
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, alpha=0.3)
        if ax.get_lines():
            ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    who = labels[0] if single else " vs ".join(labels)
    fig.suptitle(f"Fig. {spec.number}  {spec.title}\n{plant}, preset: {who}", fontsize="medium")
    return fig if drawn else None


def plot_logs(logs: Sequence[RunLog], out_dir, *, formats: Sequence[str] = ("png", "pdf"),
              labels: Sequence[str] | None = None) -> list[Path]:
    """Write the paper's figures for ``logs`` (all of one plant) into ``out_dir``.

    Returns the written files, e.g. ``fig03_tracking.png``, in figure order. A
    figure whose topics no log has (e.g. ``/nn`` in a baseline run) is skipped.
    ``labels`` name the logs in legends and titles (default: each run's preset).
    Logs of different plants raise :class:`~umsnn_mj.errors.LogError`.
    """
    logs = list(logs)
    plant = _check_plants(logs)
    names = _labels(logs, labels)
    formats = tuple(str(f).lower().lstrip(".") for f in formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ConfigError(f"figure format {', '.join(bad) or '(none)'}: allowed {', '.join(FORMATS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for spec in figure_specs(plant):
        fig = _draw(spec, logs, names, plant)
        if fig is None:
            continue
        for fmt in formats:
            path = out_dir / f"{spec.stem}.{fmt}"
            fig.savefig(path, format=fmt, dpi=150, metadata=_SAVE_META[fmt])
            written.append(path)
        fig.clear()
    return written


def plot_files(paths: Sequence, out_dir, **kw) -> list[Path]:
    """:func:`plot_logs` on the logs at ``paths`` (read with :func:`umsnn_mj.log.read_log`)."""
    from umsnn_mj.log import read_log

    return plot_logs([read_log(p) for p in paths], out_dir, **kw)
