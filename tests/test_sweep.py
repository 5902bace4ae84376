"""Sweeps: the example specs run locally and on Ray with identical rows, resume after kill -9,
malformed specs rejected before any rollout, summaries drawn."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.studies import expand, load_spec, parse_spec, run_sweep, summarize
from umsnn_mj.studies.sweep import WALL_COLUMNS, read_row, summarize_cli, sweep_cli

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
# short rollouts: 0.3 s of the manipulator, metrics from 0.1 s on
SHORT = {"duration": 0.3, "base.sim.settle_time": 0.1}
MC_N = 5  # Monte-Carlo draws in the tests (the example has 32)


def _spec(name: str, out: Path, **changes):
    return load_spec(EXAMPLES / name, changes={**SHORT, "out": str(out), **changes})


def _rows(results: Path) -> list[dict]:
    with open(results, newline="") as f:
        return list(csv.DictReader(f))


def _without_wall(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows]


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The 2-D gain grid and the +-20 % Monte-Carlo, run locally on 2 workers."""
    root = tmp_path_factory.mktemp("local")
    out = {}
    for name, ch in (("gain_grid.toml", {}), ("monte_carlo.toml", {"monte_carlo.n": MC_N})):
        spec = _spec(name, root / name, **ch)
        stats: dict = {}
        out[name] = (spec, run_sweep(spec, workers=2, progress=False, stats=stats), stats)
    return out


@pytest.mark.slow
def test_gain_grid_rows(local):
    spec, results, stats = local["gain_grid.toml"]
    rows = _rows(results)
    assert stats["ran"] == 30 and stats["complete"] and len(rows) == 30
    assert [int(r["index"]) for r in rows] == list(range(30))
    assert list(rows[0])[:4] == ["index", "variant", "controller.beta_m", "controller.rho"]
    assert list(rows[0])[-1] == "wall_time_s" and "key" in rows[0] and "diverged" in rows[0]
    # expansion order: the first grid key outermost
    assert [(float(r["controller.beta_m"]), float(r["controller.rho"])) for r in rows[:6]] == [
        (2.0, 0.05),
        (2.0, 0.1),
        (2.0, 0.5),
        (2.0, 1.0),
        (2.0, 5.0),
        (5.0, 0.05),
    ]
    assert len({r["key"] for r in rows}) == 30
    for r in rows:
        assert r["diverged"] == "False" and np.isfinite(float(r["rms_q2"]))
        row = read_row(results.parent, r["key"])
        assert row["config"]["sim"]["duration"] == 0.3 and row["n_steps"] == 300
        assert row["config"]["controller"]["beta_m"] == float(r["controller.beta_m"])
    assert (results.parent / "status.json").is_file()


def test_monte_carlo_draws(local):
    spec, results, _ = local["monte_carlo.toml"]
    rows = _rows(results)
    assert len(rows) == 2 * MC_N and [r["variant"] for r in rows] == ["paper"] * MC_N + ["computed-torque"] * MC_N
    fields = ("m1", "m2", "lc1", "lc2", "I1", "I2", "c1", "c2")
    for r in rows:
        for f in fields:
            assert -20 <= float(r[f"model_error_pct.{f}"]) <= 20
        row = read_row(results.parent, r["key"])
        nominal = row["config"]["params"]
        assert nominal["m2"] == 2.0  # the controller keeps the nominal model
        assert row["config"]["model_error_pct"]["m2"] == float(r["model_error_pct.m2"])
    # common random numbers: draw i is the same for both laws
    a = [[r[f"model_error_pct.{f}"] for f in fields] for r in rows[:MC_N]]
    b = [[r[f"model_error_pct.{f}"] for f in fields] for r in rows[MC_N:]]
    assert a == b and len({tuple(x) for x in a}) == MC_N
    # more draws extend the same sequence (so a rerun with a larger n resumes)
    more = expand(_spec("monte_carlo.toml", results.parent, **{"monte_carlo.n": MC_N + 2}))
    assert [j.key for j in more[:MC_N]] == [r["key"] for r in rows[:MC_N]]


@pytest.mark.slow
def test_ray_gives_identical_rows(local, tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'umsnn-mj[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        for name, (spec, results, _) in local.items():
            got = run_sweep(spec, backend="ray", progress=False, out=tmp_path / name)
            assert _without_wall(_rows(got)) == _without_wall(_rows(results)), name
            assert _rows(got)[0]["wall_time_s"] != ""
    finally:
        ray.shutdown()


def test_rerun_skips_finished_rows(local):
    spec, results, _ = local["gain_grid.toml"]
    before = _rows(results)
    stats: dict = {}
    run_sweep(spec, workers=2, progress=False, stats=stats)
    assert stats["ran"] == 0 and stats["skipped"] == 30
    assert _rows(results) == before  # wall times too: the rows were not rerun


@pytest.mark.slow
def test_unfinished_or_corrupt_row_is_rerun(tmp_path):
    spec = parse_spec(
        {"plant": "manipulator", "duration": 0.2, "out": str(tmp_path), "grid": {"controller.K1": [1.0, 2.0, 3.0]}},
        source="t",
    )
    run_sweep(spec, workers=1, progress=False)
    keys = [j.key for j in expand(spec)]
    (tmp_path / "rows" / f"{keys[0]}.json").write_text('{"key": "')  # a torn write
    (tmp_path / "rows" / f"{keys[1]}.json").unlink()
    (tmp_path / "rows" / f"{keys[2]}.json.123.tmp").write_text("partial")
    stats: dict = {}
    run_sweep(spec, workers=1, progress=False, stats=stats)
    assert stats["ran"] == 2 and stats["complete"]
    assert sorted(p.name for p in (tmp_path / "rows").iterdir()) == sorted(f"{k}.json" for k in keys)


def test_identical_configs_run_once_and_fill_every_row(tmp_path):
    spec = parse_spec(
        {
            "plant": "manipulator",
            "duration": 0.2,
            "out": str(tmp_path),
            "variants": [{"name": "paper"}, {"name": "same", "controller": {"K1": 2.0}}, {"name": "pd", "law": "pd"}],
        },
        source="t",
    )
    stats: dict = {}
    rows = _rows(run_sweep(spec, workers=1, progress=False, stats=stats))
    assert stats["ran"] == 2 and [r["variant"] for r in rows] == ["paper", "same", "pd"]
    assert rows[0]["key"] == rows[1]["key"] != rows[2]["key"]
    assert rows[0]["controller.K1"] == rows[1]["controller.K1"] == "2.0"


KILL_SCRIPT = """
import sys
from umsnn_mj.studies import load_spec, run_sweep
if __name__ == "__main__":
    spec = load_spec(sys.argv[1], changes={"duration": 10.0, "out": sys.argv[2]})
    run_sweep(spec, workers=2, progress=False)
"""


@pytest.mark.slow
def test_kill_midway_then_rerun_completes_once(tmp_path):
    script = tmp_path / "sweep_job.py"
    script.write_text(textwrap.dedent(KILL_SCRIPT))
    out = tmp_path / "out"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(
            filter(None, [str(Path(__file__).resolve().parent.parent), os.environ.get("PYTHONPATH")])
        ),
    }
    p = subprocess.Popen(
        [sys.executable, str(script), str(EXAMPLES / "gain_grid.toml"), str(out)], env=env, start_new_session=True
    )
    rows_dir = out / "rows"
    t0 = time.monotonic()
    n_at_kill = 0
    try:
        while time.monotonic() - t0 < 60 and p.poll() is None:
            if rows_dir.is_dir():
                n_at_kill = sum(1 for f in rows_dir.iterdir() if f.suffix == ".json")
                if n_at_kill >= 3:
                    break
            time.sleep(0.01)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)  # the sweep and its workers, as on machine loss
        p.wait()
    assert p.returncode == -signal.SIGKILL, "the sweep finished before it could be killed"
    assert 3 <= n_at_kill < 30
    assert not (out / "results.csv").exists()
    spec = load_spec(EXAMPLES / "gain_grid.toml", changes={"duration": 10.0, "out": str(out)})
    stats: dict = {}
    results = run_sweep(spec, workers=2, progress=False, stats=stats)
    rows = _rows(results)
    assert stats["skipped"] >= n_at_kill and stats["skipped"] + stats["ran"] == 30
    assert len(rows) == 30 and [int(r["index"]) for r in rows] == list(range(30))
    assert len({r["key"] for r in rows}) == 30
    assert sorted(p.name for p in rows_dir.iterdir()) == sorted(f"{r['key']}.json" for r in rows)
    assert json.loads((out / "status.json").read_text())["complete"] is True


BASE = """
plant = "manipulator"
duration = 0.2
[grid]
"controller.K1" = [1.0, 2.0]
"""


@pytest.mark.parametrize(
    "text, field",
    [
        (BASE + "grdi = [3]\n", "grdi"),  # inside [grid]: not a config key
        ('plant = "manipulator"\ncolour = "red"\n', "colour"),
        ('plant = "manipulator"\nduration = "long"\n', "duration"),
        ('plant = "manipulator"\n[grid]\n"controller.K1" = 3\n', "grid.controller.K1"),
        ('plant = "manipulator"\n[grid]\n"controller.K1" = []\n', "grid.controller.K1"),
        ('plant = "manipulator"\n[grid]\n"controller.K1" = [1.0, -1.0]\n', "grid.controller.K1[1]"),
        ('plant = "manipulator"\n[grid]\n"controller.K1" = [1.0, "big"]\n', "grid.controller.K1[1]"),
        ('plant = "manipulator"\n[grid]\ncontroller.K9 = [1.0]\n', "controller.K9"),
        (
            'plant = "manipulator"\n[random]\nn = 2\n"controller.K1" = { low = 4.0, high = 1.0 }\n',
            "random.controller.K1",
        ),
        (
            'plant = "manipulator"\n[random]\nn = 2\n"controller.K1" = { lo = 1.0, high = 4.0 }\n',
            "random.controller.K1.lo",
        ),
        ('plant = "manipulator"\n[random]\nn = 0\n"controller.K1" = { low = 1.0, high = 4.0 }\n', "random.n"),
        ('plant = "manipulator"\n[monte_carlo]\nn = "ten"\nm1 = { pct = 20 }\n', "monte_carlo.n"),
        ('plant = "manipulator"\n[monte_carlo]\nn = 3\nmass = { pct = 20 }\n', "monte_carlo.mass"),
        ('plant = "manipulator"\n[monte_carlo]\nn = 3\nm1 = { pct = 150 }\n', "monte_carlo.m1.pct"),
        ('plant = "manipulator"\n[monte_carlo]\nn = 3\nm1 = { choices = [] }\n', "monte_carlo.m1.choices"),
        ('plant = "manipulator"\n[monte_carlo]\nn = 40\nm1 = { sigma = 90 }\n', "model_error_pct.m1"),
        ('plant = "manipulator"\nmetrics = ["rms_q7"]\n', "metrics[0]"),
        ('plant = "manipulator"\nlogs = "yes"\n', "logs"),
        ('plant = "manipulator"\n[[variants]]\nname = "x"\nlaw = "lqr"\n', "variants.x.law"),
        ('plant = "manipulator"\n[[variants]]\nlaw = "pd"\n', "variants[0].name"),
        ('plant = "manipulator"\n[grid]\nlaw = ["pd"]\n[[variants]]\nname = "x"\nlaw = "pd"\n', "variants.x.law"),
        ('plant = "robot"\n', "plant"),
        ('plant = "manipulator"\npreset = "fast"\n', "preset"),
        ('plant = "manipulator"\n[grid\n', "not valid TOML"),
    ],
)
def test_malformed_spec_rejected_before_any_rollout(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(f'out = "{tmp_path / "out"}"\n' + text)
    with pytest.raises(ConfigError) as e:
        run_sweep(path, progress=False)
    msg = str(e.value)
    assert "\n" not in msg and field in msg and msg.startswith("bad.toml"), msg
    assert not (tmp_path / "out").exists()  # nothing was written, nothing ran


def test_random_draws_and_variants():
    spec = parse_spec(
        {
            "plant": "manipulator",
            "duration": 0.2,
            "random": {
                "n": 6,
                "seed": 4,
                "controller.K1": {"low": 1.0, "high": 4.0},
                "controller.Gamma": {"low": 0.5, "high": 16.0, "log": True},
                "controller.n_nodes": {"low": 5, "high": 7},
                "controller.sign": {"choices": ["sgn", "tanh"]},
                "controller": {"eta0": {"mean": 0.5, "sigma": 0.1}},
            },
            "variants": [
                {"name": "paper"},
                {"name": "t1", "preset": "theorem1"},
                {"name": "no-xi", "controller": {"use_xi": False}},
            ],
        },
        source="t",
    )
    jobs = expand(spec)
    assert len(jobs) == 18 and [j.variant for j in jobs[::6]] == ["paper", "t1", "no-xi"]
    for j in jobs:
        p = j.params
        assert 1 <= p["controller.K1"] <= 4 and 0.5 <= p["controller.Gamma"] <= 16
        assert p["controller.n_nodes"] in (5, 6, 7) and p["controller.sign"] in ("sgn", "tanh")
        assert j.config.controller.K1 == p["controller.K1"]
    assert jobs[6].config.controller.theorem == 1 and jobs[0].config.controller.theorem == 2
    assert jobs[12].config.controller.use_xi is False
    # the same draws for every variant, and the same spec gives the same keys
    assert [j.params["controller.K1"] for j in jobs[:6]] == [j.params["controller.K1"] for j in jobs[6:12]]
    assert [j.key for j in expand(parse_spec(spec.raw, source="t"))] == [j.key for j in jobs]


def test_schema_example_in_docstring_parses():
    import umsnn_mj.studies.spec as spec_mod

    doc = spec_mod.__doc__
    block = doc.split("::\n", 1)[1].split("\nMetrics", 1)[0]
    full = spec_mod._parse(tomllib.loads(textwrap.dedent(block)), "docstring", "doc")
    assert spec_mod.n_rollouts(full) == 4 * 9 * 16 * 32
    spec = parse_spec(
        textwrap.dedent(block),
        source="docstring",  # fewer draws: quicker
        changes={"random.n": 2, "monte_carlo.n": 3},
    )
    assert len(expand(spec)) == 4 * 9 * 2 * 3
    mc = expand(spec)[0].params
    assert 0 <= mc["model_error_pct.c1"] <= 50 and isinstance(mc["model_error_pct.c1"], float)


@pytest.mark.slow
def test_summarize_writes_figures_and_table(local, capsys):
    spec, results, _ = local["gain_grid.toml"]
    files = summarize(results.parent)
    names = {p.name for p in files}
    assert {"success_rate.png", "metrics_boxplot.png", "heatmap_base.png", "summary.md"} <= names
    assert all(p.stat().st_size > 0 for p in files)
    md = (results.parent / "summary" / "summary.md").read_text()
    assert "Best candidates" in md and "beta_m" in md
    assert "best candidates by rms_q2" in capsys.readouterr().out
    import matplotlib.pyplot as plt

    assert plt.get_fignums() == []
    spec, results, _ = local["monte_carlo.toml"]
    files = summarize(results.parent, echo=False)
    assert "worst max_q2" in (results.parent / "summary" / "summary.md").read_text()


@pytest.mark.slow
def test_cli_functions(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        f'plant = "manipulator"\nduration = 0.2\nout = "{tmp_path / "o"}"\nlogs = true\n'
        '[[variants]]\nname = "paper"\n[[variants]]\nname = "pd"\nlaw = "pd"\n'
    )
    assert sweep_cli(spec, backend="local", address=None, workers=2, plot=True, out=None, progress=False) == 0
    text = capsys.readouterr().out
    assert "2 rows" in text and "summary.md" in text
    from umsnn_mj.log import read_log

    rows = _rows(tmp_path / "o" / "results.csv")
    for r in rows:
        log = read_log(tmp_path / "o" / "logs" / f"{r['key']}.mcap")
        assert log.complete and len(log["/state"]["t"]) == 200
    assert summarize_cli(tmp_path / "o") == 0
