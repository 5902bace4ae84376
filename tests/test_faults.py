"""Faults a user meets, run for real: bad paths and inputs, folders that are not the command's,
signals at random points, kill -9 and resume, read-only and full file systems, existing
outputs, relabelled logs. Every case ends in one line and a non-zero exit, or does what it
should, and no user file is deleted or replaced.

Subprocess cases use ``python -m umsnn_mj.cli`` with this checkout first on the path; the
one-line cases call :func:`umsnn_mj.cli.main` in this process (same code path, no start-up).
"""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from umsnn_mj import cli
from umsnn_mj.errors import ConfigError
from umsnn_mj.studies.spec import parse_spec
from umsnn_mj.studies.sweep import SweepError, run_sweep

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
SHORT_SPEC = """\
name = "{name}"
plant = "manipulator"
duration = {duration}
[grid]
"controller.K1" = [{k1}]
"""


def _spec_file(path: Path, name="s", duration=0.1, k1=(2.0, 3.0)) -> Path:
    path.write_text(SHORT_SPEC.format(name=name, duration=duration, k1=", ".join(map(str, k1))))
    return path


def _main(capsys, *argv) -> tuple[int, list[str]]:
    rc = cli.main(list(argv))
    err = capsys.readouterr().err
    return rc, [ln for ln in err.splitlines() if ln.strip()]


def _one_line(capsys, *argv, code=2, has=()) -> str:
    rc, lines = _main(capsys, *argv)
    assert rc == code, (rc, lines)
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    for h in has:
        assert h in lines[0], lines[0]
    return lines[0]


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "umsnn_mj.cli", *map(str, args)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _alive_with(marker: str) -> list[int]:
    """Pids of live (non-zombie) processes whose command line holds ``marker``."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmd and state != "Z":
            pids.append(int(d.name))
    return pids


def _mount(path: Path, opts: str) -> bool:
    path.mkdir(exist_ok=True)
    try:
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], check=False, capture_output=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", str(path)], check=False, capture_output=True)


def _rows(folder: Path) -> list[dict]:
    with open(folder / "results.csv") as f:
        return list(csv.DictReader(f))


# --- one line (exit 2) for every user-fixable error ----------------------------------------


def test_one_line_errors(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = _spec_file(tmp_path / "s.toml")
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    (tmp_path / "bad.toml").write_bytes(b'name = "\xff"\n')
    (tmp_path / "huge.toml").write_text(
        'plant = "manipulator"\nduration = 0.1\n[grid]\n'
        + "".join(
            f'"controller.{k}" = [{", ".join(str(1.0 + i) for i in range(40))}]\n' for k in ("K1", "K2", "K3", "beta")
        )
    )
    nojobs = tmp_path / "nojobs"
    nojobs.mkdir()
    (nojobs / "manifest.json").write_text('{"name": "x", "metrics": []}')
    t0 = time.perf_counter()
    cases = [
        (("sweep", spec, "--out", afile), ["is a file"]),
        (("sweep", spec, "--out", afile / "sub"), ["lies under the file"]),
        (("sweep", tmp_path / "bad.toml"), ["not UTF-8"]),
        (("sweep", tmp_path / "huge.toml"), ["2560000 rollouts", "limit"]),
        (("summarize", nojobs), ["not a sweep manifest"]),
        (("robustness", "manipulator", "--out", afile), ["is a file"]),
        (("robustness", "manipulator", "--laws", ","), ["--laws"]),
        (("crosscheck", "--seed", "-1"), ["--seed -1"]),
        (("bench", "--steps", "0"), ["--steps 0"]),
        (("run", "manipulator", "--duration", "0.0001", "--out", tmp_path / "r0"), ["no control step"]),
        (
            ("run", "manipulator", "--set", "controller.n_nodes=100000000", "--out", tmp_path / "r1"),
            ["controller.n_nodes", "100000"],
        ),
        (("render", tmp_path / "x.mcap", "-o", tmp_path), ["is a directory"]),
        (("render", tmp_path / "x.mcap", "-o", afile / "v.mp4"), ["is a file"]),
        (("render", tmp_path / "x.mcap", "-o", afile), ["exists", "--force"]),
        (("plot", tmp_path / "x.mcap", "-o", afile), ["is a file"]),
        (("layout", "manipulator", "-o", afile), ["exists", "--force"]),
        (("layout", "manipulator", "-o", tmp_path), ["is a directory"]),
        (("layout", "manipulator", "-o", afile / "l.json"), ["is a file"]),
    ]
    for argv, has in cases:
        _one_line(capsys, *map(str, argv), has=has)
    assert afile.read_text() == "mine\n"
    assert not (tmp_path / "r0").exists() and not (tmp_path / "r0.partial").exists()
    assert not (tmp_path / "runs").exists()  # nothing was started
    assert time.perf_counter() - t0 < 30  # every refusal comes before any work (loaded CI: slack)


def test_user_mjcf_is_checked(tmp_path, capsys):
    """A user MJCF the run would change or misread silently is refused with one line."""
    import re

    from umsnn_mj.models import model_path

    xml = model_path("manipulator.xml").read_text()
    variants = {
        "noact.xml": (re.sub(r"<actuator>.*?</actuator>", "", xml, flags=re.DOTALL), "no actuator"),
        "dt.xml": (xml.replace('timestep="0.001"', 'timestep="0.002"'), "sets timestep 0.002"),
        "slide.xml": (
            xml.replace('name="elbow" type="hinge"', 'name="elbow" type="slide"'),
            "joint 'elbow' must be a hinge",
        ),
        "extra.xml": (
            xml.replace(
                '<body name="link1" pos="0 0 0">',
                '<body name="link1" pos="0 0 0"><joint name="wobble" type="slide" axis="0 1 0"/>',
            ),
            "wobble",
        ),
    }
    # a model that sets no timestep of its own runs at sim.timestep
    (tmp_path / "nodt.xml").write_text(re.sub(r'timestep="[^"]*"', "", xml))
    rc, _ = _main(
        capsys,
        "run",
        "manipulator",
        "--mjcf",
        str(tmp_path / "nodt.xml"),
        "--duration",
        "0.02",
        "--no-progress",
        "--out",
        str(tmp_path / "nodt"),
    )
    assert rc == 0
    for name, (text, has) in variants.items():
        assert text != xml, name
        (tmp_path / name).write_text(text)
        _one_line(
            capsys,
            "run",
            "manipulator",
            "--mjcf",
            str(tmp_path / name),
            "--duration",
            "0.05",
            "--out",
            str(tmp_path / "r"),
            has=[has],
        )
    bad = os.fsdecode(bytes(tmp_path / "x") + b"\xff.xml")
    Path(bad).write_text(xml)
    _one_line(capsys, "run", "manipulator", "--mjcf", bad, "--out", str(tmp_path / "r"), has=["not UTF-8"])
    assert not list(tmp_path.glob("r*"))


def test_force_overwrites_and_help_says_so(tmp_path, capsys):
    out = tmp_path / "l.json"
    out.write_text("old")
    _one_line(capsys, "layout", "manipulator", "-o", str(out), has=["--force"])
    assert out.read_text() == "old"
    rc, _ = _main(capsys, "layout", "manipulator", "-o", str(out), "--force")
    assert rc == 0 and json.loads(out.read_text())
    for cmd in ("render", "plot", "layout"):
        with pytest.raises(SystemExit):
            cli.main([cmd, "--help"])
        assert "--force" in capsys.readouterr().out


# --- folders that are not the study's --------------------------------------------------------


@pytest.mark.slow
def test_sweep_never_writes_into_a_users_folder_or_another_specs(tmp_path, capsys):
    user = tmp_path / "mine"
    user.mkdir()
    (user / "results.csv").write_text("my table\n")
    (user / "status.json").write_text("{}\n")
    before = _snapshot(user)
    spec = _spec_file(tmp_path / "a.toml", name="a")
    _one_line(capsys, "sweep", str(spec), "--out", str(user), "--no-progress", has=["not a sweep folder"])
    assert _snapshot(user) == before

    out = tmp_path / "sweep"
    run_sweep(parse_spec(spec.read_text(), source="a.toml"), workers=1, progress=False, out=out)
    done = _snapshot(out)
    other = _spec_file(tmp_path / "b.toml", name="b", k1=(4.0,))
    _one_line(capsys, "sweep", str(other), "--out", str(out), "--no-progress", has=["another spec", "'a'"])
    assert _snapshot(out) == done
    # the same spec resumes (nothing to run) and leaves an equal table
    rc, _ = _main(capsys, "sweep", str(spec), "--out", str(out), "--no-progress")
    assert rc == 0 and len(_rows(out)) == 2


@pytest.mark.slow
def test_results_have_each_column_once(tmp_path):
    spec = parse_spec(
        {
            "name": "seeds",
            "plant": "manipulator",
            "duration": 0.05,
            "variants": [{"name": "a", "seed": 1}, {"name": "b", "seed": 2}],
        }
    )
    run_sweep(spec, workers=1, progress=False, out=tmp_path / "s")
    header = (tmp_path / "s" / "results.csv").read_text().splitlines()[0].split(",")
    assert len(header) == len(set(header)) and header.count("seed") == 1
    assert [r["seed"] for r in _rows(tmp_path / "s")] == ["1", "2"]
    # 0.05 s runs never reach the objective's window (rms after 4 s): nothing is ranked by it
    from umsnn_mj.studies.summary import summarize

    summarize(tmp_path / "s", echo=False)
    text = next((tmp_path / "s").rglob("summary.md")).read_text()
    assert "No candidate ranked" in text and "## Best candidates (top" not in text


def test_report_goes_beside_a_users_run(tmp_path, capsys):
    from umsnn_mj.viz import report

    root = tmp_path / "rep"
    (root / "manipulator-default").mkdir(parents=True)
    (root / "manipulator-default" / "config.json").write_text('{"mine": true}\n')
    (root / "manipulator-default" / "notes.md").write_text("my notes\n")
    (root / "REPORT.md").write_text("an earlier report\n")
    before = _snapshot(root / "manipulator-default")
    run = report.ReportRun(
        name="manipulator-default",
        plant="manipulator",
        preset="default",
        overrides=["sim.duration=0.05"],
        label="default",
    )
    log = report._ensure(run, root, progress=False)
    assert log == root / "manipulator-default-2" / "log.mcap" and log.is_file()
    assert _snapshot(root / "manipulator-default") == before
    assert "did not create" in capsys.readouterr().err
    assert report._ensure(run, root, progress=False) == log  # reused, nothing new
    # a non-empty folder that holds no report is refused outright
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("x")
    with pytest.raises(ConfigError, match="holds no report"):
        report.claim_root(foreign)


def test_robustness_refuses_a_users_folder(tmp_path, capsys):
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.md").write_text("x")
    _one_line(
        capsys,
        "robustness",
        "manipulator",
        "--out",
        str(user),
        "--quick",
        has=["holds no manipulator robustness study"],
    )
    assert _snapshot(user) == {"notes.md": b"x"}


# --- locks -----------------------------------------------------------------------------------


def test_a_stale_lock_is_taken_over(tmp_path, capsys):
    """A lock file still locked (by an orphan) whose recorded owner is gone."""
    out = tmp_path / "s"
    out.mkdir()
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], check=False, capture_output=True, text=True
    ).stdout.strip()
    (out / ".lock").write_text(dead + "\n")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            (
                "import fcntl, sys, time; f = open(sys.argv[1], 'a'); fcntl.flock(f, fcntl.LOCK_EX); "
                "print('locked', flush=True); time.sleep(60)"
            ),
            str(out / ".lock"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        spec = parse_spec(SHORT_SPEC.format(name="s", duration=0.05, k1="2.0"))
        run_sweep(spec, workers=1, progress=False, out=out)
        assert f"held for process {dead}, which is gone" in capsys.readouterr().err
        assert len(_rows(out)) == 1
    finally:
        holder.kill()
        holder.wait()


def test_a_live_lock_is_respected(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    (out / ".lock").write_text(f"{os.getpid()}\n")
    import fcntl

    with open(out / ".lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        spec = parse_spec(SHORT_SPEC.format(name="s", duration=0.05, k1="2.0"))
        with pytest.raises(SweepError, match="another sweep"):
            run_sweep(spec, workers=1, progress=False, out=out)


# --- full and read-only file systems ---------------------------------------------------------


@pytest.mark.slow
def test_full_disk_while_writing_rows(tmp_path):
    disk = tmp_path / "disk"
    if not _mount(disk, "size=1m"):
        pytest.skip("cannot mount a tmpfs here (needs root / CAP_SYS_ADMIN)")
    try:
        spec = parse_spec(
            SHORT_SPEC.format(name="full", duration=0.05, k1=", ".join(str(2 + i / 10) for i in range(12)))
        )
        filler = disk / "filler"
        with open(filler, "wb") as f:  # leave about 30 kB: the manifest and a few rows fit
            try:
                f.write(b"\0" * (1024 * 1024 - 40 * 1024))
            except OSError:
                pass
        with pytest.raises(SweepError) as exc:
            run_sweep(spec, workers=1, progress=False, out=disk / "s")
        msg = str(exc.value)
        assert "\n" not in msg and "no space left" in msg and "rerun" in msg, msg
        left = [p.name for p in disk.rglob("*") if p.name.endswith(".tmp")]
        assert left == [], left
        filler.unlink()
        run_sweep(spec, workers=1, progress=False, out=disk / "s")  # resumes
        rows = _rows(disk / "s")
        assert sorted(int(r["index"]) for r in rows) == list(range(12))
    finally:
        _umount(disk)


def test_read_only_folders(tmp_path, capsys, monkeypatch):
    ro = tmp_path / "ro"
    if not _mount(ro, "ro,size=64k"):
        pytest.skip("cannot mount a read-only tmpfs here (needs root / CAP_SYS_ADMIN)")
    try:
        monkeypatch.chdir(tmp_path)
        spec = _spec_file(tmp_path / "s.toml")
        for argv in (
            ("sweep", spec, "--out", ro / "s"),
            ("robustness", "manipulator", "--out", ro / "r", "--quick"),
            ("layout", "manipulator", "-o", ro / "l.json"),
            ("render", tmp_path / "x.mcap", "-o", ro / "v.mp4"),
            ("plot", tmp_path / "x.mcap", "-o", ro / "figs"),
            ("crosscheck", "manipulator", "--json", ro / "c.json"),
            ("run", "manipulator", "--duration", "0.05", "--out", ro / "run"),
        ):
            _one_line(capsys, *map(str, argv), has=["read-only" if argv[0] != "run" else "Read-only"])
    finally:
        _umount(ro)


# --- outputs that say what they are ----------------------------------------------------------


def _short_log(path: Path, plant="manipulator", xml_of=None) -> Path:
    """A 0.05 s log of ``plant``; with ``xml_of``, the MJCF attached is that plant's (a log
    relabelled by hand)."""
    from umsnn_mj.sim.run import resolve_config, simulate_logged
    from umsnn_mj.sim.runner import build_model

    cfg = resolve_config(plant, "default", ["sim.duration=0.05"])
    model, xml = build_model(cfg, return_xml=True)
    if xml_of is not None:
        _, xml = build_model(resolve_config(xml_of, "default", ["sim.duration=0.05"]), return_xml=True)
    simulate_logged(cfg, path, model=model, xml=xml)
    return path


def test_relabelled_log_is_refused(tmp_path, capsys):
    log = _short_log(tmp_path / "relabelled.mcap", plant="vibro-cart", xml_of="manipulator")
    for argv in (("plot", log, "-o", tmp_path / "figs"), ("render", log, "-o", tmp_path / "v.mp4")):
        _one_line(capsys, *map(str, argv), has=["says plant vibro-cart", "manipulator model"])
    assert not (tmp_path / "figs").exists() and not (tmp_path / "v.mp4").exists()


def test_plot_refuses_existing_figures(tmp_path, capsys):
    from umsnn_mj.viz.figures import figure_specs

    log = _short_log(tmp_path / "ok.mcap")
    figs = tmp_path / "f"
    figs.mkdir()
    mine = figs / f"{figure_specs('manipulator')[0].stem}.png"
    mine.write_bytes(b"my figure")
    _one_line(capsys, "plot", str(log), "-o", str(figs), "--format", "png", has=["exists", "--force"])
    assert _snapshot(figs) == {mine.name: b"my figure"}


def test_diverged_run_has_no_settling_time():
    from umsnn_mj.sim.metrics import OnlineMetrics

    m = OnlineMetrics(plant="manipulator", dt=1e-3, settle_time=0.0, band=0.01)
    t = np.arange(3) * 1e-3
    q = np.zeros((3, 2))
    m.update(0, t, q, q, np.zeros(3), np.zeros(3), np.zeros(3))
    assert m.result()["settling_time_q1"] == 0.0  # inside the band from the start
    r = m.result(diverged=True, t_diverged=0.003)
    assert r["settling_time_q1"] is None and r["settling_time_q2"] is None


def test_log_rate_stored_as_used(tmp_path, capsys):
    out = tmp_path / "r"
    rc, _ = _main(
        capsys, "run", "manipulator", "--duration", "0.05", "--log-rate", "1e9", "--no-progress", "--out", str(out)
    )
    assert rc == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["log"]["rate_hz"] == 1000.0 and cfg["requested"] == {"log.rate_hz": 1e9}
    from umsnn_mj.log import read_log

    meta = read_log(out / "log.mcap").config
    assert meta["log"]["rate_hz"] == 1000.0 and meta["sampling"]["requested_rate_hz"] == 1e9


def test_scorecard_says_its_duration():
    from umsnn_mj.studies.robustness import markdown

    card = {"plant": "manipulator", "task": "t", "laws": {}, "families": {}, "duration": 5.0, "task_duration": 60.0}
    assert "rollouts of 5 s, shorter than the task's 60 s" in markdown(card)
    card["duration"] = 60.0
    assert "Rollouts of 60 s each." in markdown(card) and "Warning" not in markdown(card)


# --- signals ---------------------------------------------------------------------------------


def test_signal_during_the_last_chunk_is_not_dropped(tmp_path):
    """The loop asks stop() before each chunk; a signal that comes after that (during the
    last chunk) still marks the run stopped: the folder is .incomplete, the log says so."""
    from umsnn_mj.log import read_log
    from umsnn_mj.sim.run import resolve_config, run_to_dir

    calls = []

    def stop():
        calls.append(1)
        return None if len(calls) == 1 else "SIGHUP"

    cfg = resolve_config("manipulator", "default", ["sim.duration=0.2"])
    d, rollout, _ = run_to_dir(cfg, out=tmp_path / "r", progress=False, stop=stop)
    assert d == tmp_path / "r.incomplete" and rollout.stopped_by == "SIGHUP"
    assert rollout.n_steps == 200  # every step was done and kept
    st = read_log(d / "log.mcap").status
    assert st["finished"] is False and st["stopped_by"] == "SIGHUP"


def _sweep_cmd(spec: Path, out: Path) -> list[str]:
    return ["sweep", str(spec), "--out", str(out), "--no-progress", "--workers", "2"]


def _stop_sweep_and_resume(tmp_path, sig, rng):
    spec = _spec_file(tmp_path / f"sig{int(sig)}.toml", name="sig", duration=4.0, k1=[2 + i / 4 for i in range(8)])
    out = tmp_path / "out"
    p = _cli(*_sweep_cmd(spec, out))
    manifest = out / "manifest.json"
    deadline = time.time() + 60
    while not manifest.exists() and time.time() < deadline and p.poll() is None:
        time.sleep(0.02)
    time.sleep(rng.uniform(0.0, 2.0))  # anywhere: pool start, rollouts, row writes
    t0 = time.time()
    p.send_signal(sig)
    _, err = p.communicate(timeout=30)
    took = time.time() - t0
    time.sleep(0.3)
    assert _alive_with(str(spec)) == [], "a worker outlived its sweep"
    if p.returncode != 0:  # 0: the sweep had finished before the signal came
        expect = {signal.SIGTERM: 143, signal.SIGHUP: 129, signal.SIGINT: 130, signal.SIGKILL: -9}[sig]
        assert p.returncode == expect, err
        assert took < 3.0, took  # 1-2 s asked; slack for a loaded 2-core machine
    if sig != signal.SIGKILL and p.returncode != 0:
        assert "rerun the same command to resume" in err
        status = json.loads((out / "status.json").read_text())
        assert status["rows_finished"] == len(_rows(out))
    r = _cli(*_sweep_cmd(spec, out))
    _, err2 = r.communicate(timeout=120)
    assert r.returncode == 0, err2
    rows = _rows(out)
    assert sorted(int(x["index"]) for x in rows) == list(range(8))  # every row exactly once
    assert json.loads((out / "status.json").read_text())["complete"] is True


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name)
def test_sweep_stopped_at_a_random_point_resumes(tmp_path, sig):
    _stop_sweep_and_resume(tmp_path, sig, random.Random())


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGINT], ids=lambda s: s.name)
def test_sweep_stopped_by_other_signals_resumes(tmp_path, sig):
    _stop_sweep_and_resume(tmp_path, sig, random.Random())


@pytest.mark.slow
def test_rerun_killed_keeps_the_previous_table(tmp_path):
    """A complete sweep, extended by more rows and killed: the earlier results.csv and
    status.json stay as they were until a new one replaces them."""
    spec = _spec_file(tmp_path / "x.toml", name="x", duration=0.05, k1=(2.0, 3.0))
    out = tmp_path / "out"
    run_sweep(parse_spec(spec.read_text()), workers=1, progress=False, out=out)
    before = {n: (out / n).read_bytes() for n in ("results.csv", "status.json")}
    (out / "rows" / next(p.name for p in (out / "rows").iterdir())).unlink()  # one to redo
    p = _cli(*_sweep_cmd(spec, out))
    time.sleep(0.3)
    p.kill()
    p.wait()
    assert (out / "results.csv").exists() and (out / "status.json").exists()
    now = {n: (out / n).read_bytes() for n in ("results.csv", "status.json")}
    assert now == before or json.loads(now["status.json"])["complete"] is True


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_robustness_stopped_at_a_random_point_resumes(tmp_path, sig):
    args = [
        "robustness",
        "manipulator",
        "--quick",
        "--laws",
        "pd",
        "--duration",
        "0.5",
        "--seeds",
        "1",
        "--out",
        str(tmp_path / "rob"),
        "--no-progress",
        "--workers",
        "2",
    ]
    p = _cli(*args)
    man = tmp_path / "rob" / "sweep" / "manifest.json"
    while not man.exists() and p.poll() is None:
        time.sleep(0.02)
    time.sleep(random.uniform(0.0, 3.0))
    t0 = time.time()
    p.send_signal(sig)
    p.communicate(timeout=30)
    assert p.returncode in (0, {signal.SIGKILL: -9, signal.SIGTERM: 143, signal.SIGHUP: 129}[sig])
    assert p.returncode == 0 or time.time() - t0 < 3.0
    time.sleep(0.3)
    assert _alive_with(str(tmp_path / "rob")) == []
    r = _cli(*args)
    _, err = r.communicate(timeout=300)
    assert r.returncode == 0, err
    rows = _rows(tmp_path / "rob" / "sweep")
    n = len(json.loads(man.read_text())["jobs"])
    assert sorted(int(x["index"]) for x in rows) == list(range(n))
    assert (tmp_path / "rob" / "scorecard.md").is_file()


@pytest.mark.slow
def test_run_sighup_early_is_honoured(tmp_path):
    out = tmp_path / "r"
    p = _cli("run", "manipulator", "--duration", "10", "--no-progress", "--out", out)
    while not out.with_name("r.partial").exists() and p.poll() is None:
        time.sleep(0.02)
    time.sleep(0.5)
    t0 = time.time()
    p.send_signal(signal.SIGHUP)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 129, err
    assert time.time() - t0 < 5.0  # the 10 s arm run is one chunk (~1-2 s of compute here)
    assert out.with_name("r.incomplete").is_dir() and not out.exists()


@pytest.mark.slow
def test_live_realtime_stops_at_once(tmp_path):
    out = tmp_path / "r"
    p = _cli(
        "run", "manipulator", "--duration", "10", "--no-progress", "--out", out, "--live", "--port", "0", "--realtime"
    )
    line = p.stderr.readline()
    assert line.startswith("live:"), line
    time.sleep(2.0)
    t0 = time.time()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 143, err
    assert time.time() - t0 < 2.0
    assert out.with_name("r.incomplete").is_dir()


def test_render_frame_count_is_checked_first(tmp_path, capsys):
    log = _short_log(tmp_path / "ok.mcap")
    _one_line(capsys, "render", str(log), "-o", str(tmp_path / "v.mp4"), "--fps", "1e8", has=["frames", "limit"])
    _one_line(capsys, "render", str(log), "-o", str(tmp_path / "v.mp4"), "--fps", "0", has=["--fps"])
    assert not (tmp_path / "v.mp4").exists()


@pytest.mark.slow
def test_render_stopped_leaves_no_video(tmp_path):
    from umsnn_mj.viz import gl

    if gl.backend_available() is None:
        pytest.skip(f"no working headless OpenGL: {gl.INSTALL_HINT}")
    from umsnn_mj.sim.run import resolve_config, simulate_logged

    log = tmp_path / "long.mcap"
    simulate_logged(resolve_config("manipulator", "default", ["sim.duration=20"]), log)
    out = tmp_path / "v.mp4"
    p = _cli("render", log, "-o", out, "--no-progress")
    time.sleep(random.uniform(1.5, 3.0))  # start-up (imports, GL context) and some frames
    t0 = time.time()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 143, err
    assert time.time() - t0 < 3.0
    assert not out.exists()


@pytest.mark.slow
def test_report_stopped_keeps_its_runs(tmp_path):
    root = tmp_path / "rep"
    args = ["report", "--quick", "--out", root, "--no-progress"]
    p = _cli(*args)
    while not (root / "report-runs.json").exists() and p.poll() is None:
        time.sleep(0.05)
    time.sleep(random.uniform(0.5, 3.0))
    t0 = time.time()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 143, err
    assert time.time() - t0 < 3.0
    assert not list(root.glob("*.partial"))  # a stopped run is named .incomplete
    owned = set(json.loads((root / "report-runs.json").read_text())["created"])
    runs = {p.name.removesuffix(".incomplete") for p in root.iterdir() if p.is_dir()} - {"figures"}
    assert runs and runs <= owned  # every run folder is one the report created


def test_a_run_that_blows_up_at_once_ends_in_one_line(tmp_path, capfd):
    """Non-finite values from the first step: one line (exit 3), no MuJoCo warning on the
    terminal, metrics.json valid JSON with nulls, the folder named as final."""
    out = tmp_path / "r"
    rc = cli.main(
        [
            "run",
            "manipulator",
            "--set",
            "qd0=1e200,0",
            "--set",
            "sim.tau_max=1e300",
            "--duration",
            "0.3",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    o, e = capfd.readouterr()
    assert rc == 3
    lines = [ln for ln in e.splitlines() if ln.strip()]
    assert len(lines) == 1 and "diverged" in lines[0], lines
    assert "WARNING" not in o + e and "RuntimeWarning" not in e
    m = json.loads((out / "metrics.json").read_text())
    assert m["diverged"] is True and m["settling_time_q1"] is None
