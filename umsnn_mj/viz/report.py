"""``umsnn-mj report``: every claim of the paper beside what we measure, from the runs themselves.

Runs (or reuses) the presets of both plants, plus one run per deviation of the default
preset reverted to the print ("default minus d"), which shows whether d is needed for a
claim. Two horizons: the paper's (60 s of the arm, one 6.6 s cycle of the cart; 1 kHz logs,
the figures are drawn from them) and a long one for the claims of Theorem 2 and of the
cart's steady travel (1 h of the arm, ten cycles of the cart; thinned logs, the metrics come
from every control step anyway). Every "about" of the paper is judged within +-15 %
(:data:`ABOUT`), never by a bare "yes".

Every number in the report is a run's metrics, computed from every control step and stored in
its log's status record (and metrics.json), never typed in; the figures come from the logs,
the NN row from :func:`umsnn_mj.studies.nn.analyse` and the long-horizon mechanism from
:mod:`umsnn_mj.studies.lyapunov`. Writes ``runs/report/REPORT.md`` and ``report.json``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsnn_mj.errors import LogError
from umsnn_mj.log import open_log, read_log

ABOUT = 0.15  # the paper's "about": within +-15 %
LONG_SECONDS = {"manipulator": 3600.0, "vibro-cart": 66.0}  # 1 h; ten 6.6 s cycles
LONG_LOG = ["log.rate_hz=10", "log.scene=false"]  # thin logs: metrics use every step regardless

# Deviations of each default preset from the print: name -> overrides that revert it.
DEVIATIONS = {
    "manipulator": {
        "gravity off (horizontal plane)": ["params.gravity=printed", "controller.g_model=9.81"],
        "q1d ramped in over 3 s": ["reference.ramp=0"],
        "tanh instead of sgn": ["controller.sign=sgn"],
        "Y_c sign as derived": ["controller.regressor_sign=-1"],
        "projection labels of the proof": ["controller.projection=printed"],
        "tau_n saturated at 40 N m (long horizon)": ["controller.tau_n_max=0"],
        "q2 error wrapped on the circle (long horizon)": ["controller.wrap_qn=false"],
        "motor limited to +-100 N m (the MJCF's)": ["sim.motor_limit=false"],
    },
    "vibro-cart": {
        "2e-5 s step": ["sim.timestep=0.001"],
        "no cart disturbance (a2 = 0)": ["params.a2=0.2"],
        "tanh instead of sgn": ["controller.sign=sgn"],
        "projection labels of the proof": ["controller.projection=printed"],
        "motor limited to +-2 N m (the MJCF's)": ["sim.motor_limit=false"],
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
    horizon: str = "paper"  # "paper" or "long"


def plan(*, quick: bool = False) -> list[ReportRun]:
    runs = []
    for horizon in ("paper", "long"):
        for plant, presets in PRESETS.items():
            extra = _horizon(plant, horizon, quick)
            tag = "" if horizon == "paper" else "-long"
            for p in presets:
                if horizon == "long" and p == "theorem1":
                    continue
                runs.append(ReportRun(f"{plant}-{p}{tag}", plant, p, list(extra), p, horizon))
            for i, (dev, ov) in enumerate(DEVIATIONS[plant].items()):
                runs.append(ReportRun(f"{plant}-default-minus-{i}{tag}", plant, "default",
                                      [*extra, *ov], f"default without: {dev}", horizon))
    return runs


def _horizon(plant: str, horizon: str, quick: bool) -> list[str]:
    """Overrides of a horizon. Quick (for tests): 6 s / 1.5 s, and 10 s / 1.5 s "long"."""
    if quick:
        d = {"manipulator": 6.0 if horizon == "paper" else 10.0, "vibro-cart": 1.5}[plant]
        extra = [f"sim.duration={d}"] + (["sim.settle_time=0.5"] if plant == "vibro-cart" else [])
    elif horizon == "paper":
        return []
    else:
        extra = [f"sim.duration={LONG_SECONDS[plant]}"]
    return extra + (LONG_LOG if horizon == "long" else [])


def _ensure(run: ReportRun, root: Path, progress: bool) -> Path:
    """Run unless root/name holds a finished run of exactly this config; return its log path."""
    import shutil

    from umsnn_mj.sim.run import SUFFIX_INCOMPLETE, SUFFIX_PARTIAL, resolve_config, run_to_dir

    cfg = resolve_config(run.plant, run.preset, run.overrides)
    d = root / run.name
    log = d / "log.mcap"
    if log.is_file() and (d / "config.json").is_file():
        if json.loads((d / "config.json").read_text()) == cfg.to_dict():
            return log
    # the report's own folder: a stale or unfinished run of an earlier report is replaced
    for stale in (d, d.with_name(d.name + SUFFIX_INCOMPLETE), d.with_name(d.name + SUFFIX_PARTIAL)):
        if stale.exists():
            shutil.rmtree(stale)
    run_to_dir(cfg, out=d, progress=progress)
    return log


def log_metrics(log) -> dict:
    """The run's metrics as its log's status record holds them (computed from every control
    step, whatever the log's rate)."""
    m = log.status.get("metrics")
    if not isinstance(m, dict):
        raise LogError(f"{log.path}: no metrics in its status record (a log of an older version?)")
    return dict(m)


def _f(x, unit="", spec=".3g"):
    return "n/a" if x is None else f"{x:{spec}}{unit}"


def about(x, target: float) -> bool:
    """x is "about" target: within +-ABOUT of it."""
    return x is not None and abs(x - target) <= ABOUT * abs(target)


@dataclass
class Claim:
    plant: str
    text: str
    figure: str
    horizon: str  # the runs that judge it
    measure: object  # metrics -> str
    holds: object  # metrics -> bool


def _claims() -> list[Claim]:
    ok = lambda m: not m["diverged"]  # noqa: E731
    tol = f"+-{100 * ABOUT:g} %"

    def diverged_or(m, text):
        return f"diverged at {_f(m['t_diverged'], ' s')}" if m["diverged"] else text

    def conv(m):
        return diverged_or(m, f"settles into {m['band']:g} rad by q1 {_f(m['settling_time_q1'], ' s')}, "
                              f"q2 {_f(m['settling_time_q2'], ' s')}; max error after "
                              f"{m['settle_time']:g} s q1 {_f(m['max_q1'], ' rad')}, q2 {_f(m['max_q2'], ' rad')}")

    def settles(m):
        lim = 4.0 * (1 + ABOUT)
        return (ok(m) and all(m[f"settling_time_{j}"] is not None and m[f"settling_time_{j}"] <= lim
                              for j in ("q1", "q2")))

    def torque(m):
        return f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}] N m" + (" (until divergence)" if m["diverged"] else "")

    def envelope(m):
        return (ok(m) and m["tau_min"] is not None and m["tau_min"] >= -20 * (1 + ABOUT)
                and m["tau_max"] <= 50 * (1 + ABOUT))

    def nn(m):
        return f"RMS(chi - chi_hat)/RMS(chi) = {_f(m.get('nn_rel_error'))}"

    def bounded(m):
        return diverged_or(m, f"|tau| <= {_f(max(abs(m['tau_min']), abs(m['tau_max'])))} N m over "
                              f"{m['t_end']:.4g} s; first |tau| > 60 N m: "
                              + ("never" if m.get("t_tau_alarm") is None else f"{m['t_tau_alarm']:.4g} s"))

    def q2(m):
        return diverged_or(m, f"max |q2 - q2d| after {m['settle_time']:g} s: {_f(m['max_q2'], ' rad')} "
                              f"over {m['t_end']:.4g} s (rms {_f(m['rms_q2'], ' rad')})")

    def track(m):
        return diverged_or(m, f"max theta error after {m['settle_time']:g} s: {_f(m['max_theta'], ' rad')}")

    def travel(m):
        c = m.get("cart_travel_cycle_mean")
        d = c if c is not None else m.get("cart_displacement")
        return f"{_f(None if d is None else 100 * d, ' cm')} " + (
            "per 6.6 s cycle" if c is not None else f"in {m['t_end']:.3g} s")

    def seven(m):
        c = m.get("cart_travel_cycle_mean")
        d = c if c is not None else m.get("cart_displacement")
        return ok(m) and about(d, 0.07)

    def steady(m):
        return diverged_or(m, f"{m.get('cart_cycles', 0)} cycles: {_f(_cm(m.get('cart_travel_cycle_min')), ' cm')}"
                              f" .. {_f(_cm(m.get('cart_travel_cycle_max')), ' cm')}, spread "
                              f"{_f(_pct(m.get('cart_travel_cycle_spread')), ' %')}")

    return [
        Claim("manipulator", f"tracking error converges to a small set after about 4 s ({tol})",
              "Fig. 4", "paper", conv, settles),
        Claim("manipulator", f"torque within about [-20, 50] N m ({tol})", "Fig. 5", "paper", torque,
              envelope),
        Claim("manipulator", "the RBF network approximates chi(z) (RMS ratio <= 0.3)", "Figs. 6, 7",
              "paper", nn, lambda m: ok(m) and m.get("nn_rel_error") is not None and m["nn_rel_error"] <= 0.3),
        Claim("manipulator", "all closed-loop signals are bounded, over 1 h (|tau| <= 60 N m)",
              "Theorem 2", "long", bounded,
              lambda m: ok(m) and max(abs(m["tau_min"]), abs(m["tau_max"])) <= 60.0),
        Claim("manipulator", "q2 tracks q2d, over 1 h (max |q2 - q2d| <= 0.1 rad after 4 s)",
              "Theorem 2, Figs. 3, 4", "long", q2,
              lambda m: ok(m) and m["max_q2"] is not None and m["max_q2"] <= 0.1),
        Claim("vibro-cart", "the pendulum tracks its reference (max error <= 0.05 rad after 1 s)",
              "Figs. 9, 10", "paper", track,
              lambda m: ok(m) and m["max_theta"] is not None and m["max_theta"] < 0.05),
        Claim("vibro-cart", f"the cart travels about 7 cm in 6.6 s ({tol})", "Fig. 11", "paper",
              travel, seven),
        Claim("vibro-cart", "the torque is bounded (|tau| < 10 N m)", "Fig. 12", "paper", torque,
              lambda m: ok(m) and max(abs(m["tau_min"]), abs(m["tau_max"])) < 10.0),
        Claim("vibro-cart", "the travel repeats cycle after cycle (ten cycles within +-5 %)",
              "Sec. 4.2", "long", steady,
              lambda m: ok(m) and m.get("cart_cycles", 0) >= 2 and m["cart_travel_cycle_spread"] <= 0.05),
    ]


def _cm(x):
    return None if x is None else 100 * x


def _pct(x):
    return None if x is None else 100 * x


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
        with open_log(path) as lf:  # the status record alone: no samples read
            metrics[r.name] = log_metrics(lf)
        if r.horizon == "paper":
            logs[r.name] = read_log(path)
    figs = {}
    for plant, presets in PRESETS.items():
        # the working presets together; the literal one alone (its blow-up would squash the scale)
        chosen = [p for p in presets if p != "paper-literal"]
        figs[plant] = plot_logs([logs[f"{plant}-{p}"] for p in chosen], root / "figures" / plant,
                                formats=formats, labels=chosen)
        figs[plant] += plot_logs([logs[f"{plant}-paper-literal"]], root / "figures" / f"{plant}-literal",
                                 formats=formats, labels=["paper-literal"])
    extras = _extras(root, quick)
    extras["hour_figure"] = _hour_figure(read_log(root / "manipulator-default-long" / "log.mcap",
                                                  ["/state", "/reference", "/control"]),
                                         root / "figures" / "manipulator_hour.png")
    extras["figures"].append(extras["hour_figure"])
    text = _markdown(runs, metrics, figs, extras, root, quick)
    tmp = root / "REPORT.md.tmp"
    tmp.write_text(text)
    os.replace(tmp, root / "REPORT.md")
    (root / "report.json").write_text(json.dumps(
        {"runs": metrics, "extras": {k: v for k, v in extras.items() if not isinstance(v, (Path, list))}},
        indent=2, sort_keys=True, default=str) + "\n")
    return root / "REPORT.md"


def _extras(root: Path, quick: bool) -> dict:
    """The NN study's answer and the long-horizon mechanism (the zero dynamics' exponent)."""
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.studies import lyapunov, nn

    out: dict = {"figures": []}
    arm = get_preset("manipulator")
    res = nn.analyse(apply_overrides(arm, ["sim.duration=6"] if quick else []), keep_series=True)
    out["nn"] = {"text": nn.claim_text(res), "ratio": res["metrics"]["nn_rel_error"],
                 "floor": res["ratio_floor_nonnegative"], "ls_ratio": res["ls_ratio"],
                 "delta_n_nonnegative_share": res["delta_n_nonnegative_share"]}
    (root / "figures").mkdir(parents=True, exist_ok=True)
    fig = nn.plot_series(res, root / "figures" / "nn_chi.png", title="default arm: chi and chi_hat")
    out["figures"].append(fig)
    duration = 60.0 if quick else 3600.0  # about 10 s for the hour
    ly = lyapunov.lyapunov_benettin(arm, duration=duration, dt=arm.sim.control_period)
    out["lyapunov"] = {"exponent": ly["lambda"], "stderr": ly["stderr_blocks"], "duration": duration}
    out["lyapunov_figure"] = _lyapunov_figure(ly, root / "figures" / "lyapunov.png")
    out["figures"].append(out["lyapunov_figure"])
    return out


def _lyapunov_figure(ly: dict, path: Path) -> Path:
    """Benettin's local exponent (per renormalisation, averaged per block) and its running mean."""
    from umsnn_mj.studies.lyapunov_figures import _figure

    t = np.asarray(ly["times"])
    g = np.asarray(ly["log_growth_per_s"])
    per = max(1, int(round(ly["block_s"] / ly["renorm"])))
    nb = len(g) // per
    path.parent.mkdir(parents=True, exist_ok=True)
    with _figure(path, figsize=(8, 3.6)) as (fig, ax):
        if nb:
            blocks = g[: nb * per].reshape(nb, per).mean(axis=1)
            ax.step(t[per - 1: nb * per: per], blocks, where="pre", lw=1.0,
                    label=f"local exponent, per {ly['block_s']:g} s")
        ax.plot(t, np.cumsum(g) / np.arange(1, len(g) + 1), lw=2,
                label=f"running mean: {ly['lambda']:.3g} 1/s at {t[-1]:g} s")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("log growth per s (1/s)")
        ax.set_title("Largest Lyapunov exponent of eq 51 along the default reference "
                     f"(Benettin, d0 = {ly['d0']:g}, renormalised every {ly['renorm']:g} s)", fontsize=9)
        ax.legend(fontsize=8)
    return path


def _hour_figure(log, path: Path) -> Path:
    """The default arm over its long run, from its (thinned) log: |q2 - q2d| raw and wrapped
    (adaptive.wrap_angle's formula, on arrays), and |tau|, against t."""
    from umsnn_mj.studies.lyapunov_figures import _figure

    t = log.topics["/state"]["t"]
    e = log.topics["/state"]["q"][:, 1] - log.topics["/reference"]["q_d"][:, 1]
    wrapped = np.abs(e - 2.0 * np.pi * np.floor((e + np.pi) / (2.0 * np.pi)))
    tau = np.abs(log.topics["/control"]["tau"])
    path.parent.mkdir(parents=True, exist_ok=True)
    with _figure(path, 2, 1, figsize=(8, 5), sharex=True) as (fig, axes):
        axes[0].semilogy(t, np.maximum(np.abs(e), 1e-9), lw=0.6, label="|q2 - q2d|")
        axes[0].semilogy(t, np.maximum(wrapped, 1e-9), lw=0.6, alpha=0.7, label="wrapped into [0, pi]")
        axes[0].set_ylabel("rad")
        axes[0].legend(fontsize=8)
        axes[0].set_title(f"default arm over {t[-1]:.0f} s (log sampled at "
                          f"{1 / np.median(np.diff(t)):.3g} Hz)", fontsize=9)
        axes[1].semilogy(t, np.maximum(tau, 1e-6), lw=0.6, color="tab:red", label="|tau|")
        axes[1].axhline(60, color="k", ls="--", lw=0.8, label="60 N m")
        axes[1].set_ylabel("N m")
        axes[1].set_xlabel("t (s)")
        axes[1].legend(fontsize=8)
    return path


def _markdown(runs, metrics, figs, extras, root: Path, quick: bool) -> str:
    lines = ["# Reproduction report", ""]
    lines.append("Every number below is a run's metrics, from every control step (its log's status "
                 "record); `umsnn-mj report` regenerates this file, and the runs sit beside it. "
                 f"Every \"about\" of the paper is judged within +-{100 * ABOUT:g} %.")
    if quick:
        lines.append("**Quick mode: shortened runs (6 s / 10 s arm, 1.5 s cart); not the paper's "
                     "durations.**")
    lines.append("")
    for plant in PRESETS:
        lines += [f"## {plant}", ""]
        lines.append("| claim (paper) | horizon | paper-literal | default | deviations the default "
                     "needs for it |")
        lines.append("|---|---|---|---|---|")
        for c in _claims():
            if c.plant != plant:
                continue
            tag = "" if c.horizon == "paper" else "-long"
            lit, dflt = metrics[f"{plant}-paper-literal{tag}"], metrics[f"{plant}-default{tag}"]
            devs = [r for r in runs if r.plant == plant and r.horizon == c.horizon and "minus" in r.name]
            needed = [r.label.replace("default without: ", "") for r in devs
                      if c.holds(dflt) and not c.holds(metrics[r.name])]
            cell = (", ".join(needed) or "none of the listed") if c.holds(dflt) else \
                "not recovered by the default"
            mark = lambda m: ("yes: " if c.holds(m) else "no: ") + c.measure(m)  # noqa: E731
            horizon = _horizon_text(plant, c.horizon, quick)
            lines.append(f"| {c.text} ({c.figure}) | {horizon} | {mark(lit)} | {mark(dflt)} | {cell} |")
        for horizon in ("paper", "long"):
            lines += ["", f"Runs, {_horizon_text(plant, horizon, quick)} (metrics of every control step):", "",
                      "| run | diverged | max err q_c | max err q_n | torque range | "
                      + ("cart travel |" if plant == "vibro-cart" else "NN rel. error |"),
                      "|---|---|---|---|---|---|"]
            for r in runs:
                if r.plant != plant or r.horizon != horizon:
                    continue
                m = metrics[r.name]
                names = ("q1", "q2") if plant == "manipulator" else ("theta", "x")
                last = (_f(_cm(m.get("cart_displacement")), " cm") if plant == "vibro-cart"
                        else _f(m.get("nn_rel_error")))
                lines.append(f"| {r.label} (`{r.name}`) | "
                             f"{_f(m['t_diverged'], ' s') if m['diverged'] else 'no'} | "
                             f"{_f(m[f'max_{names[0]}'])} | {_f(m[f'max_{names[1]}'])} | "
                             f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}] | {last} |")
        if plant == "manipulator":
            n = extras["nn"]
            ly = extras["lyapunov"]
            lines += ["", f"**The NN claim:** {n['text']}. The update eq (40e) is driven by phi delta_n, "
                      "not by chi - chi_hat (it is not a gradient of the approximation error), so no gain "
                      "or layout makes it learn chi (`examples/nn_grid.toml`, "
                      "`python -m umsnn_mj.studies.nn`).", "",
                      f"![chi and chi_hat]({(root / 'figures' / 'nn_chi.png').relative_to(root).as_posix()})",
                      "", f"**Why q2 leaves q2d:** the passive link follows its zero dynamics (eq 51 along "
                      f"q1d), whose largest Lyapunov exponent along the reference is "
                      f"{_f(ly.get('exponent'), ' 1/s')} (+- {_f(ly.get('stderr'))}, Benettin's method over "
                      f"{ly['duration']:g} s); nothing in the law steers q2 (tau acts on q1, and tau_n only "
                      "through |delta_n|). See `python -m umsnn_mj.studies.lyapunov`."]
        for p, alt in ((extras["lyapunov_figure"], "the Lyapunov exponent"),
                       (extras["hour_figure"], "the default arm over its long run")):
            lines += ["", f"![{alt}]({p.relative_to(root).as_posix()})"]
        lines += ["", "Figures:", ""]
        for p in figs[plant]:
            if p.suffix == ".png":
                lines.append(f"![{p.stem}]({p.relative_to(root).as_posix()})")
        lines.append("")
    return "\n".join(lines) + "\n"


def _horizon_text(plant: str, horizon: str, quick: bool) -> str:
    if quick:
        return {"manipulator": "6 s" if horizon == "paper" else "10 s", "vibro-cart": "1.5 s"}[plant]
    if horizon == "paper":
        return "60 s" if plant == "manipulator" else "6.6 s"
    return "1 h" if plant == "manipulator" else "10 cycles (66 s)"


def report_cli(*, out: str, quick: bool, progress: bool) -> int:
    path = build_report(out, quick=quick, progress=progress)
    print(path.read_text())
    print(f"written: {path}")
    return 0
