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

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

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
    if plant not in _FIGURES:
        raise LogError(f"cannot plot plant {plant!r}: allowed {', '.join(_FIGURES)}")
    return _FIGURES[plant]()


def _arm_figures() -> tuple[FigureSpec, ...]:
    """The paper's Fig. 3-7 (Sec. 4.1)."""
    return (
        FigureSpec(
            3,
            "fig03_tracking",
            "Trajectory tracking performance",
            (
                _Panel(
                    "$q_1$ (rad)",
                    (
                        _Series("$q_{1d}$ reference", _field("/reference", "q_d", 0), True),
                        _Series("$q_1$", _field("/state", "q", 0)),
                    ),
                ),
                _Panel(
                    "$q_2$ (rad)",
                    (
                        _Series("$q_{2d}$ reference", _field("/reference", "q_d", 1), True),
                        _Series("$q_2$", _field("/state", "q", 1)),
                    ),
                ),
            ),
        ),
        FigureSpec(
            4,
            "fig04_tracking_error",
            "Trajectory tracking error",
            (
                _Panel(r"$\tilde q_1$ (rad)", (_Series(r"$\tilde q_1$", _tracking_error(0)),)),
                _Panel(r"$\tilde q_2$ (rad)", (_Series(r"$\tilde q_2$", _tracking_error(1)),)),
            ),
        ),
        FigureSpec(
            5,
            "fig05_torque",
            "Control input torque",
            (_Panel(r"$\tau$ (N m)", (_Series(r"$\tau$", _field("/control", "tau")),)),),
        ),
        FigureSpec(
            6,
            "fig06_chi",
            r"$\chi(z)$ and $\hat\chi(z)$",
            (
                _Panel(
                    r"$\chi$, $\hat\chi$ (N m)",
                    (
                        _Series(r"$\chi(z)$", _field("/nn", "chi"), True),
                        _Series(r"$\hat\chi(z)$", _field("/nn", "chi_hat")),
                    ),
                ),
            ),
        ),
        FigureSpec(
            7,
            "fig07_nn_error",
            "NN approximation error",
            (_Panel(r"$\chi - \hat\chi$ (N m)", (_Series(r"$\chi - \hat\chi$", _nn_error),)),),
        ),
    )


def _cart_figures() -> tuple[FigureSpec, ...]:
    """The paper's Fig. 9-12 (Sec. 4.2)."""
    return (
        FigureSpec(
            9,
            "fig09_tracking",
            "Trajectory tracking performance",
            (
                _Panel(
                    r"$\theta$ (rad)",
                    (
                        _Series(r"$\theta_d$ reference", _field("/reference", "q_d", 0), True),
                        _Series(r"$\theta$", _field("/state", "q", 0)),
                    ),
                ),
            ),
        ),
        FigureSpec(
            10,
            "fig10_tracking_error",
            "Trajectory tracking error",
            (_Panel(r"$\tilde\theta$ (rad)", (_Series(r"$\tilde\theta$", _tracking_error(0)),)),),
        ),
        FigureSpec(
            11,
            "fig11_cart_position",
            "Performance of the vibro-driven system",
            (
                _Panel(
                    "$x$ (cm)",
                    (
                        _Series("$x_d$ reference", _field("/reference", "q_d", 1, scale=100.0), True),
                        _Series("$x$ cart", _field("/state", "q", 1, scale=100.0)),
                    ),
                ),
            ),
        ),
        FigureSpec(
            12,
            "fig12_torque",
            "Control torque",
            (_Panel(r"$\tau$ (N m)", (_Series(r"$\tau$", _field("/control", "tau")),)),),
        ),
    )


_FIGURES = {"manipulator": _arm_figures, "vibro-cart": _cart_figures}  # the paper's, per plant


def _labels(logs: Sequence[RunLog], labels: Sequence[str] | None) -> list[str]:
    if labels is not None:
        labels = [str(x) for x in labels]
        if len(labels) != len(logs):
            raise ConfigError(f"labels: {len(labels)} given for {len(logs)} logs")
        return labels
    from umsnn_mj.viz.video import run_label

    out = [run_label(log.config) or Path(str(log.path)).parent.name or f"run {i + 1}" for i, log in enumerate(logs)]
    for i, lab in enumerate(out):  # make repeated presets distinguishable
        if out.count(lab) > 1:
            out[i] = f"{lab} #{out[: i + 1].count(lab)}"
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
        raise LogError(
            f"cannot overlay logs of different plants in one figure ({mix}): plot each plant's logs separately"
        )
    return plants[0]


def _same(a, b) -> bool:
    return (
        a is not None
        and b is not None
        and a[1].shape == b[1].shape
        and np.allclose(a[0], b[0])
        and np.allclose(a[1], b[1], equal_nan=True)
    )


# ---------------------------------------------------------------------------- decimation

FIG_WIDTH_IN = 7.0
DPI = 150
COLUMNS = int(FIG_WIDTH_IN * DPI)  # pixel columns of the figure: no axes is wider
MAX_POINTS = 200_000  # a series up to this many samples is drawn as logged, sample for sample


class Envelope:
    """A series folded, piece by piece, into per-pixel-column min/max (memory: ``columns``).

    While it holds at most ``max_points`` samples it keeps them all (and draws them as
    they are); past that, the time range ``[t0, t1]`` is cut into ``columns`` equal
    columns and each keeps only its smallest and largest finite sample (and their
    times), drawn in time order: the envelope a plotting tool draws for a long series,
    so a one-sample spike stays visible. Non-finite samples are dropped once folded.
    """

    def __init__(self, t0: float, t1: float, *, columns: int = COLUMNS, max_points: int = MAX_POINTS):
        self.t0, self.t1 = float(t0), float(t1)
        self.columns = int(columns)
        self.max_points = int(max_points)
        self._raw: list[tuple[np.ndarray, np.ndarray]] | None = []
        self._n = 0
        self.decimated = False

    def add(self, t: np.ndarray, y: np.ndarray) -> None:
        t, y = np.asarray(t, float), np.asarray(y, float)
        if not len(t):
            return
        if self._raw is not None:
            self._raw.append((t, y))
            self._n += len(t)
            if self._n <= self.max_points:
                return
            raw, self._raw = self._raw, None
            self._start_bins()
            for tr, yr in raw:
                self._fold(tr, yr)
            return
        self._fold(t, y)

    def _start_bins(self) -> None:
        self.decimated = True
        n = self.columns
        self._ymin, self._ymax = np.full(n, np.inf), np.full(n, -np.inf)
        self._tmin, self._tmax = np.zeros(n), np.zeros(n)

    def _fold(self, t: np.ndarray, y: np.ndarray) -> None:
        ok = np.isfinite(y) & np.isfinite(t)
        if not ok.all():
            t, y = t[ok], y[ok]
        if not len(t):
            return
        span = self.t1 - self.t0
        col = (
            np.zeros(len(t), np.int64)
            if span <= 0
            else np.clip(((t - self.t0) / span * self.columns).astype(np.int64), 0, self.columns - 1)
        )
        if len(col) > 1 and np.any(col[1:] < col[:-1]):  # not in time order: group the columns
            order = np.argsort(col, kind="stable")
            t, y, col = t[order], y[order], col[order]
        cuts = (np.flatnonzero(col[1:] != col[:-1]) + 1).tolist()  # few: a piece spans few columns
        ymin, ymax, tmin, tmax = self._ymin, self._ymax, self._tmin, self._tmax
        for a, b in zip([0, *cuts], [*cuts, len(col)]):
            c = col[a]
            seg = y[a:b]
            i, j = a + int(seg.argmin()), a + int(seg.argmax())
            if y[i] < ymin[c]:
                ymin[c], tmin[c] = y[i], t[i]
            if y[j] > ymax[c]:
                ymax[c], tmax[c] = y[j], t[j]

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, y) to draw: the samples themselves, or two points per filled column."""
        if self._raw is not None:
            if len(self._raw) == 1:
                return self._raw[0]
            if not self._raw:
                return np.empty(0), np.empty(0)
            return (np.concatenate([t for t, _ in self._raw]), np.concatenate([y for _, y in self._raw]))
        filled = np.flatnonzero(np.isfinite(self._ymin))
        tmin, tmax = self._tmin[filled], self._tmax[filled]
        ymin, ymax = self._ymin[filled], self._ymax[filled]
        swap = tmax < tmin
        t = np.stack([np.where(swap, tmax, tmin), np.where(swap, tmin, tmax)], axis=1).reshape(-1)
        y = np.stack([np.where(swap, ymax, ymin), np.where(swap, ymin, ymax)], axis=1).reshape(-1)
        return t, y


_PLOTTED_TOPICS = ("/state", "/reference", "/errors", "/control", "/nn")  # what the specs read


def _curves_of_pieces(pieces, specs, t0: float, t1: float, *, columns: int, max_points: int):
    """{(spec number, panel, series): (t, y) or None} from an iterable of RunLogs (pieces)."""
    acc: dict = {}
    seen: dict = {}
    for piece in pieces:
        for spec in specs:
            for p, panel in enumerate(spec.panels):
                for k, s in enumerate(panel.series):
                    key = (spec.number, p, k)
                    got = s.get(piece)
                    if got is None:
                        seen.setdefault(key, False)
                        continue
                    seen[key] = True
                    env = acc.get(key)
                    if env is None:
                        env = acc[key] = Envelope(t0, t1, columns=columns, max_points=max_points)
                    env.add(*got)
    return {key: (acc[key].result() if ok else None) for key, ok in seen.items()}


def _curves_of_log(log: RunLog, specs, *, columns: int = COLUMNS, max_points: int = MAX_POINTS):
    t = log.topics.get("/state", {}).get("t", np.empty(0))
    t0, t1 = (float(t[0]), float(t[-1])) if len(t) else (0.0, 0.0)
    return _curves_of_pieces([log], specs, t0, t1, columns=columns, max_points=max_points)


def _curves_of_file(
    path, specs, *, start=None, end=None, columns: int = COLUMNS, max_points: int = MAX_POINTS
) -> tuple[RunLog, dict]:
    """Stream the log at ``path`` (window ``[start, end]``) into the curves of ``specs``.

    Returns a RunLog holding the log's metadata (no samples) and the curves.
    """
    from umsnn_mj.log.reader import _empty_like, open_log

    with open_log(path) as lf:
        meta = RunLog(path=lf.path, topics={}, config=lf.config, status=lf.status, attachments={}, complete=lf.complete)
        if specs is None:
            specs = figure_specs(_check_plants([meta]))
        topics = [tp for tp in lf.topic_names() if tp in _PLOTTED_TOPICS]
        span = lf.time_range() or (0.0, 0.0)
        t0 = span[0] if start is None else max(float(start), span[0])
        t1 = span[1] if end is None else min(float(end), span[1])

        def pieces():
            n = 0
            for piece in lf.iter_chunks(topics, start=start, end=end):
                n += 1
                yield RunLog(path=lf.path, topics=piece, config=meta.config)
            if not n:
                yield RunLog(path=lf.path, topics={tp: _empty_like(tp) for tp in topics}, config=meta.config)

        curves = _curves_of_pieces(pieces(), specs, t0, max(t1, t0), columns=columns, max_points=max_points)
        meta.complete = lf.complete
    return meta, curves


def _draw(spec: FigureSpec, curves: Sequence[dict], labels: list[str], plant: str):
    from matplotlib.figure import Figure

    n = len(spec.panels)
    fig = Figure(figsize=(FIG_WIDTH_IN, 2.4 + 2.0 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    drawn = False
    single = len(curves) == 1
    for p, (ax, panel) in enumerate(zip(axes, spec.panels)):
        for k, s in enumerate(panel.series):
            got = [c.get((spec.number, p, k)) for c in curves]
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
                    style = dict(color=f"C{i % 10}", linewidth=1.3, linestyle=":" if s.reference else "-")
                    name = f"{s.name}, {lab}"
                ax.plot(g[0], g[1], label=name, **style)
                drawn = True
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, alpha=0.3)
        if ax.get_lines():
            ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    who = labels[0] if single else " vs ".join(labels)
    fig.suptitle(f"Fig. {spec.number}  {spec.title}\n{plant}: {who}", fontsize="medium")
    return fig if drawn else None


def _check_formats(formats) -> tuple[str, ...]:
    formats = tuple(str(f).lower().lstrip(".") for f in formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise ConfigError(f"figure format {', '.join(bad) or '(none)'}: allowed {', '.join(FORMATS)}")
    return formats


def _write(plant: str, curves: list[dict], names: list[str], out_dir, formats) -> list[Path]:
    import matplotlib

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for spec in figure_specs(plant):
        fig = _draw(spec, curves, names, plant)
        if fig is None:
            continue
        for fmt in formats:
            path = out_dir / f"{spec.stem}.{fmt}"
            with matplotlib.rc_context({"svg.hashsalt": "umsnn_mj"}):  # SVG ids from a fixed salt
                fig.savefig(path, format=fmt, dpi=DPI, metadata=_SAVE_META[fmt])
            written.append(path)
        fig.clear()
    return written


def plot_logs(
    logs: Sequence[RunLog], out_dir, *, formats: Sequence[str] = ("png", "pdf"), labels: Sequence[str] | None = None
) -> list[Path]:
    """Write the paper's figures for ``logs`` (all of one plant) into ``out_dir``.

    Returns the written files, e.g. ``fig03_tracking.png``, in figure order. A
    figure whose topics no log has (e.g. ``/nn`` in a baseline run) is skipped.
    ``labels`` name the logs in legends and titles (default: each run's preset).
    Logs of different plants raise :class:`~umsnn_mj.errors.LogError`. A series of
    more than :data:`MAX_POINTS` samples is drawn as its per-pixel-column min/max
    envelope (:class:`Envelope`); shorter ones sample for sample.
    """
    logs = list(logs)
    plant = _check_plants(logs)
    names = _labels(logs, labels)
    formats = _check_formats(formats)
    specs = figure_specs(plant)
    return _write(plant, [_curves_of_log(log, specs) for log in logs], names, out_dir, formats)


def plot_files(
    paths: Sequence,
    out_dir,
    *,
    formats: Sequence[str] = ("png", "pdf"),
    labels: Sequence[str] | None = None,
    start: float | None = None,
    end: float | None = None,
) -> list[Path]:
    """:func:`plot_logs` on the logs at ``paths``, streamed: memory independent of their length.

    Each log is read piece by piece (:meth:`umsnn_mj.log.LogFile.iter_chunks`, only the
    plotted topics, only the window ``[start, end]`` s when given) and folded into
    the curves as it goes; the figures are those :func:`plot_logs` draws from the
    whole logs.
    """
    formats = _check_formats(formats)
    metas, curves = [], []
    for p in paths:
        meta, c = _curves_of_file(p, None, start=start, end=end)
        metas.append(meta)
        curves.append(c)
    plant = _check_plants(metas)
    return _write(plant, curves, _labels(metas, labels), out_dir, formats)
