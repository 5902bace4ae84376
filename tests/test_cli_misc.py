"""The small things a user meets first: --help, `config`, `layout`, one-line errors of the views."""

import json

import pytest

from umsnn_mj.cli import build_parser, main
from umsnn_mj.sim.config import apply_overrides, from_dict
from umsnn_mj.sim.describe import describe
from umsnn_mj.sim.presets import get_preset


def test_help_is_for_users(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "argument parsing only" not in out
    assert "Nonlinear Dyn" in out and "umsnn-mj run manipulator" in out and "exit codes" in out


@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_config_lists_every_key_set_accepts(plant, capsys):
    cfg = get_preset(plant)
    rows = describe(cfg)
    keys = [r["key"] for r in rows if "<" not in r["key"]]
    # every listed key takes its own value back unchanged; and nothing is missing
    assert (
        apply_overrides(cfg, [f"{r['key']}={r['value']}" for r in rows if "<" not in r["key"] and r["key"] != "mjcf"])
        == cfg
    )
    n_fields = sum(
        len(type(getattr(cfg, s)).__dataclass_fields__)
        for s in ("params", "controller", "baseline", "reference", "sim", "log", "perturb")
    )
    assert len([k for k in keys if "." in k]) == n_fields
    assert all(r["allowed"] for r in rows)
    units = {r["key"]: r["description"] for r in rows}
    assert units["sim.timestep"].startswith("s,") and units["log.rate_hz"].startswith("Hz")
    assert main(["config", plant, "--set", "controller.K1=3"]) == 0
    out = capsys.readouterr().out
    assert "* controller.K1" in out and "log.rate_hz" in out
    assert main(["config", plant, "--json"]) == 0
    assert from_dict(json.loads(capsys.readouterr().out)) == cfg


def test_config_bad_key_is_one_line(capsys):
    assert main(["config", "manipulator", "--set", "controller.K9=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller has" in err[0]


def test_layout_writes_json_per_plant(tmp_path, capsys):
    assert main(["layout", "vibro-cart", "-o", str(tmp_path / "cart.json")]) == 0
    assert json.loads((tmp_path / "cart.json").read_text())["configById"]
    assert main(["layout", "-o", str(tmp_path / "fox.json")]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cart.json", "fox-manipulator.json", "fox-vibro-cart.json"]


def test_render_too_large_and_plot_mixed_plants_name_what_is_wrong(tmp_path, capsys):
    from umsnn_mj.viz.gl import backend_available

    arm, cart = tmp_path / "arm", tmp_path / "cart"
    assert main(["run", "manipulator", "--duration", "0.2", "--out", str(arm), "--no-progress"]) == 0
    assert main(["run", "vibro-cart", "--duration", "0.01", "--out", str(cart), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["plot", str(arm / "log.mcap"), str(cart / "log.mcap"), "-o", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(arm / "log.mcap") in err[0] and str(cart / "log.mcap") in err[0]
    if backend_available() is None:
        pytest.skip("no headless OpenGL backend (EGL/OSMesa) on this machine")
    out = tmp_path / "v" / "big.mp4"
    assert (
        main(
            [
                "render",
                str(arm / "log.mcap"),
                "-o",
                str(out),
                "--width",
                "100000",
                "--height",
                "100000",
                "--no-progress",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--width" in err[0] and "framebuffer" in err[0]
    assert not out.exists()
    # into a folder that does not exist yet: made
    assert main(["render", str(arm / "log.mcap"), "-o", str(tmp_path / "new" / "dir" / "v.mp4"), "--no-progress"]) == 0


def test_realtime_needs_live(capsys):
    assert main(["run", "manipulator", "--realtime", "--no-progress"]) == 2
    assert "--live" in capsys.readouterr().err


def test_every_command_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        assert p.format_help().strip(), name
