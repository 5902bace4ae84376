"""Runs of any length: the streaming loop, online metrics, log rate, stops that leave valid logs.

The subprocess tests run the real CLI and signal it, or limit its file size, as a user's
shell or a full disk would.
"""

import json
import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from umsnn_mj.cli import main
from umsnn_mj.errors import ConfigError
from umsnn_mj.log import read_log
from umsnn_mj.sim import runner
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.metrics import cart_cycle, compute_metrics
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.reference import cart_reference, manipulator_reference, reference_stream
from umsnn_mj.sim.run import RunStoppedError, estimate_log_bytes, run_to_dir, simulate_logged, status_record
from umsnn_mj.sim.runner import Simulation, simulate


def cfg_of(plant, *extra, preset="default"):
    return apply_overrides(get_preset(plant, preset), list(extra))


# --- the reference, chunk by chunk -----------------------------------------------------------


@pytest.mark.parametrize(
    "plant,extra",
    [
        ("manipulator", ["sim.duration=30"]),
        (
            "manipulator",
            ["sim.duration=5", "params.gravity=printed", "reference.ramp=0", "reference.q2d_friction=false"],
        ),
        ("vibro-cart", ["sim.duration=6.6"]),
        ("vibro-cart", ["sim.duration=2", "reference.x_d_disturbance=true", "params.fv_cart=0.01"]),
    ],
)
def test_reference_stream_is_the_whole_run_bit_for_bit(plant, extra):
    cfg = cfg_of(plant, *extra)
    dt = cfg.sim.control_period
    n = int(round(cfg.sim.duration / dt))
    t = np.arange(n + 1) * dt  # the grid the whole-run functions were called on
    whole = (manipulator_reference if plant == "manipulator" else cart_reference)(t, cfg.q0, cfg.reference, cfg.params)
    want = np.column_stack((whole.q_d, whole.qdot_d, whole.qddot_d))[:n]
    stream, rng, parts, k = reference_stream(cfg), np.random.default_rng(1), [], 0
    while k < n:  # chunks of random sizes, some of one row
        m = min(n - k, int(rng.choice([1, 2, 97, 4096, 20011])))
        parts.append(stream.next(m))
        k += m
    np.testing.assert_array_equal(np.concatenate(parts), want)


def test_reference_sample_serves_rows_in_order():
    cfg = cfg_of("manipulator", "sim.duration=3")
    rows = reference_stream(cfg).next(3000)
    s = reference_stream(cfg, block=64)
    np.testing.assert_array_equal(np.array([s.sample(k) for k in range(3000)]), rows)
    with pytest.raises(ValueError, match="out of order"):
        s.sample(5000)


# --- the loop: chunking changes nothing; online metrics are the offline ones --------------------


@pytest.mark.parametrize("fast", [True, False])
def test_chunk_boundaries_change_nothing(monkeypatch, fast):
    cfg = cfg_of("manipulator", "sim.duration=0.8")
    a = simulate(cfg, keep=True, fast=fast)
    monkeypatch.setattr(runner, "CHUNK_STEPS", 37)
    b = simulate(cfg, keep=True, fast=fast)
    for topic in a.topics:
        for k, v in a.topics[topic].items():
            np.testing.assert_array_equal(v, b.topics[topic][k], err_msg=f"{topic} {k}")
    assert a.metrics == b.metrics


@pytest.mark.parametrize(
    "plant,preset",
    [
        ("manipulator", "default"),
        ("manipulator", "paper-literal"),
        ("vibro-cart", "default"),
        ("vibro-cart", "paper-literal"),
    ],
)
@pytest.mark.slow
def test_online_metrics_equal_offline(plant, preset):
    cfg = get_preset(plant, preset)
    r = simulate(cfg, keep=True)
    s = cfg.sim
    off = compute_metrics(
        r.topics,
        plant=plant,
        settle_time=s.settle_time,
        band=s.band,
        diverged=r.diverged,
        t_diverged=r.t_diverged,
        tau_alarm=s.tau_alarm,
        cycle=cart_cycle(cfg.reference) if plant == "vibro-cart" else None,
    )
    on = {k: v for k, v in r.metrics.items() if k != "reason"}
    assert on.keys() == off.keys()
    for k, v in off.items():
        if isinstance(v, float):
            # the same sums in another order (per chunk): agreement to rounding
            assert on[k] == pytest.approx(v, rel=1e-12, abs=1e-300), k
        else:
            assert on[k] == v, k


def test_memory_of_a_run_does_not_grow_with_duration():
    """What the loop allocates is one chunk: the buffer's size is fixed by the chunk."""
    short, long_ = (Simulation(cfg_of("manipulator", f"sim.duration={d}")) for d in (10, 3.6e6))
    assert short.buf.shape == long_.buf.shape == (runner.CHUNK_STEPS, short.width)
    assert long_.n == 3_600_000_000  # built without sizing anything to it


# --- the log: its rate, exact samples, same bytes ------------------------------------------------


@pytest.mark.parametrize("plant,stride", [("manipulator", 1), ("vibro-cart", 50)])
def test_default_log_rate_is_1khz_of_exact_samples(tmp_path, plant, stride):
    cfg = cfg_of(plant, "sim.duration=0.3")
    r = simulate(cfg, keep=True)
    simulate_logged(cfg, tmp_path / "log.mcap")
    log = read_log(tmp_path / "log.mcap")
    assert log.config["sampling"]["stride"] == stride and log.config["sampling"]["rate_hz"] == pytest.approx(1000)
    for topic in r.topics:
        for k, v in r.topics[topic].items():
            np.testing.assert_array_equal(log.topics[topic][k], v[::stride], err_msg=f"{topic} {k}")
    # the status record carries the metrics of every step, not of the samples
    assert log.status["metrics"]["n_steps"] == r.n_steps == len(r.t)
    assert log.status["finished"] is True and log.status["stopped_by"] is None


@pytest.mark.parametrize("rate", ["full", "1000", "7"])
def test_same_config_same_log_bytes(tmp_path, rate):
    cfg = cfg_of("vibro-cart", "sim.duration=0.2", f"log.rate_hz={rate}")
    paths = [tmp_path / f"{i}.mcap" for i in range(3)]
    simulate_logged(cfg, paths[0])
    simulate_logged(cfg, paths[1])
    simulate_logged(cfg, paths[2], background=False)  # the writer thread changes no byte
    data = [p.read_bytes() for p in paths]
    assert data[0] == data[1] == data[2]
    n = len(read_log(paths[0])["/state"]["t"])
    assert n == {"full": 10_000, "1000": 200, "7": 2}[rate]  # stride 7143 at 50 kHz: k = 0, 7143


def test_log_rate_is_validated():
    with pytest.raises(ConfigError, match="log.rate_hz"):
        cfg_of("manipulator", "log.rate_hz=0")
    with pytest.raises(ConfigError, match="full"):
        cfg_of("manipulator", "log.rate_hz=fast")


# --- every stop leaves a valid log ----------------------------------------------------------------


def _cli(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "umsnn_mj.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw
    )


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_signal_stops_cleanly_with_valid_log(tmp_path, sig, code):
    out = tmp_path / "run"
    # 100 Hz: the first MCAP chunk (1 MB of messages, ~24 s simulated) reaches the file early,
    # which tells the test the run is under way, however loaded the machine is
    p = _cli("run", "manipulator", "--duration", "2000", "--log-rate", "100", "--no-progress", "--out", str(out))
    partial = tmp_path / "run.partial" / "log.mcap.partial"
    deadline = time.time() + 60
    while time.time() < deadline and not (partial.exists() and partial.stat().st_size > 200_000):
        time.sleep(0.02)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and signal.Signals(sig).name in lines[0]
    done = tmp_path / "run.incomplete"
    assert done.is_dir() and not out.exists() and not (tmp_path / "run.partial").exists()
    log = read_log(done / "log.mcap")
    st = log.status
    assert log.complete and st["finished"] is False and st["stopped_by"] == signal.Signals(sig).name
    assert 20.0 <= st["t"] < 2000.0  # s simulated before the signal (whole chunks of 10 s)
    # every sample up to where it stopped is in the log (100 Hz: every 10th step), and the
    # metrics cover every step
    n = round(st["t"] / 1e-3)
    assert len(log["/state"]["t"]) == -(-n // 10)
    np.testing.assert_array_equal(log["/state"]["t"], np.arange(0, n, 10) * 1e-3)
    metrics = json.loads((done / "metrics.json").read_text())
    assert metrics == st["metrics"] and metrics["n_steps"] == n


@pytest.mark.slow
def test_a_long_run_stopped_keeps_every_simulated_second(tmp_path):
    """--duration 1e7 at 1 Hz (the rate that fits a disk): stopped, it holds every second."""
    import re
    import threading

    out = tmp_path / "long"
    p = _cli("run", "manipulator", "--duration", "1e7", "--log-rate", "1", "--out", str(out))
    seen, text = threading.Event(), []

    def watch():  # the progress bar on stderr says when the first chunks are done
        buf = ""
        while ch := p.stderr.read(1):
            buf += ch
            if re.search(r"\b[2-9]\d(\.\d)?k/|\b\d{3}(\.\d)?k/|\b\d+(\.\d+)?M/", buf):  # >= 20k steps
                seen.set()
        text.append(buf)

    th = threading.Thread(target=watch)
    th.start()
    assert seen.wait(90)  # >= 20k steps (20 s simulated); into a pipe the bar prints every 30 s
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=60)
    th.join(timeout=10)
    assert p.returncode == 143, text
    log = read_log(tmp_path / "long.incomplete" / "log.mcap")
    t = log.status["t"]
    assert t >= 10.0 and log.complete
    np.testing.assert_array_equal(log["/state"]["t"], np.arange(int(round(t))) * 1.0)


def test_rerun_never_deletes_an_incomplete_run(tmp_path, capsys):
    out = tmp_path / "run"
    (tmp_path / "run.incomplete").mkdir()
    (tmp_path / "run.incomplete" / "log.mcap").write_bytes(b"precious")
    capsys.readouterr()
    assert main(["run", "manipulator", "--duration", "0.1", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "incomplete" in err[0] and "--out" in err[0]
    assert (tmp_path / "run.incomplete" / "log.mcap").read_bytes() == b"precious"
    assert not out.exists() and not (tmp_path / "run.partial").exists()


def test_exception_inside_the_loop_keeps_the_log_valid(tmp_path):
    cfg = cfg_of("manipulator", "sim.duration=50")  # 5 chunks of 10k steps
    calls = []

    def failing(chunk):
        calls.append(chunk.k1)
        if len(calls) == 3:
            raise MemoryError

    with pytest.raises(MemoryError) as e:
        simulate_logged(cfg, tmp_path / "log.mcap", sinks=[failing])
    assert e.value.stopped_by == "MemoryError"
    log = read_log(tmp_path / "log.mcap")
    assert log.complete and log.status["finished"] is False and log.status["stopped_by"] == "MemoryError"
    assert log.status["metrics"]["n_steps"] == calls[-1] == 30_000
    assert len(log["/state"]["t"]) == 30_000  # the log sink ran before the failing one


def test_run_to_dir_reports_an_error_in_one_line_and_keeps_the_data(tmp_path, monkeypatch):
    original = Simulation._account

    def account(self, chunk):
        if chunk.k0 >= 20_000:
            raise MemoryError
        original(self, chunk)

    monkeypatch.setattr(Simulation, "_account", account)
    with pytest.raises(RunStoppedError) as e:
        run_to_dir(cfg_of("manipulator", "sim.duration=50"), out=tmp_path / "r", progress=False)
    assert "MemoryError" in str(e.value) and "\n" not in str(e.value)
    done = tmp_path / "r.incomplete"
    log = read_log(done / "log.mcap")
    assert log.status["stopped_by"] == "MemoryError" and len(log["/state"]["t"]) == 20_000
    assert json.loads((done / "metrics.json").read_text())["n_steps"] == 20_000


def test_status_record_is_json():
    cfg = cfg_of("manipulator", "sim.duration=0.01")
    r = simulate(cfg)
    st = status_record(r, 0.01)
    assert st["finished"] and st["metrics"]["n_steps"] == 10
    json.dumps(st, allow_nan=False)


# --- resources are input too ----------------------------------------------------------------------


def test_output_that_cannot_be_created_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out in (blocker / "run", "/proc/umsnn-run"):
        capsys.readouterr()
        assert main(["run", "manipulator", "--duration", "0.1", "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot create the output directory" in err[0], err


def test_a_log_larger_than_the_disk_is_refused_with_the_estimate(tmp_path, capsys):
    need, n = estimate_log_bytes(cfg_of("manipulator", "sim.duration=1e7"))
    assert n == 10**10 and need > 1e12  # bytes: terabytes at 1 kHz
    assert main(["run", "manipulator", "--duration", "1e7", "--out", str(tmp_path / "big"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs up to" in err[0] and "TB" in err[0] and "--log-rate" in err[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_file_size_limit_stops_cleanly_with_data_so_far(tmp_path):
    """RLIMIT_FSIZE (ulimit -f) of 4 MB against a 60 s full-rate log (~25 MB)."""
    limit = 4 * 1024 * 1024

    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out = tmp_path / "run"
    p = _cli(
        "run",
        "manipulator",
        "--duration",
        "60",
        "--log-rate",
        "full",
        "--no-progress",
        "--out",
        str(out),
        preexec_fn=set_limit,
    )
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "file size limit" in lines[0], lines
    done = tmp_path / "run.incomplete"
    log = read_log(done / "log.mcap")
    assert os.path.getsize(done / "log.mcap") <= limit
    assert log.complete and log.status["stopped_by"] == "EFBIG"  # cut back, then summarised
    n = len(log["/state"]["t"])
    assert n > 1000 and np.array_equal(log["/state"]["t"], np.arange(n) * 1e-3)
    assert json.loads((done / "metrics.json").read_text())["n_steps"] >= n


def _tmpfs(path, size: str) -> bool:
    path.mkdir()
    try:
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


@pytest.mark.slow
def test_full_disk_stops_cleanly_with_data_so_far(tmp_path):
    """A real full disk: a small tmpfs that a filler file fills while the run is going."""
    disk = tmp_path / "disk"
    if not _tmpfs(disk, "32m"):
        pytest.skip("cannot mount a tmpfs here (needs root / CAP_SYS_ADMIN)")
    try:
        # first, on this small disk, a log that cannot fit is refused before it starts
        big = subprocess.run(
            [
                sys.executable,
                "-m",
                "umsnn_mj.cli",
                "run",
                "manipulator",
                "--duration",
                "600",
                "--log-rate",
                "full",
                "--no-progress",
                "--out",
                str(disk / "big"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert big.returncode == 2 and "needs up to" in big.stderr and "free" in big.stderr
        assert list(disk.iterdir()) == []
        # 40 s at full rate: up to 27 MB estimated (about 17 MB written), so it may start
        p = _cli(
            "run", "manipulator", "--duration", "40", "--log-rate", "full", "--no-progress", "--out", str(disk / "run")
        )
        partial = disk / "run.partial" / "log.mcap.partial"
        deadline = time.time() + 30
        while time.time() < deadline and not (partial.exists() and partial.stat().st_size > 2e6):
            time.sleep(0.05)
        with open(disk / "filler", "wb") as f:  # take every byte left
            try:
                while True:
                    f.write(b"\0" * 65536)
            except OSError:
                pass
        _, err = p.communicate(timeout=120)
        assert p.returncode == 1, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "no space left" in lines[0], lines
        log = read_log(disk / "run.incomplete" / "log.mcap")
        assert len(log["/state"]["t"]) > 1000 and log.status.get("stopped_by", "ENOSPC") == "ENOSPC"
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


@pytest.mark.parametrize("n", [1, 2, 329_999, 330_000, 330_001, 990_000, 1_000_003])
def test_online_metrics_equal_offline_on_any_split(n):
    """Synthetic streams (NaN torques, several cart cycles of 330 000 steps, boundaries at
    every place a cycle or the settle window can fall) split into random chunks."""
    from umsnn_mj.sim.metrics import OnlineMetrics

    rng = np.random.default_rng(n)
    dt = 2e-5
    t = np.arange(n) * dt
    q = np.cumsum(rng.normal(size=(n, 2)) * 1e-4, axis=0)
    e = rng.normal(size=(n, 2)) * 0.03
    tau = rng.normal(size=n)
    tau[rng.random(n) < 1e-3] = np.nan
    chi, hat = rng.normal(size=n), rng.normal(size=n)
    topics = {
        "/state": {"t": t, "q": q},
        "/errors": {"q_tilde": e},
        "/control": {"tau": tau},
        "/nn": {"chi": chi, "chi_hat": hat},
    }
    kw = dict(plant="vibro-cart", settle_time=1.0, band=0.05)
    off = compute_metrics(topics, **kw, tau_alarm=2.5, cycle=6.6)
    om = OnlineMetrics(dt=dt, **kw, tau_alarm=2.5, cycle=6.6)
    k = 0
    while k < n:
        m = min(n - k, int(rng.integers(1, 200_000)))
        om.update(k, t[k : k + m], q[k : k + m], e[k : k + m], tau[k : k + m], chi[k : k + m], hat[k : k + m])
        k += m
    on = om.result()
    assert on.keys() == off.keys()
    for key, v in off.items():
        if isinstance(v, float):
            assert on[key] == pytest.approx(v, rel=1e-12, abs=1e-300), key  # sums in another order
        else:
            assert on[key] == v, key
