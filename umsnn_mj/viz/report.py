"""``umsnn-mj report``: every claim of the paper beside what we measure, from the logs.

Runs (or reuses) the presets of both plants, plus one run per deviation of the
default preset reverted to the print ("default minus d"), which shows whether d
is needed for a claim. Writes ``runs/report/REPORT.md`` with its figures. Every
number in the report is computed from the MCAP logs (``read_log``), never typed in.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsnn_mj.log import read_log
from umsnn_mj.sim.metrics import cart_cycle, compute_metrics

# Deviations of each default preset from the print: name -> overrides that revert it.
DEVIATIONS = {
    "manipulator": {
        "gravity off (horizontal plane)": ["params.gravity=printed", "controller.g_model=9.81"],
        "q1d ramped in over 3 s": ["reference.ramp=0"],
        "tanh instead of sgn": ["controller.sign=sgn"],
        "Y_c sign as derived": ["controller.regressor_sign=-1"],
        "projection labels of the proof": ["controller.projection=printed"],
    },
    "vibro-cart": {
        "2e-5 s step": ["sim.timestep=0.001"],
        "no cart disturbance (a2 = 0)": ["params.a2=0.2"],
        "tanh instead of sgn": ["controller.sign=sgn"],
        "projection labels of the proof": ["controller.projection=printed"],
    },
}

PRESETS = {"manipulator": ("paper-literal", "default", "theorem1"),
           "vibro-cart": ("paper-literal", "default")}


@dataclass
class ReportRun:
    name: str  # folder name under the report directory
    plant: str
    preset: str
    overrides: list[str]
    label: str


def plan(*, quick: bool = False) -> list[ReportRun]:
    runs = []
    for plant, presets in PRESETS.items():
        extra = _quick(plant) if quick else []
        for p in presets:
            runs.append(ReportRun(f"{plant}-{p}", plant, p, list(extra), p))
        for i, (dev, ov) in enumerate(DEVIATIONS[plant].items()):
            runs.append(ReportRun(f"{plant}-default-minus-{i}", plant, "default", [*extra, *ov],
                                  f"default without: {dev}"))
    return runs


def _quick(plant: str) -> list[str]:
    """Short runs for tests: 6 s of the arm, 1.5 s of the cart (metrics after 0.5 s)."""
    if plant == "manipulator":
        return ["sim.duration=6"]
    return ["sim.duration=1.5", "sim.settle_time=0.5"]


def _ensure(run: ReportRun, root: Path, progress: bool) -> Path:
    """Run unless root/name holds a finished run of exactly this config; return its log path."""
    from umsnn_mj.sim.run import resolve_config, run_to_dir

    cfg = resolve_config(run.plant, run.preset, run.overrides)
    d = root / run.name
    log = d / "log.mcap"
    if log.is_file() and (d / "config.json").is_file():
        if json.loads((d / "config.json").read_text()) == cfg.to_dict():
            return log
    if d.exists():
        import shutil

        shutil.rmtree(d)
    run_to_dir(cfg, out=d, progress=progress)
    return log


def nn_relative_error(log) -> float | None:
    """RMS(chi - chi_hat) / RMS(chi) over the run (1.0: chi_hat explains nothing)."""
    nn = log.topics.get("/nn")
    if not nn or len(nn["chi"]) == 0:
        return None
    chi, hat = nn["chi"], nn["chi_hat"]
    ok = np.isfinite(chi) & np.isfinite(hat)
    den = math.sqrt(float(np.mean(chi[ok] ** 2))) if ok.any() else 0.0
    return math.sqrt(float(np.mean((chi[ok] - hat[ok]) ** 2))) / den if den > 0 else None


def log_metrics(log) -> dict:
    """Metrics recomputed from a log alone (its config gives the settling window and band)."""
    sim = log.config.get("sim", {})
    cycle = cart_cycle(log.config.get("reference", {})) if log.plant == "vibro-cart" else None
    m = compute_metrics(log.topics, plant=log.plant, settle_time=float(sim.get("settle_time", 4.0)),
                        band=float(sim.get("band", 0.05)), diverged=bool(log.status.get("diverged")),
                        t_diverged=log.status.get("t_diverged"), cycle=cycle)
    m["nn_rel_error"] = nn_relative_error(log)
    return m


def _f(x, unit="", spec=".3g"):
    return "n/a" if x is None else f"{x:{spec}}{unit}"


# Each claim: (plant, text, paper's figure, measure(metrics) -> str, holds(metrics) -> bool)
def _claims():
    def conv(m):
        if m["diverged"]:
            return f"diverged at {_f(m['t_diverged'], ' s')}"
        return (f"max error after {m['settle_time']:g} s: q1 {_f(m['max_q1'], ' rad')}, "
                f"q2 {_f(m['max_q2'], ' rad')}")

    def torque(m):
        return f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}] N m" + (" (until divergence)" if m["diverged"] else "")

    def nn(m):
        return f"RMS(chi - chi_hat)/RMS(chi) = {_f(m['nn_rel_error'])}"

    def track(m):
        if m["diverged"]:
            return f"diverged at {_f(m['t_diverged'], ' s')}"
        return f"max theta error after {m['settle_time']:g} s: {_f(m['max_theta'], ' rad')}"

    def travel(m):
        d = m.get("cart_displacement")
        return f"{_f(None if d is None else 100 * d, ' cm')} in {m['t_end']:.3g} s"

    ok = lambda m: not m["diverged"]  # noqa: E731
    return [
        ("manipulator", "tracking error converges to a small set after about 4 s", "Fig. 4", conv,
         lambda m: ok(m) and m["max_q1"] is not None and m["max_q1"] < 0.05 and m["max_q2"] < 0.1),
        ("manipulator", "torque within about [-20, 50] N m", "Fig. 5", torque,
         lambda m: ok(m) and m["tau_min"] >= -20 and m["tau_max"] <= 50),
        ("manipulator", "the RBF network approximates chi(z)", "Figs. 6, 7", nn,
         lambda m: ok(m) and m["nn_rel_error"] is not None and m["nn_rel_error"] < 0.5),
        ("vibro-cart", "the pendulum tracks its reference", "Figs. 9, 10", track,
         lambda m: ok(m) and m["max_theta"] is not None and m["max_theta"] < 0.05),
        ("vibro-cart", "the cart travels about 7 cm in 6.6 s", "Fig. 11", travel,
         lambda m: ok(m) and m.get("cart_displacement", 0) > 0.02),
        ("vibro-cart", "the torque is bounded", "Fig. 12", torque,
         lambda m: ok(m) and max(abs(m["tau_min"]), abs(m["tau_max"])) < 10.0),
    ]


def build_report(root: str | Path = "runs/report", *, quick: bool = False, progress: bool = True,
                 formats=("png",)) -> Path:
    """Run or reuse every run of :func:`plan`, then write REPORT.md and figures under ``root``."""
    from umsnn_mj.viz.figures import plot_logs

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    runs = plan(quick=quick)
    logs, metrics = {}, {}
    for r in runs:
        path = _ensure(r, root, progress)
        logs[r.name] = read_log(path)
        metrics[r.name] = log_metrics(logs[r.name])
    figs = {}
    for plant, presets in PRESETS.items():
        # the working presets together; the literal one alone (its blow-up would squash the scale)
        chosen = [p for p in presets if p != "paper-literal"]
        figs[plant] = plot_logs([logs[f"{plant}-{p}"] for p in chosen], root / "figures" / plant,
                                formats=formats, labels=chosen)
        figs[plant] += plot_logs([logs[f"{plant}-paper-literal"]], root / "figures" / f"{plant}-literal",
                                 formats=formats, labels=["paper-literal"])
    text = _markdown(runs, metrics, figs, root, quick)
    tmp = root / "REPORT.md.tmp"
    tmp.write_text(text)
    os.replace(tmp, root / "REPORT.md")
    (root / "report.json").write_text(json.dumps(
        {n: {k: v for k, v in m.items()} for n, m in metrics.items()}, indent=2, sort_keys=True,
        default=str) + "\n")
    return root / "REPORT.md"


def _markdown(runs, metrics, figs, root: Path, quick: bool) -> str:
    lines = ["# Reproduction report", ""]
    lines.append("Every number below is computed from the MCAP log of the run named in the column "
                 "header (`umsnn-mj report` regenerates this file; the runs sit beside it).")
    if quick:
        lines.append("**Quick mode: shortened runs (6 s arm, 1.5 s cart); not the paper's durations.**")
    lines.append("")
    by_plant = {}
    for r in runs:
        by_plant.setdefault(r.plant, []).append(r)
    for plant, claims in (("manipulator", None), ("vibro-cart", None)):
        lines += [f"## {plant}", ""]
        prs = by_plant[plant]
        lit, dflt = f"{plant}-paper-literal", f"{plant}-default"
        devs = [r for r in prs if "minus" in r.name]
        lines.append("| claim (paper) | paper-literal | default | deviations the default needs for it |")
        lines.append("|---|---|---|---|")
        for (cp, text, fig, measure, holds) in _claims():
            if cp != plant:
                continue
            needed = [r.label.replace("default without: ", "") for r in devs
                      if holds(metrics[dflt]) and not holds(metrics[r.name])]
            cell = ", ".join(needed) if holds(metrics[dflt]) else "not recovered by the default"
            mark = lambda m: ("yes: " if holds(m) else "no: ") + measure(m)  # noqa: E731
            lines.append(f"| {text} ({fig}) | {mark(metrics[lit])} | {mark(metrics[dflt])} | "
                         f"{cell or 'none of the listed'} |")
        lines += ["", "Runs (metrics from each log):", "",
                  "| run | diverged | max err q_c | max err q_n | torque range | "
                  + ("cart travel |" if plant == "vibro-cart" else "NN rel. error |"), "|---|---|---|---|---|---|"]
        for r in prs:
            m = metrics[r.name]
            names = ("q1", "q2") if plant == "manipulator" else ("theta", "x")
            last = (_f(None if m.get("cart_displacement") is None else 100 * m["cart_displacement"], " cm")
                    if plant == "vibro-cart" else _f(m["nn_rel_error"]))
            lines.append(f"| {r.label} (`{r.name}`) | {_f(m['t_diverged'], ' s') if m['diverged'] else 'no'} | "
                         f"{_f(m[f'max_{names[0]}'])} | {_f(m[f'max_{names[1]}'])} | "
                         f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}] | {last} |")
        lines += ["", "Figures:", ""]
        for p in figs[plant]:
            if p.suffix == ".png":
                lines.append(f"![{p.stem}]({p.relative_to(root).as_posix()})")
        lines.append("")
    return "\n".join(lines) + "\n"


def report_cli(*, out: str, quick: bool, progress: bool) -> int:
    path = build_report(out, quick=quick, progress=progress)
    print(path.read_text())
    print(f"written: {path}")
    return 0
