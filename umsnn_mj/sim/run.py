"""``umsnn-mj run``: one closed-loop run written to a run directory.

runs/<timestamp>-<plant>-<preset>/ holds log.mcap (every control step), config.json
(the resolved config) and metrics.json. The directory is built as ``<name>.partial``
and renamed when complete, so a killed run never looks like a finished one.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
from pathlib import Path

import numpy as np

from umsnn_mj.errors import ConfigError
from umsnn_mj.sim.config import RunConfig
from umsnn_mj.sim.metrics import cart_cycle, compute_metrics
from umsnn_mj.sim.runner import Rollout, build_model, simulate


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
    s = r.config.sim
    cycle = cart_cycle(r.config.reference) if r.config.plant == "vibro-cart" else None
    return compute_metrics(r.topics, plant=r.config.plant, settle_time=s.settle_time, band=s.band,
                           diverged=r.diverged, t_diverged=r.t_diverged, cycle=cycle)


def log_sink(writer):
    """A runner sink that hands recorded chunks to a LogWriter (t goes separately)."""

    def sink(chunk):
        writer.write_steps(chunk["/state"]["t"],
                           {tp: {k: v for k, v in d.items() if k != "t"} for tp, d in chunk.items()})

    return sink


def default_run_dir(cfg: RunConfig, root: str | Path = "runs") -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{stamp}-{cfg.plant}-{cfg.preset}"


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")
    os.replace(tmp, path)


def simulate_logged(cfg: RunConfig, path: str | Path, *, model=None, xml: str | None = None,
                    progress: bool = False) -> Rollout:
    """Simulate ``cfg`` with every control step written to the MCAP log at ``path``:
    metadata ``config`` (the resolved config, flat, plus package versions), the MJCF
    attached, and a ``status`` record saying how the run ended."""
    from umsnn_mj.log import LogWriter

    if model is None or xml is None:
        model, xml = build_model(cfg, return_xml=True)
    meta = {**cfg.to_dict(), "versions": versions()}  # flat: RunLog.config["plant"], ["preset"], ...
    with LogWriter(str(path), n_alpha=len(cfg.params.alpha()), config=meta,
                   attachments={f"{cfg.plant}.xml": xml.encode()}) as writer:
        rollout = simulate(cfg, progress=progress, model=model, sink=log_sink(writer))
        writer.finish({"diverged": rollout.diverged, "reason": rollout.reason,
                       "t_diverged": rollout.t_diverged, "n_steps": rollout.n_steps})
    return rollout


def run_to_dir(cfg: RunConfig, *, out: str | Path | None = None, progress: bool = True,
               log: bool = True) -> tuple[Path, Rollout, dict]:
    """Simulate ``cfg`` and write the run directory; returns (dir, rollout, metrics)."""
    run_dir = Path(out) if out is not None else default_run_dir(cfg)
    if run_dir.exists():
        raise ConfigError(f"output directory {run_dir} exists: choose another --out")
    model, xml = build_model(cfg, return_xml=True)  # bad MJCF fails here, before any output
    partial = run_dir.with_name(run_dir.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    _write_json(partial / "config.json", cfg.to_dict())
    if log:
        rollout = simulate_logged(cfg, partial / "log.mcap", model=model, xml=xml, progress=progress)
    else:
        rollout = simulate(cfg, progress=progress, model=model)
    metrics = rollout_metrics(rollout)
    metrics["reason"] = rollout.reason
    _write_json(partial / "metrics.json", metrics)
    os.replace(partial, run_dir)
    return run_dir, rollout, metrics


def resolve_config(plant: str, preset: str, overrides=(), *, duration=None, seed=None) -> RunConfig:
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    cfg = get_preset(plant, preset)
    extra = list(overrides)
    if duration is not None:
        extra.append(f"sim.duration={duration}")
    if seed is not None:
        extra.append(f"seed={seed}")
    return apply_overrides(cfg, extra) if extra else cfg


def run_cli(*, plant, preset, overrides, duration, seed, out, progress, video) -> int:
    from umsnn_mj.errors import DivergenceError
    from umsnn_mj.sim.metrics import claims_table

    cfg = resolve_config(plant, preset, overrides, duration=duration, seed=seed)
    run_dir, rollout, metrics = run_to_dir(cfg, out=out, progress=progress)
    rows = claims_table(metrics, cfg.plant)
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    print(f"\n{cfg.plant} / {cfg.preset}: {metrics['n_steps']} control steps, t_end = "
          f"{metrics['t_end']:.3f} s  ->  {run_dir}")
    print(f"  {'claim':<{w0}}  {'paper':<{w1}}  ours")
    for a, b, c in rows:
        print(f"  {a:<{w0}}  {b:<{w1}}  {c}")
    if video:
        from umsnn_mj.viz.video import format_render_stats, render_file

        stats = render_file(run_dir / "log.mcap", run_dir / "video.mp4", progress=progress)
        print("  video: " + format_render_stats(stats))
    if rollout.diverged:
        raise DivergenceError(f"run diverged: {rollout.reason} (log kept in {run_dir})")
    return 0
