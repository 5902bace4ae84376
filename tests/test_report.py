"""`umsnn-mj report` (quick mode): figures exist, the table's numbers are the logs' numbers."""

import json

import pytest

from umsnn_mj.cli import main
from umsnn_mj.log import read_log
from umsnn_mj.viz.report import _f, log_metrics, plan


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["report", "--out", str(out), "--quick", "--no-progress"]) == 0
    return out


@pytest.mark.slow
def test_report_written_with_figures(report):
    text = (report / "REPORT.md").read_text()
    assert "| claim (paper) |" in text and "Quick mode" in text
    for plant, figs in (
        ("manipulator", ("fig03", "fig04", "fig05", "fig06", "fig07")),
        ("vibro-cart", ("fig09", "fig10", "fig11", "fig12")),
    ):
        names = {p.name for p in (report / "figures" / plant).iterdir()}
        for f in figs:
            assert any(n.startswith(f) and n.endswith(".png") for n in names), (plant, f)
            assert f"figures/{plant}/{f}" in text


def test_report_numbers_come_from_the_logs(report):
    saved = json.loads((report / "report.json").read_text())["runs"]
    text = (report / "REPORT.md").read_text()
    for run in plan(quick=True):
        log = read_log(report / run.name / "log.mcap")
        m = log_metrics(log)
        for k in ("tau_min", "tau_max", "max_q1", "max_q2", "max_theta", "cart_displacement"):
            if k in m and m[k] is not None:
                assert saved[run.name][k] == pytest.approx(m[k], rel=0, abs=0)
        # the runs table shows this log's torque range
        assert f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}]" in text
        if run.horizon == "long":  # thinned: the metrics still count every control step
            assert len(log["/state"]["t"]) < m["n_steps"]
    lit = log_metrics(read_log(report / "manipulator-paper-literal" / "log.mcap"))
    assert lit["diverged"] and f"diverged at {_f(lit['t_diverged'], ' s')}" in text


@pytest.mark.slow
def test_report_reuses_finished_runs(report, capsys):
    before = {p: p.stat().st_mtime_ns for p in report.glob("*/log.mcap")}
    assert main(["report", "--out", str(report), "--quick", "--no-progress"]) == 0
    after = {p: p.stat().st_mtime_ns for p in report.glob("*/log.mcap")}
    assert before == after


def test_report_has_the_long_horizon_rows_and_tolerances(report):
    text = (report / "REPORT.md").read_text()
    assert "all closed-loop signals are bounded, over 1 h" in text and "q2 tracks q2d, over 1 h" in text
    assert "about 7 cm in 6.6 s (+-15 %)" in text and "about [-20, 50] N m (+-15 %)" in text
    assert "**The NN claim:** no:" in text and "Lyapunov exponent" in text
    for name in ("nn_chi.png", "lyapunov.png", "manipulator_hour.png"):
        assert (report / "figures" / name).is_file(), name
        assert f"figures/{name}" in text, name
    extras = json.loads((report / "report.json").read_text())["extras"]
    assert extras["nn"]["ratio"] > 0.3 and extras["lyapunov"]["exponent"] is not None


def test_about_is_fifteen_percent():
    from umsnn_mj.viz.report import about

    assert about(0.0804, 0.07) and about(0.0596, 0.07)
    assert not about(0.0807, 0.07) and not about(0.0593, 0.07) and not about(None, 0.07)
