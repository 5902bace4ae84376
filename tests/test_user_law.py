"""A user's own law, model and reference through the same loop, log, views, studies and
environment as the paper's law: the Controller interface, the law registry, the Python API."""

import dataclasses
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import umsnn_mj
from umsnn_mj.control.registry import resolve_law
from umsnn_mj.errors import ConfigError, ModelError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "laws" / "sliding_mode.py"


def cli(args, cwd, timeout=600):
    """The installed command line, run from ``cwd`` (a folder outside the checkout)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    if os.environ.get("PYTHONPATH"):
        env["PYTHONPATH"] = os.environ["PYTHONPATH"]
    return subprocess.run(
        [sys.executable, "-m", "umsnn_mj.cli", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


class MyPD(umsnn_mj.Controller):
    @dataclasses.dataclass(frozen=True)
    class Params:
        kp: float = 100.0  # N m/rad
        kd: float = 20.0  # N m s/rad

    def step(self, t, q, qdot, ref):
        p = self.params
        return -p.kp * (q[0] - ref.q_d[0]) - p.kd * (qdot[0] - ref.qdot_d[0])


def test_readme_python_example_runs_as_written(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- python-example -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README.md has no python-example block"
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block.group(1), "README.md", "exec"), scope)
    assert scope["res"].q.shape == (10_000, 2) and np.isfinite(scope["res"].metrics["rms_q1"])
    assert (tmp_path / "runs" / "my-pd" / "log.mcap").is_file()
    assert scope["mine"].config.law.endswith(":MyPD")


def test_a_python_law_is_the_builtin_law_bit_for_bit():
    """The same equations as the built-in PD, written by a user: the same trajectory."""
    a = umsnn_mj.simulate("manipulator", law=MyPD, duration=2.0)
    b = umsnn_mj.simulate("manipulator", law="pd", duration=2.0)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau_applied, b.tau_applied)
    assert a.metrics == {**b.metrics}  # every metric, from every step


def test_law_parameters_from_set_and_from_an_instance():
    a = umsnn_mj.simulate("manipulator", law=MyPD, set={"law.kp": 50}, duration=0.5)
    b = umsnn_mj.simulate("manipulator", law=MyPD(kp=50.0), duration=0.5)
    assert a.config.law_params == {"kp": 50.0} and b.config.law_params == {"kp": 50.0, "kd": 20.0}
    np.testing.assert_array_equal(a.q, b.q)
    with pytest.raises(ConfigError, match=r"law.kq: unknown parameter of law MyPD; allowed kp, kd"):
        umsnn_mj.simulate("manipulator", law=MyPD, set={"law.kq": 1}, duration=0.1)
    with pytest.raises(ConfigError, match="law.kp = 'x': a number"):
        umsnn_mj.simulate("manipulator", law=MyPD, set={"law.kp": "x"}, duration=0.1)


def test_builtin_law_parameters_are_law_keys_too():
    cfg = umsnn_mj.make_config("manipulator", law="pd", set={"law.kp": 7})
    assert cfg.baseline.kp == 7.0
    cfg = umsnn_mj.make_config("manipulator", set={"law.K1": 3})
    assert cfg.controller.K1 == 3.0


@pytest.mark.parametrize(
    "spec,needle",
    [
        ("nope", "unknown law 'nope': allowed adaptive-nn, pd, computed-torque"),
        ("no_such_file.py:X", "no such file"),
        (f"{EXAMPLE}:Nope", "Controller subclasses there: SlidingMode"),
        ("numpy:ndarray", "not a subclass of umsnn_mj.Controller"),
        ("no_such_module_xyz:Law", "cannot import no_such_module_xyz"),
    ],
)
def test_misspelt_laws_get_one_line(spec, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)):
        resolve_law(spec)


def test_a_law_file_that_fails_to_import_is_one_line(tmp_path):
    bad = tmp_path / "bad_law.py"
    bad.write_text("import umsnn_mj\n1 / 0\n")
    with pytest.raises(ConfigError, match="ZeroDivisionError"):
        resolve_law(f"{bad}:X")


def test_diagnostics_keys_are_checked_before_the_run():
    class Noisy(MyPD):
        diagnostics_keys = ("/control/tau_cc",)

    with pytest.raises(ConfigError, match="diagnostics key '/control/tau_cc' is not a log field"):
        resolve_law(Noisy)


def test_diagnostics_are_logged_and_defaults_fill_the_rest():
    class WithDiag(MyPD):
        diagnostics_keys = ("/adaptation/eta",)

        def step(self, t, q, qdot, ref):
            self._t = t
            return super().step(t, q, qdot, ref)

        def diagnostics(self):
            return {"/adaptation/eta": 2.0 * self._t}

    r = umsnn_mj.simulate("manipulator", law=WithDiag, duration=0.1, set={"log.rate_hz": "full"})
    np.testing.assert_array_equal(r.topics["/adaptation"]["eta"], 2.0 * r.t)
    np.testing.assert_array_equal(r.topics["/errors"]["q_tilde"], r.q - r.q_d)
    np.testing.assert_array_equal(r.topics["/control"]["tau_c"], r.tau)
    assert np.isnan(r.topics["/nn"]["chi_hat"]).all() and np.isnan(r.topics["/errors"]["delta"]).all()


def test_check_controller_catches_inconsistent_laws():
    class ReturnsNaN(MyPD):
        def step(self, t, q, qdot, ref):
            return float("nan")

    class RemembersAcrossRuns(MyPD):  # state outside reset(): a second run differs
        n = 0

        def step(self, t, q, qdot, ref):
            type(self).n += 1
            return float(type(self).n)

    with pytest.raises(ConfigError, match="a finite float is required"):
        umsnn_mj.check_controller(ReturnsNaN)
    with pytest.raises(ConfigError, match="after reset"):
        umsnn_mj.check_controller(RemembersAcrossRuns)
    assert umsnn_mj.check_controller(MyPD)["compiled"] is False
    for law in ("adaptive-nn", "pd", "computed-torque"):
        for plant in ("manipulator", "vibro-cart"):
            assert umsnn_mj.check_controller(law, plant)["compiled"] is True


def test_a_law_that_returns_no_number_stops_in_one_line():
    class Vector(MyPD):
        def step(self, t, q, qdot, ref):
            return np.zeros(2)

    with pytest.raises(ConfigError, match="it must return the torque as one float"):
        umsnn_mj.simulate("manipulator", law=Vector, duration=0.1)


def test_entry_point_laws_are_found(tmp_path, monkeypatch):
    """A law an installed package registers in the umsnn_mj.laws group resolves by its name."""
    from umsnn_mj.control import registry

    pkg = tmp_path / "my_laws_pkg"
    pkg.mkdir()
    shutil.copy(EXAMPLE, pkg / "smc.py")
    (pkg / "__init__.py").write_text("")
    dist = tmp_path / "my_laws_pkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-laws-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[umsnn_mj.laws]\nsmc = my_laws_pkg.smc:SlidingMode\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry._entry_points.cache_clear()
    try:
        spec = resolve_law("smc")
        assert spec.cls.__name__ == "SlidingMode" and spec.spec == "smc"
        assert "smc" in registry.allowed_text()
    finally:
        registry._entry_points.cache_clear()


def test_user_mjcf_is_simulated_as_written(tmp_path, capsys):
    """--mjcf: a heavier link 2 and elbow damping change the trajectory; params reach the
    model only with mjcf_params, and then one warning line names each value replaced."""
    src = (ROOT / "models" / "manipulator.xml").read_text()
    heavy = src.replace(
        '<joint name="elbow" type="hinge" axis="0 0 1" damping="0"',
        '<joint name="elbow" type="hinge" axis="0 0 1" damping="0.05"',
    )
    i = heavy.rindex('mass="2"')
    heavy = heavy[:i] + 'mass="2.2"' + heavy[i + len('mass="2"') :]
    assert heavy != src
    path = tmp_path / "my_arm.xml"
    path.write_text(heavy)
    shipped = umsnn_mj.simulate("manipulator", duration=2.0)
    mine = umsnn_mj.simulate("manipulator", duration=2.0, set={"mjcf": str(path)})
    applied = umsnn_mj.simulate("manipulator", duration=2.0, set={"mjcf": str(path), "mjcf_params": True})
    assert np.abs(mine.q - shipped.q).max() > 1e-4  # the user's plant is another plant
    np.testing.assert_array_equal(applied.q, shipped.q)  # params overwrite it: the shipped plant
    err = capsys.readouterr().err
    assert "link2 mass 2.2 -> 2" in err and "elbow damping 0.05 -> 0" in err
    assert len([line for line in err.splitlines() if "params replace" in line]) == 1


def test_user_mjcf_without_actuator_or_joint_is_one_line(tmp_path):
    src = (ROOT / "models" / "manipulator.xml").read_text()
    no_act = tmp_path / "no_act.xml"
    no_act.write_text(re.sub(r"<motor[^>]*/>", "", src))
    with pytest.raises(ModelError, match="no actuator named 'shoulder'"):
        umsnn_mj.simulate("manipulator", duration=0.1, set={"mjcf": str(no_act)})
    slide = tmp_path / "slide.xml"
    slide.write_text(src.replace('<joint name="elbow" type="hinge"', '<joint name="elbow" type="slide"'))
    with pytest.raises(ModelError, match="joint 'elbow' must be a hinge"):
        umsnn_mj.simulate("manipulator", duration=0.1, set={"mjcf": str(slide)})


def test_environment_applies_the_perturbation_channels():
    """The dm_control environment steps through the runner's plumbing: with measurement noise
    the observation is what a law measures, and with ControllerPolicy the episode is the
    runner's trajectory, bit for bit, perturbations included."""
    from umsnn_mj import envs
    from umsnn_mj.sim.runner import simulate

    over = {
        "sim": {"duration": 0.2},
        "perturb": {
            "q_noise": (1e-3, 1e-3),
            "tau_delay": 3,
            "tau_lag": 0.01,
            "push": (2.0, 0.0),
            "push_interval": 0.05,
        },
    }
    env = envs.load("manipulator", **over)
    policy = envs.ControllerPolicy(env.task.cfg)
    ts = env.reset()
    assert not np.array_equal(ts.observation["q"], np.asarray(env.task.cfg.q0))  # noisy view
    qs = [env.physics.data.qpos[env.task._qadr].copy()]
    while not ts.last():
        ts = env.step(policy(ts))
        qs.append(env.physics.data.qpos[env.task._qadr].copy())
    r = simulate(env.task.cfg, keep=True)
    np.testing.assert_array_equal(np.array(qs[:-1]), r.topics["/state"]["q"])


def test_envs_load_takes_any_law():
    from umsnn_mj import envs

    env = envs.load("manipulator", law=f"{EXAMPLE}:SlidingMode", sim={"duration": 0.05})
    policy = envs.ControllerPolicy(env.task.cfg)
    ts = env.reset()
    while not ts.last():
        ts = env.step(policy(ts))
    assert type(policy.controller).__name__ == "SlidingMode"


@pytest.mark.slow
def test_example_law_through_every_command_from_outside_the_checkout(tmp_path):
    """The example law, copied into a folder of the user's, runs through run, plot, render, a
    sweep, robustness --quick and leaderboard, with no file of the package changed."""
    work = tmp_path / "my-project"
    (work / "laws").mkdir(parents=True)
    shutil.copy(EXAMPLE, work / "laws" / "smc.py")
    law = "laws/smc.py:SlidingMode"
    r = cli(
        [
            "run",
            "manipulator",
            "--law",
            law,
            "--set",
            "law.k=30",
            "--duration",
            "2",
            "--out",
            "r1",
            "--no-progress",
            "--log-rate",
            "100",
        ],
        work,
    )
    assert r.returncode == 0, r.stderr
    cfg = json.loads((work / "r1" / "config.json").read_text())
    assert cfg["law"] == str(work / "laws" / "smc.py") + ":SlidingMode" and cfg["law_params"] == {"k": 30.0}
    r = cli(["plot", "r1/log.mcap", "-o", "figs"], work)
    assert r.returncode == 0, r.stderr
    assert any(p.suffix == ".png" for p in (work / "figs").iterdir())
    from umsnn_mj.viz import gl

    if gl.backend_available() is not None:
        r = cli(
            [
                "render",
                "r1/log.mcap",
                "-o",
                "v.mp4",
                "--fps",
                "10",
                "--width",
                "160",
                "--height",
                "120",
                "--no-progress",
            ],
            work,
        )
        assert r.returncode == 0, r.stderr
        assert (work / "v.mp4").stat().st_size > 0
    (work / "spec.toml").write_text(
        'name = "smc"\nplant = "manipulator"\nduration = 0.5\nmetrics = ["rms_q1", "tau_max"]\n'
        'out = "sweep"\n[[variants]]\nname = "paper"\n[[variants]]\nname = "smc"\n'
        f'law = "{law}"\n"law.k" = 40\n'
    )
    r = cli(["sweep", "spec.toml", "--workers", "2", "--no-progress"], work)
    assert r.returncode == 0, r.stderr
    rows = (work / "sweep" / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and ",40.0," in rows[2]
    r = cli(
        [
            "robustness",
            "manipulator",
            "--quick",
            "--laws",
            f"pd,{law}",
            "--duration",
            "0.5",
            "--seeds",
            "1",
            "--out",
            "card",
            "--no-progress",
            "--workers",
            "2",
        ],
        work,
    )
    assert r.returncode == 0, r.stderr
    card = json.loads((work / "card" / "scorecard.json").read_text())
    assert list(card["laws"]) == ["pd", "sliding-mode"]
    r = cli(["leaderboard", "card", "-o", "board"], work)
    assert r.returncode == 0, r.stderr
    assert "sliding-mode" in (work / "board" / "leaderboard.md").read_text()
    r = cli(["run", "manipulator", "--law", "laws/smc.py:SlidingMod", "--duration", "1"], work)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "Controller subclasses there: SlidingMode" in r.stderr
    r = cli(["run", "manipulator", "--law", law, "--set", "law.kk=1", "--duration", "1"], work)
    assert r.returncode == 2 and "allowed lam, k, phi" in r.stderr
    assert not (work / "runs").exists()  # refused before any output


def test_leaderboard_ranks_scorecards_and_owns_its_folder(tmp_path):
    from umsnn_mj.studies.leaderboard import leaderboard

    for name, laws in (("a", {"paper": 0.5, "pd": 0.9}), ("b", {"mine": 0.7})):
        d = tmp_path / "robustness" / name
        d.mkdir(parents=True)
        card = {
            "plant": "manipulator",
            "seeds": 2,
            "rollouts": 10,
            "quick": True,
            "families": {"noise": {}},
            "laws": {k: {"overall": v, "families": {"noise": v}} for k, v in laws.items()},
        }
        (d / "scorecard.json").write_text(json.dumps(card))
    out = tmp_path / "board"
    written = leaderboard([tmp_path / "robustness"], out=out)
    csv = (out / "leaderboard.csv").read_text().splitlines()
    assert [line.split(",")[2] for line in csv[1:]] == ["pd", "mine", "paper"]
    assert (out / "leaderboard_manipulator.png") in written
    with pytest.raises(ConfigError, match="add --force"):
        leaderboard([tmp_path / "robustness"], out=out)
    leaderboard([tmp_path / "robustness"], out=out, force=True)
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="did not make"):
        leaderboard([tmp_path / "robustness"], out=foreign)
    assert (foreign / "notes.txt").read_text() == "mine"
