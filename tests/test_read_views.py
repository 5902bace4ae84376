"""plot, render and info through the streaming reader: same curves and frames as from a
whole log, a one-sample spike survives decimation, windows and speeds give the right frames."""

from __future__ import annotations

import os

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.log import EmptyWindowError, LogWriter, open_log, read_log
from umsnn_mj.log.info import format_info, log_info
from umsnn_mj.viz import gl
from umsnn_mj.viz.figures import (
    Envelope,
    _curves_of_file,
    _curves_of_log,
    figure_specs,
    plot_files,
    plot_logs,
)
from umsnn_mj.viz.video import (
    _plan_of_file,
    _render_plan,
    frame_times,
    render_file,
    render_frames,
    synthetic_log,
)

needs_gl = pytest.mark.skipif(gl.backend_available() is None, reason="no working headless OpenGL")


def write_synthetic(
    path, *, plant="manipulator", duration=2.0, dt=0.01, config=None, status=None, spike=None, chunk_size=16 * 1024
):
    """A synthetic RunLog written to an MCAP file (many chunks); returns the path."""
    from umsnn_mj.models import model_path

    src = synthetic_log(plant, duration=duration, dt=dt, preset="default")
    if spike is not None:
        src["/control"]["tau"][spike[0]] = spike[1]
    t = src["/state"]["t"]
    data = {tp: {k: v for k, v in f.items() if k != "t"} for tp, f in src.topics.items()}
    xml = model_path("manipulator.xml" if plant == "manipulator" else "vibro_cart.xml").read_bytes()
    with LogWriter(
        str(path),
        n_alpha=data["/adaptation"]["alpha_hat"].shape[1],
        config=config or src.config,
        attachments={"model.xml": xml},
        chunk_size=chunk_size,
    ) as w:
        for a in range(0, len(t), 5000):
            w.write_steps(t[a : a + 5000], {tp: {k: v[a : a + 5000] for k, v in d.items()} for tp, d in data.items()})
        w.finish(status if status is not None else {"diverged": False})
    return str(path)


# ---------------------------------------------------------------------------- decimation


def _true_envelope(t, y, t0, t1, columns):
    col = np.clip(((t - t0) / (t1 - t0) * columns).astype(int), 0, columns - 1)
    return {c: (y[col == c].min(), y[col == c].max()) for c in np.unique(col)}


def test_envelope_keeps_each_columns_min_and_max_and_a_one_sample_spike():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 100.0, 100_001)
    y = np.sin(t) + 0.01 * rng.standard_normal(len(t))
    k_up, k_down = 31_337, 77_001
    y[k_up], y[k_down] = 25.0, -13.0  # one sample each
    env = Envelope(0.0, 100.0, columns=200, max_points=1000)
    for a in range(0, len(t), 777):  # pieces that do not line up with the columns
        env.add(t[a : a + 777], y[a : a + 777])
    assert env.decimated
    te, ye = env.result()
    assert len(te) == 2 * 200 and np.all(np.diff(te) >= 0)  # two points per column, in time order
    assert ye.max() == 25.0 and te[ye.argmax()] == t[k_up]
    assert ye.min() == -13.0 and te[ye.argmin()] == t[k_down]
    want = _true_envelope(t, y, 0.0, 100.0, 200)
    got = ye.reshape(-1, 2)
    assert [(min(g), max(g)) for g in got] == [want[c] for c in sorted(want)]


def test_envelope_below_max_points_is_the_samples_themselves():
    t, y = np.arange(500.0), np.cos(np.arange(500.0))
    env = Envelope(0.0, 499.0, columns=10, max_points=500)
    env.add(t[:123], y[:123])
    env.add(t[123:], y[123:])
    te, ye = env.result()
    assert not env.decimated and np.array_equal(te, t) and np.array_equal(ye, y)


def test_envelope_drops_non_finite_samples_once_decimating():
    t = np.linspace(0, 1, 2000)
    y = np.where(np.arange(2000) % 3 == 0, np.nan, t)
    env = Envelope(0.0, 1.0, columns=20, max_points=100)
    env.add(t, y)
    _, ye = env.result()
    assert np.all(np.isfinite(ye)) and ye.max() == pytest.approx(t[-1])


# ---------------------------------------------------------------------------- plot


@pytest.mark.parametrize("plant", [pytest.param("manipulator", marks=pytest.mark.slow), "vibro-cart"])
def test_streamed_plot_draws_exactly_the_whole_logs_arrays(tmp_path, plant):
    """Undecimated (fewer samples than MAX_POINTS): each curve is the arrays the series
    take from the whole log, and the files are the same bytes as plot_logs'."""
    path = write_synthetic(tmp_path / "log.mcap", plant=plant, duration=0.8, dt=0.001)
    whole = read_log(path)
    specs = figure_specs(plant)
    _, streamed = _curves_of_file(path, None)
    assert len(open_log(path)._chunks) > 5  # streamed in many pieces
    for spec in specs:
        for p, panel in enumerate(spec.panels):
            for k, s in enumerate(panel.series):
                t, y = s.get(whole)
                ts, ys = streamed[(spec.number, p, k)]
                assert np.array_equal(ts, t) and np.array_equal(ys, y, equal_nan=True), (spec.stem, s.name)
    assert set(streamed) == set(_curves_of_log(whole, specs))
    a = plot_files([path], tmp_path / "a", formats=("png",))
    b = plot_logs([whole], tmp_path / "b", formats=("png",))
    assert [x.name for x in a] == [x.name for x in b]
    for x, y in zip(a, b):
        assert x.read_bytes() == y.read_bytes(), x.name


@pytest.mark.slow
def test_streamed_overlay_of_two_logs_is_plot_logs_overlay(tmp_path):
    a = write_synthetic(tmp_path / "a.mcap", duration=1.0, dt=0.002)
    b = write_synthetic(tmp_path / "b.mcap", duration=1.0, dt=0.002, spike=(100, 40.0))
    got = plot_files([a, b], tmp_path / "s", formats=("png",), labels=["one", "two"])
    want = plot_logs([read_log(a), read_log(b)], tmp_path / "w", formats=("png",), labels=["one", "two"])
    assert [x.read_bytes() for x in got] == [x.read_bytes() for x in want]


def test_plot_of_a_long_log_keeps_a_one_sample_torque_spike(tmp_path):
    path = write_synthetic(tmp_path / "log.mcap", duration=15.0, dt=0.001, spike=(12_345, 500.0))
    _, curves = _curves_of_file(path, None, columns=300, max_points=2000)  # force decimation
    t, tau = curves[(5, 0, 0)]  # Fig. 5, the torque
    assert len(tau) <= 2 * 300 and tau.max() == 500.0 and t[tau.argmax()] == pytest.approx(12.345)


def test_plot_window_and_empty_window(tmp_path):
    path = write_synthetic(tmp_path / "log.mcap", duration=4.0, dt=0.01)
    _, curves = _curves_of_file(path, None, start=1.0, end=2.5)
    t, _ = curves[(3, 0, 1)]
    assert t[0] == pytest.approx(1.0) and t[-1] == pytest.approx(2.5) and len(t) == 151
    with pytest.raises(EmptyWindowError, match="no samples"):
        plot_files([path], tmp_path / "f", start=10.0, end=11.0)
    assert not (tmp_path / "f").exists()


# ---------------------------------------------------------------------------- render


def test_frame_times_follow_window_and_speed():
    assert len(frame_times(0.0, 10.0, fps=30)) == 301
    t = frame_times(0.0, 3600.0, fps=30, speed=60)
    assert len(t) == 1801 and t[1] == pytest.approx(2.0) and t[-1] == pytest.approx(3600.0)
    t = frame_times(0.0, 3600.0, fps=30, start=3000, end=3060)
    assert len(t) == 1801 and t[0] == 3000.0 and t[-1] == pytest.approx(3060.0)
    for bad in (0, -1, float("inf"), "x"):
        with pytest.raises(ConfigError, match="speed"):
            frame_times(0.0, 1.0, fps=30, speed=bad)
    with pytest.raises(ConfigError, match="before the start"):
        frame_times(0.0, 10.0, fps=30, start=5, end=4)


@needs_gl
@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_streamed_frames_are_the_whole_logs_frames(tmp_path, plant):
    path = write_synthetic(tmp_path / "log.mcap", plant=plant, duration=4.0, dt=0.002, chunk_size=4096)
    whole = read_log(path)
    kw = {"fps": 10, "speed": 2.0, "start": 0.73, "end": 3.9}
    ref = [f.copy() for f in render_frames(whole, width=64, height=48, **kw)]
    assert len(ref) == 16  # floor((3.9 - 0.73) / 2 * 10) + 1
    with open_log(path) as lf:
        plan = _plan_of_file(lf, fps=10, speed=2.0, start=0.73, end=3.9)
        got = [
            f.copy() for f in _render_plan(plan, width=64, height=48, camera=None, fast=True, ghost=True, overlay=True)
        ]
    assert len(got) == len(ref) and all(np.array_equal(a, b) for a, b in zip(got, ref))


@needs_gl
def test_render_window_writes_the_right_frame_count(tmp_path):
    path = write_synthetic(tmp_path / "log.mcap", duration=6.0, dt=0.01)
    stats = render_file(
        path, tmp_path / "v.mp4", fps=10, width=64, height=48, progress=False, start=2.0, end=5.0, speed=1.5
    )
    assert stats["frames"] == 21 and stats["t_first"] == 2.0 and stats["t_last"] == pytest.approx(5.0)
    import imageio.v2 as imageio

    with imageio.get_reader(str(tmp_path / "v.mp4"), format="FFMPEG") as r:
        assert sum(1 for _ in r) == 21
    with pytest.raises(EmptyWindowError):
        render_file(path, tmp_path / "w.mp4", fps=10, width=64, height=48, progress=False, start=7.0, end=8.0)
    assert not any(p.name.startswith("w") for p in tmp_path.iterdir())


# ---------------------------------------------------------------------------- info


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    """A real 6 s arm run with one changed gain."""
    from umsnn_mj.cli import main

    out = tmp_path_factory.mktemp("info") / "run"
    assert (
        main(["run", "manipulator", "--duration", "6", "--no-progress", "--set", "controller.K1=3", "--out", str(out)])
        == 0
    )
    return out / "log.mcap"


def test_info_of_a_complete_log_comes_from_its_summary(run_log):
    info = log_info(run_log)
    assert not info["scanned"] and info["complete"]
    assert info["counts"]["/state"] == 6000 and info["duration"] == pytest.approx(5.999)
    assert info["ended"].startswith("finished")
    assert set(info["changes"]) == {"controller.K1", "sim.duration"}
    assert info["changes"]["controller.K1"] == (3.0, 2.0)
    text = format_info(info)
    assert "read from its summary" in text and "/state 6000" in text and "settling of q1" in text
    assert "controller.K1 = 3 (default 2)" in text


def test_info_of_a_truncated_log_scans_and_says_so(run_log, tmp_path):
    blob = run_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(blob[: len(blob) // 2])
    info = log_info(cut)
    assert info["scanned"] and not info["complete"]
    assert 0 < info["counts"]["/state"] < 6000 and info["counts"]["/state"] == len(read_log(cut)["/state"]["t"])
    text = format_info(info)
    assert "scanning the whole file" in text and "killed or is still running" in text


def test_info_cli_prints_it(run_log, capsys):
    from umsnn_mj.cli import main

    assert main(["info", str(run_log)]) == 0
    out = capsys.readouterr().out
    assert os.fspath(run_log) in out and "finished" in out


@needs_gl
@pytest.mark.slow
def test_bench_read_prints_every_figure(tmp_path, capsys):
    from umsnn_mj.log.bench import bench_read

    path = write_synthetic(tmp_path / "log.mcap", duration=3.0, dt=0.001)
    r = bench_read(path)
    assert r["render_window"]["frames"] == 91 and r["render_speed60"]["frames"] == 2  # floor(3 / 60 * 30) + 1
    assert 50 < r["plot"]["peak_rss_mb"] < 2000 and r["info"]["info_seconds"] > 0
    out = capsys.readouterr().out
    assert "info" in out and "plot" in out and "render --speed 60" in out
