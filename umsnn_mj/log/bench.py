"""How much a logged control step costs: ``python -m umsnn_mj.log.bench [n_steps]``; and
how long reading a long log back takes (:func:`bench_read`, ``umsnn-mj bench --read [LOG]``).

Every step is 7 messages (one per topic). Measured in this process, on synthetic
smooth signals (sines plus a little noise, so compression sees realistic data),
written in batches of ``batch`` steps as the runner would:

* ``numpy``: this package's writer (numpy-built records, ``backend="numpy"``), lz4 and none;
* ``mcap``: the same bytes through the ``mcap`` package's Writer (``backend="mcap"``);
* ``foxglove``: foxglove-sdk's Rust MCAP writer (``channel.log`` per message), if
  installed, with the same schemas, payloads, metadata and attachment.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

from umsnn_mj.log import proto
from umsnn_mj.log.reader import read_log
from umsnn_mj.log.schema import TOPICS
from umsnn_mj.log.writer import LogWriter, to_json

N_ALPHA = 5
_CONFIG = {"plant": "manipulator", "preset": "bench", "seed": 0, "dt": 1e-3}
_ATTACH = {"manipulator.xml": b"<mujoco model='bench'/>" * 40}


def synthetic_steps(n_steps: int, *, n_alpha: int = N_ALPHA, seed: int = 0, dt: float = 1e-3):
    """``t`` and ``data[topic][field]`` for ``n_steps`` steps of smooth synthetic signals."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * dt
    data = {}
    for i, topic in enumerate(TOPICS):
        data[topic] = {}
        for j, f in enumerate(proto.topic_fields(topic, n_alpha)):
            k = f.size if f.repeated else 1
            phase = rng.uniform(0, 2 * np.pi, k)
            x = np.sin((0.1 + 0.3 * i + j) * t[:, None] + phase) + 1e-3 * rng.standard_normal((n_steps, k))
            data[topic][f.name] = x if f.repeated else x[:, 0]
    return t, data


def _batches(t, data, batch):
    for a in range(0, len(t), batch):
        yield t[a : a + batch], {tp: {k: v[a : a + batch] for k, v in d.items()} for tp, d in data.items()}


def _time_writer(path, t, data, batch, **kw) -> float:
    start = time.perf_counter()
    with LogWriter(path, n_alpha=N_ALPHA, config=_CONFIG, attachments=_ATTACH, **kw) as w:
        for tb, db in _batches(t, data, batch):
            w.write_steps(tb, db)
        w.finish({"diverged": False})
    return time.perf_counter() - start


def _time_encode(path, t, data, batch, backend) -> float:
    """Encoding alone (no container, no I/O) of the same batches."""
    w = LogWriter(path, n_alpha=N_ALPHA, config=_CONFIG, backend=backend)
    try:
        total = 0.0
        for tb, db in _batches(t, data, batch):
            start = time.perf_counter()
            tb, lt, values = w._validate(tb, db)
            topics = tuple(values)
            if backend == "numpy":
                w._encode_records(topics, tb, lt, values)
            else:
                w._encode_messages(topics, tb, values)
            total += time.perf_counter() - start
    finally:
        w.close()
    return total


def _time_foxglove(path, t, data, batch):
    """(encode s, encode+write s) through foxglove-sdk, or None when it is not installed."""
    try:
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions
    except ImportError:
        return None
    codecs = {tp: proto.TopicCodec(tp, N_ALPHA) for tp in TOPICS}
    start = time.perf_counter()
    encode = 0.0
    ctx = foxglove.Context()
    opts = MCAPWriteOptions(compression=MCAPCompression.Lz4, compression_threads=0)
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx, writer_options=opts)
    logs = [
        foxglove.Channel(
            tp,
            message_encoding="protobuf",
            context=ctx,
            schema=foxglove.Schema(
                name=proto.message_name(tp), encoding="protobuf", data=proto.file_descriptor_set(tp)
            ),
        ).base.log
        for tp in TOPICS
    ]
    writer.write_metadata("config", {"json": to_json(_CONFIG, what="config")})
    for name, blob in _ATTACH.items():
        writer.attach(log_time=0, create_time=0, name=name, media_type="application/xml", data=blob)
    for tb, db in _batches(t, data, batch):
        e0 = time.perf_counter()
        lts = np.rint(tb * 1e9).astype(np.int64).tolist()
        msgs = []
        for tp in TOPICS:
            buf, s = codecs[tp].encode(tb, db[tp]).tobytes(), codecs[tp].size
            msgs.append([buf[i * s : (i + 1) * s] for i in range(len(tb))])
        encode += time.perf_counter() - e0
        items = list(zip(logs, msgs))
        for i, lt in enumerate(lts):
            for log, m in items:
                log(m[i], lt, None)
    writer.write_metadata("status", {"json": '{"finished": true}'})
    writer.close()
    return encode, time.perf_counter() - start


def bench_log_writer(
    n_steps: int = 60000, *, batch: int = 1000, alternatives: bool = True, verbose: bool = True
) -> dict:
    """Microseconds per control step (all 7 topics) for encode and for encode+write.

    Returns ``{"n_steps", "batch", "<option>_encode_us", "<option>_total_us",
    "<option>_bytes", "read_us"}`` for options numpy_lz4, numpy_none and (with
    ``alternatives``) mcap and foxglove (if installed).
    """
    t, data = synthetic_steps(n_steps)
    out: dict = {"n_steps": n_steps, "batch": batch}
    us = 1e6 / n_steps
    with tempfile.TemporaryDirectory() as tmp:

        def p(name):
            return os.path.join(tmp, name + ".mcap")

        _time_writer(
            p("warm"), t[:2000], {k: {f: v[:2000] for f, v in d.items()} for k, d in data.items()}, batch
        )  # first-call costs (imports, dtype caches) out of the figures
        enc = _time_encode(p("enc"), t, data, batch, "numpy") * us
        for comp, name in (("lz4", "numpy_lz4"), ("", "numpy_none")):
            out[f"{name}_encode_us"] = enc
            out[f"{name}_total_us"] = _time_writer(p(name), t, data, batch, compression=comp) * us
            out[f"{name}_bytes"] = os.path.getsize(p(name))
        start = time.perf_counter()
        read_log(p("numpy_lz4"))
        out["read_us"] = (time.perf_counter() - start) * us
        if alternatives:
            out["mcap_encode_us"] = _time_encode(p("enc2"), t, data, batch, "mcap") * us
            out["mcap_total_us"] = _time_writer(p("mcap"), t, data, batch, compression="lz4", backend="mcap") * us
            out["mcap_bytes"] = os.path.getsize(p("mcap"))
            out["mcap_same_bytes"] = open(p("mcap"), "rb").read() == open(p("numpy_lz4"), "rb").read()
            fox = _time_foxglove(p("foxglove"), t, data, batch)
            if fox is not None:
                out["foxglove_encode_us"], out["foxglove_total_us"] = fox[0] * us, fox[1] * us
                out["foxglove_bytes"] = os.path.getsize(p("foxglove"))
    if verbose:
        print(f"log writer, {n_steps} steps x 7 topics, batches of {batch} steps (us per step)")
        print(f"  {'option':<12}{'encode':>9}{'total':>9}{'MB':>8}")
        for name in ("numpy_lz4", "numpy_none", "mcap", "foxglove"):
            if f"{name}_total_us" in out:
                print(
                    f"  {name:<12}{out[f'{name}_encode_us']:9.2f}{out[f'{name}_total_us']:9.2f}"
                    f"{out[f'{name}_bytes'] / 1e6:8.1f}"
                )
        print(f"  read_log (numpy_lz4 file): {out['read_us']:.2f} us per step")
        if "mcap_same_bytes" in out:
            print(f"  numpy and mcap backends wrote identical bytes: {out['mcap_same_bytes']}")
    return out


if __name__ == "__main__":
    bench_log_writer(int(sys.argv[1]) if len(sys.argv) > 1 else 60000)


# ---------------------------------------------------------------------------- reading back

_CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
what, args = sys.argv[1], json.loads(sys.argv[2])
out = {}
if what == "plot":
    from umsnn_mj.viz.figures import plot_files
    plot_files([args["log"]], args["out"], formats=("png",))
elif what == "render":
    from umsnn_mj.viz.video import render_file
    s = render_file(args["log"], args["out"], progress=False, **args["kw"])
    out = {k: s[k] for k in ("frames", "first_frame_seconds", "render_fps")}
elif what == "info":
    from umsnn_mj.log.info import log_info
    out = {"info_seconds": log_info(args["log"])["seconds"]}
out["call_seconds"] = time.perf_counter() - t0
try:  # this process image's own peak (ru_maxrss can carry the parent's from before exec)
    with open("/proc/self/status") as f:
        hwm = next(int(x.split()[1]) for x in f if x.startswith("VmHWM:"))
except (OSError, StopIteration):
    hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
out["peak_rss_mb"] = hwm / 1024
print("BENCH " + json.dumps(out))
"""


def _child(what: str, args: dict) -> dict:
    """Run one measurement in a fresh Python (its own peak RSS); its figures plus the
    process's wall time (start-up and imports included)."""
    import json
    import subprocess

    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, what, json.dumps(args)], capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - t0
    line = next((x for x in proc.stdout.splitlines() if x.startswith("BENCH ")), None)
    if proc.returncode or line is None:
        from umsnn_mj.errors import UmsnnError

        err = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise UmsnnError(f"bench --read {what}: the measurement failed: {err}")
    out = json.loads(line[6:])
    out["wall_seconds"] = wall
    return out


def bench_read(log_path=None, *, verbose: bool = True) -> dict:
    """Time reading a long log back: plot, a 60 s render window, an hour at speed 60, info.

    Each in a fresh Python process, so its peak RSS is its own. Without ``log_path``
    the 1 h default arm run is made first (``umsnn-mj run manipulator --duration
    3600``: minutes, about 1.5 GB) in a temporary folder, removed afterwards. The
    render window is ``--start 3000 --end 3060`` (a shorter log: its first minute);
    the fast render is the whole log at ``--speed 60``.
    """
    import shutil

    from umsnn_mj.log.reader import open_log

    tmp = tempfile.mkdtemp(prefix="umsnn-bench-read-")
    try:
        if log_path is None:
            import subprocess

            run = os.path.join(tmp, "hour")
            subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "umsnn_mj.cli",
                    "run",
                    "manipulator",
                    "--duration",
                    "3600",
                    "--no-progress",
                    "--out",
                    run,
                ],
                check=True,
                capture_output=True,
            )
            log_path = os.path.join(run, "log.mcap")
        log_path = os.fspath(log_path)
        with open_log(log_path) as lf:
            span = lf.time_range()
        if span is None:
            from umsnn_mj.errors import LogError

            raise LogError(f"{log_path}: no samples to read back")
        t1 = span[1]
        window = (3000.0, 3060.0) if t1 >= 3060 else (span[0], min(t1, span[0] + 60.0))
        out = {"log": log_path, "bytes": os.path.getsize(log_path), "duration": t1 - span[0], "window": window}
        out["info"] = _child("info", {"log": log_path})
        out["plot"] = _child("plot", {"log": log_path, "out": os.path.join(tmp, "figures")})
        out["render_window"] = _child(
            "render",
            {"log": log_path, "out": os.path.join(tmp, "window.mp4"), "kw": {"start": window[0], "end": window[1]}},
        )
        out["render_speed60"] = _child(
            "render", {"log": log_path, "out": os.path.join(tmp, "fast.mp4"), "kw": {"speed": 60.0}}
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if verbose:
        print(format_bench_read(out))
    return out


def format_bench_read(r: dict) -> str:
    """The figures of :func:`bench_read`, one line each."""
    a, b = r["window"]
    i, p, w, f = r["info"], r["plot"], r["render_window"], r["render_speed60"]
    lines = [
        (
            f"reading back {r['log']} ({r['bytes'] / 1e9:.2f} GB, {r['duration']:.0f} s simulated); "
            "each in a fresh process (wall: start-up and imports included)"
        ),
        (
            f"  info                 {i['info_seconds']:.2f} s reading (wall {i['wall_seconds']:.2f} s), "
            f"peak RSS {i['peak_rss_mb']:.0f} MB"
        ),
        (
            f"  plot                 {p['call_seconds']:.1f} s (wall {p['wall_seconds']:.1f} s), "
            f"peak RSS {p['peak_rss_mb']:.0f} MB"
        ),
        (
            f"  render {a:g}-{b:g} s  first frame {w['first_frame_seconds']:.2f} s, {w['frames']} frames "
            f"in {w['call_seconds']:.1f} s ({w['render_fps']:.0f} fps), peak RSS {w['peak_rss_mb']:.0f} MB"
        ),
        (
            f"  render --speed 60    {f['frames']} frames ({(f['frames'] - 1) / 30:.0f} s of video at 30 fps) "
            f"in {f['call_seconds']:.1f} s, first frame {f['first_frame_seconds']:.2f} s, "
            f"peak RSS {f['peak_rss_mb']:.0f} MB"
        ),
    ]
    return "\n".join(lines)
