"""``umsnn-mj run``: one closed-loop run written to a run directory, for a run of any length.

``runs/<timestamp>-<plant>-<preset>/`` (or ``--out``) holds ``log.mcap`` (exact samples at
``log.rate_hz``, default 1 kHz), ``config.json`` (the resolved config), ``metrics.json``
(from every control step) and ``timing.json`` (wall-clock figures of this execution;
the only file that differs between two runs of the same config).

The folder's name says what it holds:

* ``<name>.partial`` while the run is going (or after a ``kill -9``);
* ``<name>`` when the run reached its end or diverged (its outcome is final);
* ``<name>.incomplete`` when something stopped it early: SIGINT, SIGTERM or SIGHUP
  (the current chunk is finished first), a full disk, a file size limit, an error.
  The log is still a valid MCAP file (or, if not even its summary fit on the disk,
  every whole chunk readable with ``read_log``) and metrics.json covers the steps
  done; the log's status record says ``{"finished": false, "stopped_by": ..., "t": ...}``.

A run never overwrites or deletes an earlier one: if any of the three names exists,
it refuses with one line.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import errno
import functools
import json
import math
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np

from umsnn_mj.errors import SIGNAL_EXIT, ConfigError, Interrupted, UmsnnError, signame_of
from umsnn_mj.sim.config import RunConfig
from umsnn_mj.sim.runner import Rollout, Simulation, build_model, n_control_steps, topic_views

SUFFIX_PARTIAL = ".partial"
SUFFIX_INCOMPLETE = ".incomplete"


class RunStoppedError(UmsnnError):
    """A run stopped early by a resource or an error; its data so far was kept."""

    exit_code = 1


def versions() -> dict:
    import mujoco

    import umsnn_mj

    v = {"umsnn_mj": umsnn_mj.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__}
    try:
        from importlib.metadata import version

        v["dm_control"] = version("dm-control")
        v["mcap"] = version("mcap")
    except Exception:  # pragma: no cover - metadata missing in odd installs
        pass
    return v


def rollout_metrics(r: Rollout) -> dict:
    """The run's metrics (computed online from every control step)."""
    return r.metrics


# --- the log -----------------------------------------------------------------------------------


def log_sink(writer, stride: int, *, scene=None, live=None):
    """A runner sink that hands every ``stride``-th step (k % stride == 0, exact samples) to a
    LogWriter or BackgroundWriter, as copies (the runner reuses its buffer); the 3D
    ``scene`` (a SceneStream) is made from the same samples, on the writer's thread when
    there is one; ``live`` (a LiveServer) gets them on the run's thread (it may pace it)."""
    from umsnn_mj.log.writer import BackgroundWriter

    def sink(chunk):
        rows = chunk.sampled(stride)
        if not len(rows):
            return
        rows = rows.copy()
        writer.write_rows(rows, chunk.cols)
        if scene is not None:
            job = functools.partial(_scene_job, scene, rows, chunk.cols)
            if isinstance(writer, BackgroundWriter):
                writer.submit(job)
            else:
                job(writer)
        if live is not None:
            views = topic_views(rows, chunk.cols)
            live.on_chunk(
                views["/state"]["t"], {tp: {k: v for k, v in d.items() if k != "t"} for tp, d in views.items()}
            )

    return sink


def _scene_job(scene, rows, cols, writer) -> None:
    from umsnn_mj.log.scene import write

    q, q_d = rows[:, cols[("/state", "q")]], rows[:, cols[("/reference", "q_d")]]
    write(writer, scene.on_chunk(rows[:, 0], q, q_d))


def sampling(cfg: RunConfig, requested=None) -> dict:
    """How the log samples the run (stored in its config metadata as ``sampling``);
    ``requested``: the rate asked for, when :func:`used_log_rate` replaced it."""
    dt = cfg.sim.control_period
    stride = cfg.log.stride(dt)
    return {
        "stride": stride,
        "rate_hz": 1.0 / (stride * dt),
        "control_period": dt,
        "requested_rate_hz": cfg.log.rate_hz if requested is None else requested,
    }


def used_log_rate(cfg: RunConfig) -> tuple[RunConfig, float | None]:
    """(cfg with ``log.rate_hz`` set to the rate the log will have, the rate asked for or
    None if they agree): the log keeps every stride-th control step, so a rate that is not
    the control rate over an integer is rounded to the nearest that is (1e9 Hz with a 1 ms
    control period: every step, 1000 Hz). config.json then says what was used."""
    asked = cfg.log.rate_hz
    if asked == "full":
        return cfg, None
    used = sampling(cfg)["rate_hz"]
    if math.isclose(used, asked, rel_tol=1e-12):
        return cfg, None
    return dataclasses.replace(cfg, log=dataclasses.replace(cfg.log, rate_hz=used)), asked


def check_steps(cfg: RunConfig) -> None:
    """Refuse (ConfigError) a run of zero control steps (nothing would be measured)."""
    if n_control_steps(cfg) < 1:
        raise ConfigError(
            f"sim.duration = {cfg.sim.duration:g} s is shorter than half a control "
            f"period ({cfg.sim.control_period:g} s): no control step would run; use "
            "a longer --duration"
        )


def log_bytes_per_sample(n_alpha: int) -> int:
    """An upper bound of the log's bytes per logged step: every topic's Message record
    and its MessageIndex entry, uncompressed (lz4 makes it about 0.6 of this)."""
    from umsnn_mj.log import proto
    from umsnn_mj.log.schema import TOPICS

    return sum(9 + 22 + proto.TopicCodec(tp, n_alpha).size + 16 for tp in TOPICS)


def estimate_log_bytes(cfg: RunConfig) -> tuple[int, int]:
    """(bytes, samples): an upper bound of the log's size for ``cfg`` and its sample count."""
    stride = cfg.log.stride(cfg.sim.control_period)
    n_samples = -(-n_control_steps(cfg) // stride)
    return n_samples * log_bytes_per_sample(len(cfg.params.alpha())) + 64 * 1024, n_samples


def _fmt_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"


def _existing_parent(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_log_space(cfg: RunConfig, folder: Path) -> None:
    """Refuse (ConfigError) a log that would not fit the free space where it is to be written."""
    need, n_samples = estimate_log_bytes(cfg)
    free = shutil.disk_usage(_existing_parent(folder)).free
    if need <= free:
        return
    s = sampling(cfg)
    fit = max(free * 0.5, 0) / max(need, 1) * s["rate_hz"]
    hint = f"--log-rate {fit:.3g}" if fit >= 1e-3 else "a shorter --duration"
    raise ConfigError(
        f"the log needs up to {_fmt_bytes(need)} ({n_samples} samples at "
        f"{s['rate_hz']:g} Hz) but {_existing_parent(folder)} has {_fmt_bytes(free)} "
        f"free: use {hint} (or --out on a larger disk)"
    )


def status_record(rollout: Rollout, t: float) -> dict:
    """The log's ``status`` metadata: how the run ended, when, and its metrics."""
    return {
        "finished": rollout.finished,
        "stopped_by": rollout.stopped_by,
        "t": t,
        "error": rollout.error,
        "diverged": rollout.diverged,
        "reason": rollout.reason,
        "t_diverged": rollout.t_diverged,
        "n_steps": rollout.n_steps,
        "metrics": rollout.metrics,
    }


def _describe(exc: BaseException) -> tuple[str, str]:
    """(stopped_by, one-line message) for an exception that ended a run."""
    if isinstance(exc, KeyboardInterrupt):
        return signame_of(exc), f"stopped by {signame_of(exc)}"
    if isinstance(exc, MemoryError):
        return "MemoryError", "out of memory (MemoryError)"
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "ENOSPC", "no space left on the device (ENOSPC)"
    if isinstance(exc, OSError) and exc.errno == errno.EFBIG:
        return "EFBIG", "the file size limit was reached (EFBIG, ulimit -f)"
    text = f"{type(exc).__name__}: {exc}".splitlines()[0] if str(exc) else type(exc).__name__
    return "error", text


def simulate_logged(
    cfg: RunConfig,
    path: str | Path,
    *,
    model=None,
    xml: str | None = None,
    progress: bool = False,
    stop=None,
    sinks=(),
    background: bool = True,
    sim: Simulation | None = None,
    live=None,
    requested_rate=None,
) -> Rollout:
    """Simulate ``cfg`` with its log written to ``path`` (MCAP, every ``log.rate_hz`` sample):
    metadata ``config`` (the resolved config, flat, plus package versions and ``sampling``),
    the MJCF attached, the 3D scene for Foxglove (``log.scene``: /tf at ``log.scene_rate_hz``,
    /scene, /scene/reference), and a ``status`` record saying how the run ended, with its
    metrics. ``live``: a :class:`umsnn_mj.live.LiveServer` that gets the same samples.

    The log is written on a background thread (``background=False``: in the loop). Whatever
    ends the run (its end, a divergence, ``stop()``, an exception), the log is finished and
    valid; an exception is raised again afterwards, with ``.rollout`` (the steps done) and
    ``.stopped_by`` attached. A ``stop()`` request that comes during the last chunk is
    honoured too: the run is then marked stopped by it, not finished."""
    from umsnn_mj.log import LogWriter
    from umsnn_mj.log.writer import BackgroundWriter

    if model is None or xml is None:
        model, xml = build_model(cfg, return_xml=True)
    sim = sim if sim is not None else Simulation(cfg, model=model)
    meta = {**cfg.to_dict(), "versions": versions(), "sampling": sampling(cfg, requested_rate)}
    writer = LogWriter(
        str(path), n_alpha=len(cfg.params.alpha()), config=meta, attachments={f"{cfg.plant}.xml": xml.encode()}
    )
    scene = None
    if cfg.log.scene:
        from umsnn_mj.log import scene as sc

        scene = sc.SceneStream(model, cfg.plant, rate_hz=cfg.log.scene_rate_hz)
        sc.register(writer, scene)
        sc.write(writer, scene.initial(0.0))
    out = BackgroundWriter(writer) if background else writer
    stride = cfg.log.stride(cfg.sim.control_period)
    try:
        rollout = sim.run(sinks=[log_sink(out, stride, scene=scene, live=live), *sinks], progress=progress, stop=stop)
        rollout = late_stop(sim, rollout, stop)
        if background:
            out.drain()
            if out.error is not None:
                raise out.error
    except BaseException as exc:
        stopped_by, text = _describe(exc)
        rollout = sim.result(stopped_by=stopped_by, error=text)
        try:
            out.finish(status_record(rollout, sim.t))
        except OSError:
            pass  # nothing more can be written; the file holds its whole chunks
        exc.rollout, exc.stopped_by = rollout, stopped_by
        raise
    out.finish(status_record(rollout, sim.t))
    return rollout


# --- stopping on signals ---------------------------------------------------------------------


def late_stop(sim: Simulation, rollout: Rollout, stop) -> Rollout:
    """``rollout``, marked stopped if ``stop()`` asked for it after the loop's last check (a
    signal during the last chunk): the request is never dropped."""
    if stop is None or rollout.stopped_by is not None:
        return rollout
    reason = stop()
    return sim.result(stopped_by=reason) if reason else rollout


def interruptible_sleep(stop, *, slice_s: float = 0.05):
    """A ``sleep(seconds)`` that raises :class:`Interrupted` as soon as ``stop()`` names a
    signal (a paced --live --realtime run then stops within ``slice_s``, not at the end of
    its chunk)."""

    def sleep(seconds: float) -> None:
        end = time.perf_counter() + seconds
        while True:
            reason = stop()
            if reason:
                raise Interrupted(reason)
            left = end - time.perf_counter()
            if left <= 0:
                return
            time.sleep(min(left, slice_s))

    return sleep


class StopFlag:
    """``stop()`` for :meth:`Simulation.run`: the name of the first signal received, or None."""

    def __init__(self):
        self.reason: str | None = None

    def __call__(self) -> str | None:
        return self.reason


@contextlib.contextmanager
def stop_on_signals(signals=("SIGINT", "SIGTERM", "SIGHUP")):
    """While inside, SIGINT/SIGTERM/SIGHUP ask the run to stop after its current chunk (a
    second SIGINT interrupts at once), and SIGXFSZ is ignored so that a file size limit
    is an error the run handles rather than a kill. Yields the :class:`StopFlag`."""
    flag = StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        name = signal.Signals(signum).name
        if flag.reason is None:
            flag.reason = name
        elif name == "SIGINT":
            raise KeyboardInterrupt

    old = {}
    names = [s for s in signals if hasattr(signal, s)]
    for name in names:
        old[name] = signal.signal(getattr(signal, name), handler)
    if hasattr(signal, "SIGXFSZ"):
        old["SIGXFSZ"] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        yield flag
    finally:
        for name, h in old.items():
            signal.signal(getattr(signal, name), h)


# --- the run directory -------------------------------------------------------------------------


def default_run_dir(cfg: RunConfig, root: str | Path = "runs") -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{stamp}-{cfg.plant}-{cfg.preset}"


def _finite(obj):
    """``obj`` with every non-finite float as None (JSON has no NaN or Infinity; a diverged
    run's metrics can hold them)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(json.dumps(_finite(obj), indent=2, sort_keys=True, allow_nan=False) + "\n")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def check_out(run_dir: Path) -> None:
    """Refuse a run directory whose name (or its partial/incomplete twin) is taken."""
    for path, what in (
        (run_dir, "holds a run"),
        (run_dir.with_name(run_dir.name + SUFFIX_INCOMPLETE), "holds an incomplete run"),
        (run_dir.with_name(run_dir.name + SUFFIX_PARTIAL), "exists (a run is writing there, or was killed)"),
    ):
        if path.exists():
            raise ConfigError(f"output directory {path} {what}: choose another --out or remove it")


def _make_dir(partial: Path) -> list[Path]:
    """Create ``partial`` (and its missing parents) and check it can be written; returns the
    folders created, innermost first."""
    created = [p for p in (partial, *partial.parents) if not p.exists()]
    try:
        partial.mkdir(parents=True)
        probe = partial / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        _remove_empty(created)
        raise ConfigError(
            f"cannot create the output directory {partial}: {exc.strerror or exc}; choose another --out"
        ) from None
    return created


def _remove_empty(folders: list[Path]) -> None:
    for p in folders:
        try:
            p.rmdir()
        except OSError:
            pass


def process_age() -> float | None:
    """Seconds since this process started (Linux /proc; None elsewhere)."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def start_live(cfg: RunConfig, model, *, port: int = 8765, realtime: bool = False, stop=None):
    """The LiveServer of a ``--live`` run (its scene posed from the run's model); with
    ``stop``, its pacing sleeps stop as soon as ``stop()`` names a signal."""
    from umsnn_mj.live import LiveServer
    from umsnn_mj.log.scene import SceneStream

    scene = SceneStream(model, cfg.plant, rate_hz=cfg.log.scene_rate_hz) if cfg.log.scene else None
    kw = {"sleep": interruptible_sleep(stop)} if stop is not None else {}
    return LiveServer(port=port, realtime=realtime, scene=scene, n_alpha=len(cfg.params.alpha()), **kw)


def run_to_dir(
    cfg: RunConfig,
    *,
    out: str | Path | None = None,
    progress: bool = True,
    log: bool = True,
    stop=None,
    live: dict | None = None,
    requested_rate=None,
    sinks=(),
) -> tuple[Path, Rollout, dict]:
    """Simulate ``cfg`` into a run directory (see the module docstring); returns
    (dir, rollout, metrics). A run stopped by ``stop()`` returns normally (its dir is
    ``.incomplete``); one stopped by an exception raises :class:`RunStoppedError` (or the
    exception itself, if it is a bug) after its data is kept. ``live``: options of
    :func:`start_live` (port, realtime) to serve the run to Foxglove while it goes.
    ``requested_rate``: the log rate asked for, when :func:`used_log_rate` replaced it (kept
    beside the used one in config.json and the log)."""
    t_start = time.time()
    age = process_age()
    check_steps(cfg)
    run_dir = Path(out) if out is not None else default_run_dir(cfg)
    check_out(run_dir)
    model, xml = build_model(cfg, return_xml=True)  # bad MJCF fails here, before any output
    sim = Simulation(cfg, model=model)
    server = None
    if live is not None:
        if not log:
            raise ConfigError("--live needs the log (the live view serves the logged samples)")
        server = start_live(cfg, model, stop=stop, **live)  # a busy port fails here, before any output
        import sys

        print(f"live: {server.url}  (Foxglove: open a connection to it; {server.app_url()})", file=sys.stderr)
    try:
        return _run_in_dir(
            cfg,
            run_dir,
            model,
            xml,
            sim,
            progress=progress,
            log=log,
            stop=stop,
            live=server,
            t_start=t_start,
            age=age,
            requested_rate=requested_rate,
            sinks=sinks,
        )
    finally:
        if server is not None:
            server.close()


def _run_in_dir(
    cfg, run_dir, model, xml, sim, *, progress, log, stop, live, t_start, age, requested_rate=None, sinks=()
):
    partial = run_dir.with_name(run_dir.name + SUFFIX_PARTIAL)
    created = _make_dir(partial)
    if log:
        try:
            check_log_space(cfg, run_dir)
        except ConfigError:
            _remove_empty(created)
            raise
    error = None
    try:
        stored = cfg.to_dict()
        if requested_rate is not None:
            stored["requested"] = {"log.rate_hz": requested_rate}
        _write_json(partial / "config.json", stored)
        if log:
            rollout = simulate_logged(
                cfg,
                partial / "log.mcap",
                model=model,
                xml=xml,
                progress=progress,
                stop=stop,
                sim=sim,
                live=live,
                requested_rate=requested_rate,
                sinks=sinks,
            )
        else:
            rollout = late_stop(sim, sim.run(progress=progress, stop=stop, sinks=sinks), stop)
    except BaseException as exc:  # noqa: BLE001 - the data is kept, then the error reported
        error = exc
        rollout = getattr(exc, "rollout", None) or sim.result(stopped_by=_describe(exc)[0], error=_describe(exc)[1])
    metrics = rollout.metrics
    final = run_dir if rollout.finished else run_dir.with_name(run_dir.name + SUFFIX_INCOMPLETE)
    notes = []
    for name, obj in (("metrics.json", metrics), ("timing.json", _timing(sim, t_start, age))):
        try:
            _write_json(partial / name, obj)
        except OSError as exc:
            notes.append(f"{name} not written ({exc.strerror or exc})")
    os.replace(partial, final)
    if error is not None:
        stopped_by, text = _describe(error)
        if stopped_by == "error" and not isinstance(error, UmsnnError):
            raise error  # a bug: its traceback, after the data was kept
        last = ""
        if log and (final / "log.mcap").is_file():
            last = f"; the log (whole chunks) is in {final}"
        msg = f"run stopped at t = {sim.t:.4g} s: {text}{last}" + ("; " + "; ".join(notes) if notes else "")
        err = RunStoppedError(msg)
        if stopped_by in SIGNAL_EXIT:
            err.exit_code = SIGNAL_EXIT[stopped_by]
        err.rollout, err.run_dir = rollout, final
        raise err from None
    return final, rollout, metrics


def peak_rss_mb() -> float | None:
    """This process's peak resident memory (VmHWM, Linux /proc; None elsewhere), in MB. Unlike
    ru_maxrss, it is the process's own, not the image of the parent it was forked from."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


def _timing(sim: Simulation, t_start: float, age: float | None) -> dict:
    """Wall-clock figures of this execution (they vary from run to run; nothing else does)."""
    first = sim.first_step_wall
    return {
        "peak_rss_mb": peak_rss_mb(),
        "first_step_after_start_s": (first - t_start + age) if first and age is not None else None,
        "first_step_after_run_to_dir_s": (first - t_start) if first else None,
        "loop_s": sim.loop_seconds,
        "total_s": time.time() - t_start,
        "fast": sim.fast,
        "steps": sim.k,
        "steps_per_s": sim.k / sim.loop_seconds if sim.loop_seconds else None,
    }


def resolve_config(plant: str, preset: str, overrides=(), *, duration=None, seed=None, log_rate=None) -> RunConfig:
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    cfg = get_preset(plant, preset)
    extra = list(overrides)
    if duration is not None:
        extra.append(f"sim.duration={duration}")
    if seed is not None:
        extra.append(f"seed={seed}")
    if log_rate is not None:
        extra.append(f"log.rate_hz={log_rate}")
    return apply_overrides(cfg, extra) if extra else cfg


@contextlib.contextmanager
def _mujoco_warnings_kept():
    """MuJoCo's warnings (e.g. "Nan, Inf or huge value in QVEL") kept from stdout while inside:
    the run's own divergence line says what happened, in one line."""
    import mujoco

    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: None)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(old)


def run_cli(*, plant, preset, overrides, duration, seed, out, progress, video, log_rate=None, live=None) -> int:
    import sys

    from umsnn_mj.errors import DivergenceError
    from umsnn_mj.sim.metrics import claims_table

    cfg = resolve_config(plant, preset, overrides, duration=duration, seed=seed, log_rate=log_rate)
    cfg, requested = used_log_rate(cfg)
    asked = log_rate is not None or any(str(o).startswith("log.rate_hz=") for o in overrides)
    if requested is not None and asked:
        print(
            f"umsnn-mj run: log.rate_hz {requested:g} cannot be kept with a "
            f"{cfg.sim.control_period:g} s control period: the log keeps {cfg.log.rate_hz:g} Hz "
            "(so in config.json, the request beside it)",
            file=sys.stderr,
        )
    with stop_on_signals() as flag, _mujoco_warnings_kept():
        run_dir, rollout, metrics = run_to_dir(
            cfg, out=out, progress=progress, stop=flag, live=live, requested_rate=requested
        )
    rows = claims_table(metrics, cfg.plant)
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(
        f"\n{cfg.plant} / {cfg.preset}: {metrics['n_steps']} control steps, t_end = "
        f"{metrics['t_end']:.3f} s  ->  {run_dir}"
    )
    print(f"  {'claim':<{w0}}  {'paper':<{w1}}  ours")
    for a, b, c in rows:
        print(f"  {a:<{w0}}  {b:<{w1}}  {c}")
    if rollout.stopped_by:
        print(
            f"umsnn-mj run: stopped by {rollout.stopped_by} at t = {rollout.n_steps * cfg.sim.control_period:.4g} s; "
            f"log and metrics up to there in {run_dir}",
            file=sys.stderr,
        )
        return SIGNAL_EXIT.get(rollout.stopped_by, 1)
    if video:
        from umsnn_mj.viz.video import format_render_stats, render_file

        stats = render_file(run_dir / "log.mcap", run_dir / "video.mp4", progress=progress)
        print("  video: " + format_render_stats(stats))
    if rollout.diverged:
        raise DivergenceError(f"run diverged: {rollout.reason} (log kept in {run_dir})")
    return 0
