"""`umsnn-mj report` (quick mode): figures exist, the table's numbers are the logs' numbers."""

import json

import numpy as np
import pytest

from umsnn_mj.cli import main
from umsnn_mj.log import read_log
from umsnn_mj.viz.report import _f, log_metrics, plan


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["report", "--out", str(out), "--quick", "--no-progress"]) == 0
    return out


def test_report_written_with_figures(report):
    text = (report / "REPORT.md").read_text()
    assert "| claim (paper) |" in text and "Quick mode" in text
    for plant, figs in (("manipulator", ("fig03", "fig04", "fig05", "fig06", "fig07")),
                        ("vibro-cart", ("fig09", "fig10", "fig11", "fig12"))):
        names = {p.name for p in (report / "figures" / plant).iterdir()}
        for f in figs:
            assert any(n.startswith(f) and n.endswith(".png") for n in names), (plant, f)
            assert f"figures/{plant}/{f}" in text


def test_report_numbers_come_from_the_logs(report):
    saved = json.loads((report / "report.json").read_text())
    text = (report / "REPORT.md").read_text()
    for run in plan(quick=True):
        log = read_log(report / run.name / "log.mcap")
        m = log_metrics(log)
        for k in ("tau_min", "tau_max", "max_q1", "max_q2", "max_theta", "cart_displacement"):
            if k in m and m[k] is not None:
                assert saved[run.name][k] == pytest.approx(m[k], rel=0, abs=0)
        # the runs table shows this log's torque range
        assert f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}]" in text
    lit = log_metrics(read_log(report / "manipulator-paper-literal" / "log.mcap"))
    assert lit["diverged"] and f"diverged at {_f(lit['t_diverged'], ' s')}" in text


def test_report_reuses_finished_runs(report, capsys):
    before = {p: p.stat().st_mtime_ns for p in report.glob("*/log.mcap")}
    assert main(["report", "--out", str(report), "--quick", "--no-progress"]) == 0
    after = {p: p.stat().st_mtime_ns for p in report.glob("*/log.mcap")}
    assert before == after
