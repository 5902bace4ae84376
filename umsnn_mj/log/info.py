"""What a run log holds, at a glance: ``umsnn-mj info LOG`` (:func:`log_info`, :func:`format_info`).

Everything comes from the file's summary section (statistics: message counts and
time range) and its ``config`` and ``status`` metadata, found through the
summary's indexes, so the answer takes the same few reads whatever the file's
size. A file without a summary (a killed run's ``.partial``, a file cut short) is
scanned front to back to count its messages, and the answer says so.
"""

from __future__ import annotations

import os
import time

from umsnn_mj.log.reader import open_log


def _flat(d, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def config_changes(config: dict) -> tuple[dict, str | None]:
    """``{key: (value, default)}`` of the config keys that differ from its preset's defaults.

    Only the preset's own keys are compared (what the run records beside them, such as
    ``versions`` and ``sampling``, is not config). Returns ``({}, reason)`` when the defaults
    cannot be built (unknown plant or preset).
    """
    plant, preset = config.get("plant"), config.get("preset") or "default"
    try:
        from umsnn_mj.sim.presets import get_preset

        defaults = _flat(get_preset(str(plant), str(preset)).to_dict())
    except Exception as exc:  # noqa: BLE001 - a foreign or older config: report, do not fail
        return {}, f"no defaults for plant {plant!r} preset {preset!r} ({type(exc).__name__})"
    mine = _flat(config)
    out = {}
    for key in sorted(defaults):
        a, b = mine.get(key, "(absent)"), defaults[key]
        if a != b:
            out[key] = (a, b)
    return out, None


def _ended(status: dict, complete: bool) -> str:
    if not status:
        return "no status record: the run was killed or is still running" if not complete else "no status record"
    t = status.get("t")
    at = f" at t = {t:.3f} s" if isinstance(t, (int, float)) else ""
    steps = f", {status['n_steps']} control steps" if isinstance(status.get("n_steps"), int) else ""
    if status.get("diverged"):
        td = status.get("t_diverged")
        when = f" at t = {td:.3f} s" if isinstance(td, (int, float)) else at
        why = f" ({status['reason']})" if status.get("reason") else ""
        return f"diverged{when}{why}{steps}"
    if status.get("stopped_by"):
        return f"stopped by {status['stopped_by']}{at}{steps}"
    if status.get("error"):
        return f"stopped on an error{at}: {status['error']}"
    if status.get("finished"):
        return f"finished{at}{steps}"
    return f"not finished{at}{steps}"


def log_info(path) -> dict:
    """The facts :func:`format_info` prints, as a dict (``seconds``: the time it took)."""
    t0 = time.perf_counter()
    with open_log(path) as lf:
        counts = lf.message_counts()
        scanned = counts is None
        if scanned:
            counts = lf.count_messages()
        span = lf.time_range()
        config, status = lf.config, lf.status
        complete = lf.complete
    n_state = counts.get("/state", 0)
    duration = (span[1] - span[0]) if span else 0.0
    rate = config.get("log", {}).get("rate_hz") if isinstance(config.get("log"), dict) else None
    measured = (n_state - 1) / duration if duration > 0 and n_state > 1 else None
    changes, why = config_changes(config) if config else ({}, "no config in the log")
    metrics = status.get("metrics") if isinstance(status.get("metrics"), dict) else {}
    headline = []
    if metrics and config.get("plant"):
        try:
            from umsnn_mj.sim.metrics import claims_table

            headline = [(claim, ours) for claim, _, ours in claims_table(metrics, str(config["plant"]))]
        except Exception:  # noqa: BLE001 - metrics of another version: show them raw
            headline = [(k, f"{v:.4g}" if isinstance(v, float) else str(v)) for k, v in sorted(metrics.items())]
    return {
        "path": os.fspath(path),
        "bytes": os.path.getsize(path),
        "plant": config.get("plant"),
        "preset": config.get("preset"),
        "law": config.get("law"),
        "complete": complete,
        "scanned": scanned,
        "span": span,
        "duration": duration,
        "rate_hz": rate,
        "measured_rate_hz": measured,
        "counts": counts,
        "ended": _ended(status, complete),
        "status": status,
        "headline": headline,
        "changes": changes,
        "changes_note": why,
        "seconds": time.perf_counter() - t0,
    }


def _v(x) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def format_info(info: dict) -> str:
    """A few lines: what, how long, how it ended, what it holds, headline metrics, changed config."""
    how = (
        "read from its summary"
        if not info["scanned"]
        else "no summary (cut short: a killed run?): counted by scanning the whole file"
    )
    head = f"{info['path']}: {info['plant'] or '?'}, preset {info['preset'] or '?'}"
    if info.get("law"):
        head += f", law {info['law']}"
    lines = [f"{head}; {info['bytes'] / 1e6:.1f} MB, {how}"]
    if info["span"]:
        a, b = info["span"]
        rate = f"{info['rate_hz']:g} Hz" if isinstance(info["rate_hz"], (int, float)) else "?"
        if info["measured_rate_hz"]:
            rate += f" ({info['measured_rate_hz']:.4g} samples/s on /state)"
        lines.append(f"  duration  {info['duration']:.3f} s (t = {a:.3f} to {b:.3f} s), log rate {rate}")
    else:
        lines.append("  duration  no samples")
    lines.append(f"  ended     {info['ended']}")
    lines.append("  topics    " + ", ".join(f"{tp} {n}" for tp, n in info["counts"].items()))
    if info["headline"]:
        lines.append("  metrics   " + "; ".join(f"{k}: {v}" for k, v in info["headline"]))
    if info["changes"]:
        lines.append(
            "  config    differs from the preset's defaults: "
            + ", ".join(f"{k} = {_v(a)} (default {_v(b)})" for k, (a, b) in info["changes"].items())
        )
    elif info["changes_note"]:
        lines.append(f"  config    {info['changes_note']}")
    else:
        lines.append("  config    the preset's defaults")
    return "\n".join(lines)
