"""`umsnn-mj run` end to end: run directory, MCAP log decodable with only the file, exit codes."""

import json

import mcap.reader
import numpy as np
import pytest
from mcap_protobuf.decoder import DecoderFactory

from umsnn_mj.cli import main
from umsnn_mj.log import read_log
from umsnn_mj.sim.config import from_dict


def test_run_writes_dir_and_log(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(
            ["run", "manipulator", "--duration", "0.5", "--out", str(out), "--no-progress", "--set", "controller.K1=3"]
        )
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "log.mcap", "metrics.json", "timing.json"]
    cfg = from_dict(json.loads((out / "config.json").read_text()))
    assert cfg.controller.K1 == 3.0 and cfg.sim.duration == 0.5
    log = read_log(out / "log.mcap")
    assert log.complete and log.plant == "manipulator" and log.config["preset"] == "default"
    assert "manipulator.xml" in log.attachments and b"<mujoco" in log.attachments["manipulator.xml"]
    assert len(log["/state"]["t"]) == 500
    # every message decodes with the mcap readers and nothing but the file
    counts = {}
    with open(out / "log.mcap", "rb") as f:
        for _, channel, message, decoded in mcap.reader.make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages(topics=list(log.topics)):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.log_time == round(decoded.t * 1e9)
    assert counts == {t: 500 for t in log.topics}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["diverged"] is False and metrics["n_steps"] == 500
    assert "claim" in capsys.readouterr().out


def test_same_config_same_log_data(tmp_path):
    logs = []
    for name in ("a", "b"):
        assert main(["run", "vibro-cart", "--duration", "0.05", "--out", str(tmp_path / name), "--no-progress"]) == 0
        logs.append(read_log(tmp_path / name / "log.mcap"))
    for topic in logs[0].topics:
        for k, v in logs[0].topics[topic].items():
            np.testing.assert_array_equal(v, logs[1].topics[topic][k])


def test_literal_run_diverges_with_exit_3_and_readable_log(tmp_path, capsys):
    out = tmp_path / "lit"
    assert main(["run", "manipulator", "--preset", "paper-literal", "--out", str(out), "--no-progress"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "diverged" in err[0]
    log = read_log(out / "log.mcap")
    assert log.status["diverged"] is True and "tau" in log.status["reason"]
    assert 0 < len(log["/control"]["tau"]) < 100


@pytest.mark.parametrize(
    "argv,code,needle",
    [
        (["run", "pendulum"], 2, "invalid choice"),
        (["run", "manipulator", "--preset", "nope"], 2, "allowed default"),
        (["run", "manipulator", "--set", "controller.K1=-1"], 2, "K1"),
        (["run", "manipulator", "--set", "bogus"], 2, "key=value"),
        (["run", "manipulator", "--frobnicate"], 2, "unrecognized"),
    ],
)
def test_bad_input_one_line_nonzero(argv, code, needle, capsys, tmp_path):
    try:
        rc = main(argv + ["--out", str(tmp_path / "x"), "--no-progress"])
    except SystemExit as e:  # argparse errors exit
        rc = e.code
    assert rc == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_views_refuse_bad_logs_in_one_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "manipulator", "--duration", "2", "--out", str(out), "--no-progress"]) == 0
    data = (out / "log.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    cases = [
        (["plot", str(tmp_path / "missing.mcap")], "no such log file"),
        (["plot", str(cut), "-o", str(tmp_path / "f")], "truncated"),
        (["render", str(cut), "-o", str(tmp_path / "v.mp4"), "--no-progress"], "truncated"),
    ]
    cart = tmp_path / "cart"
    assert main(["run", "vibro-cart", "--duration", "0.01", "--out", str(cart), "--no-progress"]) == 0
    cases.append((["plot", str(out / "log.mcap"), str(cart / "log.mcap"), "-o", str(tmp_path / "g")], "plant"))
    capsys.readouterr()
    for argv, needle in cases:
        assert main(argv) != 0
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], (argv, err)
    assert not (tmp_path / "v.mp4").exists()
    # accepted on request: the whole steps of the cut log
    assert main(["plot", str(cut), "-o", str(tmp_path / "f"), "--allow-partial"]) == 0


@pytest.mark.slow
def test_run_with_video(tmp_path):
    import imageio.v3 as iio

    from umsnn_mj.viz.gl import backend_available

    if backend_available() is None:
        pytest.skip("no headless OpenGL backend (EGL/OSMesa) on this machine")
    out = tmp_path / "vid"
    assert main(["run", "manipulator", "--duration", "1", "--out", str(out), "--no-progress", "--video"]) == 0
    frames = iio.imread(out / "video.mp4")
    assert frames.shape == (30, 480, 640, 3)  # floor(0.999 s * 30 fps) + 1
    assert frames.reshape(30, -1).std(axis=1).min() > 5  # not blank


def test_run_on_user_mjcf_and_bad_mjcf(tmp_path, capsys):
    from umsnn_mj.models import model_path

    good = tmp_path / "arm.xml"
    good.write_text(model_path("manipulator.xml").read_text())
    assert (
        main(
            [
                "run",
                "manipulator",
                "--duration",
                "0.1",
                "--mjcf",
                str(good),
                "--out",
                str(tmp_path / "ok"),
                "--no-progress",
            ]
        )
        == 0
    )
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='link1'></worldbody></mujoco>")
    renamed = tmp_path / "renamed.xml"
    renamed.write_text(good.read_text().replace('name="elbow"', 'name="knee"'))
    capsys.readouterr()
    for path, needle in ((bad, "malformed MJCF"), (tmp_path / "none.xml", "not found"), (renamed, "elbow")):
        rc = main(
            [
                "run",
                "manipulator",
                "--duration",
                "0.1",
                "--mjcf",
                str(path),
                "--out",
                str(tmp_path / "x"),
                "--no-progress",
            ]
        )
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and needle in err[0], (path, err)
        assert not (tmp_path / "x").exists() and not (tmp_path / "x.partial").exists()
