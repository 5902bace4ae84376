"""Video, figures and GL backend choice, from synthetic RunLogs built in memory.

Rendering tests skip only where no headless GL backend exists; they check decoded
frames for counts, non-blankness and where pixels differ, never exact pixels.
"""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError, LogError, UmsnnError
from umsnn_mj.viz import gl
from umsnn_mj.viz.figures import plot_logs
from umsnn_mj.viz.video import (
    START_RGBA,
    LogScene,
    frame_count,
    render_frames,
    render_log,
    sample_indices,
    synthetic_log,
)

BACKEND = gl.backend_available()
needs_gl = pytest.mark.skipif(
    BACKEND is None,
    reason=f"no working headless OpenGL (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): {gl.INSTALL_HINT}",
)

SMALL = dict(fps=15, width=160, height=120, progress=False)


def _decode(path) -> np.ndarray:
    import imageio.v2 as imageio

    with imageio.get_reader(str(path), format="FFMPEG") as reader:
        return np.stack([np.asarray(f) for f in reader])


def _differ(a: np.ndarray, b: np.ndarray, level: int = 40) -> np.ndarray:
    """Per frame: fraction of pixels where some channel differs by more than ``level``."""
    return (np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > level).mean(axis=(-2, -1))


# --- timing (no GL) --------------------------------------------------------------------


def test_frame_count_is_floor_duration_times_fps_plus_one():
    assert frame_count(2.0, 15) == 31
    assert frame_count(1.9999999999, 15) == 31  # a float short of 2 s still gives the end frame
    assert frame_count(6.6, 30) == 199
    assert frame_count(0.0, 30) == 1
    with pytest.raises(ConfigError):
        frame_count(1.0, 0)


def test_sample_indices_take_last_sample_at_or_before():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    assert sample_indices(t, np.array([0.0, 0.05, 0.1, 0.29, 5.0])).tolist() == [0, 0, 1, 2, 3]


# --- GL backend choice (no GL needed) ----------------------------------------------------


def test_select_backend_respects_existing_env(monkeypatch):
    monkeypatch.setattr(gl, "_chosen", None)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(gl, "_probe", lambda name: pytest.fail("must not probe"))
    assert gl.select_backend() == "osmesa"


def test_no_backend_is_one_line_naming_what_to_install(monkeypatch):
    if gl.platform.system() != "Linux":
        pytest.skip("headless backends are probed on Linux only")
    monkeypatch.setattr(gl, "_chosen", None)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(gl, "_library_present", lambda name: False)
    with pytest.raises(gl.GLBackendError) as exc:
        gl.select_backend()
    msg = str(exc.value)
    assert isinstance(exc.value, UmsnnError)
    assert "\n" not in msg and "libegl1" in msg and "libosmesa6" in msg and "MUJOCO_GL" in msg
    assert "MUJOCO_GL" not in os.environ


# --- video ---------------------------------------------------------------------------------


@needs_gl
def test_manipulator_mp4_decodes_to_expected_frames_not_blank(tmp_path):
    log = synthetic_log("manipulator", duration=2.0)
    out = tmp_path / "arm.mp4"
    stats = render_log(log, out, **SMALL)
    assert out.is_file() and not (tmp_path / "arm.partial.mp4").exists()
    frames = _decode(out)
    assert stats["frames"] == frame_count(2.0, 15) == 31
    assert frames.shape == (31, 120, 160, 3)
    assert frames.std(axis=(1, 2, 3)).min() > 10.0  # not blank: table, links, text
    assert stats["camera"] == "top"
    for key in ("seconds", "render_fps", "encode_fps", "fps"):
        assert stats[key] > 0


@pytest.mark.slow
@needs_gl
def test_ghost_differs_from_plant_when_tracking_error_is_large(tmp_path):
    big = synthetic_log("manipulator", duration=2.0, offset=[1.48, -0.6], decay=100.0)
    same = synthetic_log("manipulator", duration=2.0, offset=[1.48, -0.6], decay=100.0, ghost_equals_plant=True)
    assert np.array_equal(big["/state"]["q"], same["/state"]["q"])
    kw = dict(SMALL, overlay=False)  # overlay text differs (error values): keep it out
    a = _decode(render_log(big, tmp_path / "big.mp4", **kw)["path"])
    b = _decode(render_log(same, tmp_path / "same.mp4", **kw)["path"])
    c = _decode(render_log(same, tmp_path / "noghost.mp4", ghost=False, **kw)["path"])
    # same plant, ghost 1.5 rad away: the ghost's pixels differ in every frame
    assert _differ(a, b).min() > 0.002
    # ghost on the plant hides inside it: hardly any difference to no ghost at all
    assert _differ(b, c).max() < 0.25 * _differ(a, b).min()


@needs_gl
def test_encoding_is_deterministic(tmp_path):
    log = synthetic_log("manipulator", duration=1.0)
    p1 = render_log(log, tmp_path / "a.mp4", **SMALL)["path"]
    p2 = render_log(log, tmp_path / "b.mp4", **SMALL)["path"]
    assert open(p1, "rb").read() == open(p2, "rb").read()


@needs_gl
def test_overlay_text_is_drawn():
    log = synthetic_log("manipulator", duration=0.2)
    with_text = next(iter(render_frames(log, fps=15, width=160, height=120))).copy()
    without = next(iter(render_frames(log, fps=15, width=160, height=120, overlay=False))).copy()
    top, bottom = _differ(with_text[:30], without[:30]), _differ(with_text[60:], without[60:])
    assert top > 0.05 and bottom == 0.0


def _moving_cart(distance: float = 0.6):
    log = synthetic_log("vibro-cart", duration=2.0)
    log = copy.deepcopy(log)
    t = log["/state"]["t"]
    log["/state"]["q"][:, 1] = distance * t / t[-1]
    log["/reference"]["q_d"][:, 1] = distance * t / t[-1]
    return log


def _cart_column(frame: np.ndarray) -> float:
    """Mean image column of the orange cart (red well above green and blue)."""
    f = frame.astype(int)
    mask = (f[..., 0] > f[..., 1] + 40) & (f[..., 0] > f[..., 2] + 60)
    assert mask.sum() > 5
    return float(np.nonzero(mask)[1].mean())


@needs_gl
def test_cart_video_with_follow_camera(tmp_path):
    log = _moving_cart()
    stats = render_log(log, tmp_path / "cart.mp4", **SMALL)
    assert stats["camera"] == "follow"
    frames = _decode(stats["path"])
    assert frames.shape == (31, 120, 160, 3)
    assert frames.std(axis=(1, 2, 3)).min() > 10.0
    # follow (trackcom: the cart+pendulum centre of mass, which the swing moves by a few cm)
    # keeps the cart near its place on screen; the fixed side camera sees it move 0.6 m
    kw = dict(fps=15, width=160, height=120, overlay=False, ghost=False)
    follow = [_cart_column(f) for k, f in enumerate(render_frames(log, **kw)) if k in (0, 30)]
    side = [_cart_column(f) for k, f in enumerate(render_frames(log, camera="side", **kw)) if k in (0, 30)]
    assert side[1] - side[0] > 30.0
    assert abs(follow[1] - follow[0]) < 0.2 * (side[1] - side[0])


@needs_gl
def test_cart_start_marker_in_scene():
    log = _moving_cart()
    scene = LogScene(log, width=160, height=120)
    try:
        q = log["/state"]["q"]
        scene.set_start(q[0])
        scene.render(q[-1], log["/reference"]["q_d"][-1])
        rgba = np.array([scene.renderer.scene.geoms[i].rgba for i in range(scene.renderer.scene.ngeom)])
        marks = np.all(np.isclose(rgba, START_RGBA), axis=1)
        assert marks.sum() == 2
        x0 = scene.start_pos[0]
        pos = np.array([scene.renderer.scene.geoms[i].pos for i in np.nonzero(marks)[0]])
        assert np.allclose(pos[:, 0], x0)
    finally:
        scene.close()


@needs_gl
def test_diverged_log_with_nonfinite_states_still_renders():
    log = copy.deepcopy(synthetic_log("manipulator", duration=1.0))
    log["/state"]["q"][50:] = np.nan
    log["/control"]["tau"][50:] = np.inf
    frames = [f.std() for f in render_frames(log, fps=15, width=160, height=120)]
    assert len(frames) == 16 and min(frames) > 10.0


def test_bad_video_arguments():
    log = synthetic_log("manipulator", duration=0.5)
    with pytest.raises(ConfigError):
        render_log(log, "x.avi", progress=False)
    with pytest.raises(ConfigError):
        render_log(log, "x.mp4", width=161, height=120, progress=False)


@needs_gl
def test_unknown_camera_names_the_allowed_ones(tmp_path):
    with pytest.raises(ConfigError, match="top"):
        render_log(synthetic_log("manipulator", duration=0.5), tmp_path / "x.mp4", camera="nope", **SMALL)
    assert not list(tmp_path.iterdir())


# --- figures ---------------------------------------------------------------------------


def _png_ok(path) -> bool:
    import imageio.v2 as imageio

    im = np.asarray(imageio.imread(path))
    return im.ndim == 3 and im.std() > 5.0


@pytest.mark.parametrize(
    "plant, stems",
    [
        ("manipulator", ["fig03_tracking", "fig04_tracking_error", "fig05_torque", "fig06_chi", "fig07_nn_error"]),
        ("vibro-cart", ["fig09_tracking", "fig10_tracking_error", "fig11_cart_position", "fig12_torque"]),
    ],
)
@pytest.mark.slow
def test_figures_for_each_plant(tmp_path, plant, stems):
    log = synthetic_log(plant, duration=3.0, preset="default")
    paths = plot_logs([log], tmp_path, formats=("png", "pdf"))
    assert [p.name for p in paths] == [f"{s}.{ext}" for s in stems for ext in ("png", "pdf")]
    for p in paths:
        assert p.stat().st_size > 1000
        if p.suffix == ".png":
            assert _png_ok(p)
        else:
            assert p.read_bytes().startswith(b"%PDF")


@pytest.mark.slow
def test_figures_overlay_two_logs(tmp_path):
    a = synthetic_log("manipulator", duration=3.0, preset="paper-literal")
    b = synthetic_log("manipulator", duration=3.0, preset="default", offset=[0.3, 0.1])
    one = plot_logs([a], tmp_path / "one", formats=("png",))
    two = plot_logs([a, b], tmp_path / "two", formats=("png",), labels=["Theorem 1", "Theorem 2"])
    assert [p.name for p in one] == [p.name for p in two]
    assert all(_png_ok(p) for p in two)
    assert two[0].read_bytes() != one[0].read_bytes()


def test_figures_skip_missing_topics_and_check_inputs(tmp_path):
    log = copy.deepcopy(synthetic_log("manipulator", duration=1.0))
    del log.topics["/nn"]
    names = [p.name for p in plot_logs([log], tmp_path, formats=("png",))]
    assert "fig06_chi.png" not in names and "fig03_tracking.png" in names
    with pytest.raises(ConfigError):
        plot_logs([log], tmp_path, formats=("jpg",))
    with pytest.raises(ConfigError):
        plot_logs([log, log], tmp_path, labels=["only one"])
    with pytest.raises(ConfigError):
        plot_logs([], tmp_path)


def test_mixing_plants_raises_one_line(tmp_path):
    with pytest.raises(LogError) as exc:
        plot_logs([synthetic_log("manipulator"), synthetic_log("vibro-cart")], tmp_path)
    assert "\n" not in str(exc.value) and "different plants" in str(exc.value)
    assert not list(tmp_path.iterdir())


# --- through a real MCAP file ----------------------------------------------------------------


def _write_mcap(path, log):
    writer_mod = pytest.importorskip("umsnn_mj.log")
    if not hasattr(writer_mod, "LogWriter") or not hasattr(writer_mod, "read_log"):
        pytest.skip("umsnn_mj.log has no LogWriter/read_log yet")
    from umsnn_mj.models import model_path

    t = log["/state"]["t"]
    data = {topic: {k: v for k, v in fields.items() if k != "t"} for topic, fields in log.topics.items()}
    n_alpha = data["/adaptation"]["alpha_hat"].shape[1]
    xml = model_path("manipulator.xml").read_bytes()
    with writer_mod.LogWriter(path, n_alpha=n_alpha, config=log.config, attachments={"manipulator.xml": xml}) as w:
        w.write_steps(t, data)
        w.finish({"diverged": False})
    return writer_mod.read_log(path)


@pytest.mark.slow
@needs_gl
def test_render_and_plot_from_mcap_file(tmp_path):
    from umsnn_mj.viz import plot_files, render_file

    src = synthetic_log("manipulator", duration=2.0, preset="default")
    back = _write_mcap(tmp_path / "log.mcap", src)
    assert back.plant == "manipulator"
    np.testing.assert_array_equal(back["/state"]["q"], src["/state"]["q"])
    stats = render_file(tmp_path / "log.mcap", tmp_path / "video.mp4", **SMALL)
    assert _decode(stats["path"]).shape[0] == 31
    paths = plot_files([tmp_path / "log.mcap"], tmp_path / "figs", formats=("png",))
    assert len(paths) == 5


@needs_gl
def test_fast_visuals_are_applied():
    import mujoco

    from umsnn_mj.viz.video import cheap_texture_filter

    log = synthetic_log("manipulator", duration=0.2)
    fast = LogScene(log, width=160, height=120, fast=True)
    full = LogScene(log, width=160, height=120, fast=False)
    try:
        flags = mujoco.mjtRndFlag
        assert fast.model.vis.quality.offsamples == 0 and full.model.vis.quality.offsamples > 0
        assert not fast.renderer.scene.flags[flags.mjRND_SHADOW]
        assert not fast.renderer.scene.flags[flags.mjRND_REFLECTION]
        assert full.renderer.scene.flags[flags.mjRND_SHADOW]
        assert cheap_texture_filter(fast.renderer)
    finally:
        fast.close()
        full.close()
