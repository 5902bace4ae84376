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
from umsnn_mj.plants import get_plant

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

PRESETS = {"manipulator": ("paper-literal", "default", "theorem1"), "vibro-cart": ("paper-literal", "default")}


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
                runs.append(
                    ReportRun(
                        f"{plant}-default-minus-{i}{tag}",
                        plant,
                        "default",
                        [*extra, *ov],
                        f"default without: {dev}",
                        horizon,
                    )
                )
    return runs


def _horizon(plant: str, horizon: str, quick: bool) -> list[str]:
    """Overrides of a horizon. Quick (for tests): 6 s / 1.5 s, and 10 s / 1.5 s "long"."""
    if quick:
        d = {"manipulator": 6.0 if horizon == "paper" else 10.0, "vibro-cart": 1.5}[plant]
        extra = [f"sim.duration={d}"] + (["sim.settle_time=0.5"] if get_plant(plant).cyclic else [])
    elif horizon == "paper":
        return []
    else:
        extra = [f"sim.duration={LONG_SECONDS[plant]}"]
    return extra + (LONG_LOG if horizon == "long" else [])


LEDGER = "report-runs.json"  # the run folders this report created: the only ones it may replace


def _read_ledger(root: Path) -> set[str]:
    try:
        names = json.loads((root / LEDGER).read_text()).get("created", [])
    except (OSError, ValueError, AttributeError):
        return set()
    return {str(n) for n in names if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")}


def _write_ledger(root: Path, names: set[str]) -> None:
    tmp = root / f"{LEDGER}.tmp"
    tmp.write_text(json.dumps({"created": sorted(names)}, indent=1) + "\n")
    os.replace(tmp, root / LEDGER)


def claim_root(root: Path) -> None:
    """Make ``root`` the report's folder, or refuse with one line (ConfigError): accepted are
    a new or empty folder and one that holds a report (its ledger, or REPORT.md)."""
    from umsnn_mj.errors import ConfigError, check_output_dir, os_error_text

    check_output_dir(root, what="report folder")
    if root.is_dir() and any(root.iterdir()) and not ((root / LEDGER).is_file() or (root / "REPORT.md").is_file()):
        raise ConfigError(
            f"{root} is not empty and holds no report: choose another --out "
            "(a new or empty folder, or an earlier report's)"
        )
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"cannot create the report folder {root}: {os_error_text(exc)}; choose another --out"
        ) from None


def _ensure(run: ReportRun, root: Path, progress: bool) -> Path:
    """Reuse a finished run of exactly this config (root/name, or a name beside it), else run
    it; return its log path. Only a folder the report created (its ledger) is replaced when
    stale; any other folder in the way (a user's run, their notes) is left as it is and the
    run goes beside it under a new name (``<name>-2``, ``-3``, ...)."""
    import itertools
    import shutil

    from umsnn_mj.sim.run import SUFFIX_INCOMPLETE, SUFFIX_PARTIAL, resolve_config, run_to_dir

    cfg = resolve_config(run.plant, run.preset, run.overrides)
    owned = _read_ledger(root)
    for i in itertools.count(1):
        name = run.name if i == 1 else f"{run.name}-{i}"
        d = root / name
        log = d / "log.mcap"
        try:
            same = log.is_file() and json.loads((d / "config.json").read_text()) == cfg.to_dict()
        except (OSError, ValueError):
            same = False
        if same:
            return log
        twins = (d, d.with_name(d.name + SUFFIX_INCOMPLETE), d.with_name(d.name + SUFFIX_PARTIAL))
        if not any(p.exists() for p in twins):
            break
        if name in owned:  # the report's own stale or unfinished run: replaced
            for stale in twins:
                if stale.is_dir():
                    shutil.rmtree(stale)
            break
        if i == 1:
            import sys

            print(
                f"report: {d} holds a folder the report did not create; left as it is, the "
                f"{run.name} run goes beside it",
                file=sys.stderr,
            )
    _write_ledger(root, owned | {name})  # before the run: a killed run's folder is ours too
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
        return diverged_or(
            m,
            f"settles into {m['band']:g} rad by q1 {_f(m['settling_time_q1'], ' s')}, "
            f"q2 {_f(m['settling_time_q2'], ' s')}; max error after "
            f"{m['settle_time']:g} s q1 {_f(m['max_q1'], ' rad')}, q2 {_f(m['max_q2'], ' rad')}",
        )

    def settles(m):
        lim = 4.0 * (1 + ABOUT)
        return ok(m) and all(
            m[f"settling_time_{j}"] is not None and m[f"settling_time_{j}"] <= lim for j in ("q1", "q2")
        )

    def torque(m):
        return f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}] N m" + (" (until divergence)" if m["diverged"] else "")

    def envelope(m):
        return (
            ok(m)
            and m["tau_min"] is not None
            and m["tau_min"] >= -20 * (1 + ABOUT)
            and m["tau_max"] <= 50 * (1 + ABOUT)
        )

    def nn(m):
        return f"RMS(chi - chi_hat)/RMS(chi) = {_f(m.get('nn_rel_error'))}"

    def bounded(m):
        return diverged_or(
            m,
            f"|tau| <= {_f(max(abs(m['tau_min']), abs(m['tau_max'])))} N m over "
            f"{m['t_end']:.4g} s; first |tau| > 60 N m: "
            + ("never" if m.get("t_tau_alarm") is None else f"{m['t_tau_alarm']:.4g} s"),
        )

    def q2(m):
        return diverged_or(
            m,
            f"max |q2 - q2d| after {m['settle_time']:g} s: {_f(m['max_q2'], ' rad')} "
            f"over {m['t_end']:.4g} s (rms {_f(m['rms_q2'], ' rad')})",
        )

    def track(m):
        return diverged_or(m, f"max theta error after {m['settle_time']:g} s: {_f(m['max_theta'], ' rad')}")

    def travel(m):
        c = m.get("cart_travel_cycle_mean")
        d = c if c is not None else m.get("cart_displacement")
        return f"{_f(None if d is None else 100 * d, ' cm')} " + (
            "per 6.6 s cycle" if c is not None else f"in {m['t_end']:.3g} s"
        )

    def seven(m):
        c = m.get("cart_travel_cycle_mean")
        d = c if c is not None else m.get("cart_displacement")
        return ok(m) and about(d, 0.07)

    def steady(m):
        return diverged_or(
            m,
            f"{m.get('cart_cycles', 0)} cycles: {_f(_cm(m.get('cart_travel_cycle_min')), ' cm')}"
            f" .. {_f(_cm(m.get('cart_travel_cycle_max')), ' cm')}, spread "
            f"{_f(_pct(m.get('cart_travel_cycle_spread')), ' %')}",
        )

    return [
        Claim(
            "manipulator",
            f"tracking error converges to a small set after about 4 s ({tol})",
            "Fig. 4",
            "paper",
            conv,
            settles,
        ),
        Claim("manipulator", f"torque within about [-20, 50] N m ({tol})", "Fig. 5", "paper", torque, envelope),
        Claim(
            "manipulator",
            "the RBF network approximates chi(z) (RMS ratio <= 0.3)",
            "Figs. 6, 7",
            "paper",
            nn,
            lambda m: ok(m) and m.get("nn_rel_error") is not None and m["nn_rel_error"] <= 0.3,
        ),
        Claim(
            "manipulator",
            "all closed-loop signals are bounded, over 1 h (|tau| <= 60 N m)",
            "Theorem 2",
            "long",
            bounded,
            lambda m: ok(m) and max(abs(m["tau_min"]), abs(m["tau_max"])) <= 60.0,
        ),
        Claim(
            "manipulator",
            "q2 tracks q2d, over 1 h (max |q2 - q2d| <= 0.1 rad after 4 s)",
            "Theorem 2, Figs. 3, 4",
            "long",
            q2,
            lambda m: ok(m) and m["max_q2"] is not None and m["max_q2"] <= 0.1,
        ),
        Claim(
            "vibro-cart",
            "the pendulum tracks its reference (max error <= 0.05 rad after 1 s)",
            "Figs. 9, 10",
            "paper",
            track,
            lambda m: ok(m) and m["max_theta"] is not None and m["max_theta"] < 0.05,
        ),
        Claim("vibro-cart", f"the cart travels about 7 cm in 6.6 s ({tol})", "Fig. 11", "paper", travel, seven),
        Claim(
            "vibro-cart",
            "the torque is bounded (|tau| < 10 N m)",
            "Fig. 12",
            "paper",
            torque,
            lambda m: ok(m) and max(abs(m["tau_min"]), abs(m["tau_max"])) < 10.0,
        ),
        Claim(
            "vibro-cart",
            "the travel repeats cycle after cycle (ten cycles within +-5 %)",
            "Sec. 4.2",
            "long",
            steady,
            lambda m: ok(m) and m.get("cart_cycles", 0) >= 2 and m["cart_travel_cycle_spread"] <= 0.05,
        ),
    ]


def _cm(x):
    return None if x is None else 100 * x


def _pct(x):
    return None if x is None else 100 * x


def build_report(
    root: str | Path = "runs/report", *, quick: bool = False, progress: bool = True, formats=("png",)
) -> Path:
    """Run or reuse every run of :func:`plan`, then write REPORT.md and figures under ``root``."""
    from umsnn_mj.viz.figures import plot_logs

    root = Path(root)
    claim_root(root)
    runs = plan(quick=quick)
    logs, metrics, paths = {}, {}, {}
    for r in runs:
        path = paths[r.name] = _ensure(r, root, progress)
        with open_log(path) as lf:  # the status record alone: no samples read
            metrics[r.name] = log_metrics(lf)
        if r.horizon == "paper":
            logs[r.name] = read_log(path)
    figs = {}
    for plant, presets in PRESETS.items():
        # the working presets together; the literal one alone (its blow-up would squash the scale)
        chosen = [p for p in presets if p != "paper-literal"]
        figs[plant] = plot_logs(
            [logs[f"{plant}-{p}"] for p in chosen], root / "figures" / plant, formats=formats, labels=chosen
        )
        figs[plant] += plot_logs(
            [logs[f"{plant}-paper-literal"]],
            root / "figures" / f"{plant}-literal",
            formats=formats,
            labels=["paper-literal"],
        )
    extras = _extras(root, quick)
    extras["hour_figure"] = _hour_figure(
        read_log(paths["manipulator-default-long"], ["/state", "/reference", "/control"]),
        root / "figures" / "manipulator_hour.png",
    )
    extras["figures"].append(extras["hour_figure"])
    text = _markdown(runs, metrics, figs, extras, root, quick)
    tmp = root / "REPORT.md.tmp"
    tmp.write_text(text)
    os.replace(tmp, root / "REPORT.md")
    (root / "report.json").write_text(
        json.dumps(
            {"runs": metrics, "extras": {k: v for k, v in extras.items() if not isinstance(v, (Path, list))}},
            indent=2,
            sort_keys=True,
            default=str,
        )
        + "\n"
    )
    return root / "REPORT.md"


def _extras(root: Path, quick: bool) -> dict:
    """The NN study's answer and the long-horizon mechanism (the zero dynamics' exponent)."""
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.studies import lyapunov, nn

    out: dict = {"figures": []}
    arm = get_preset("manipulator")
    res = nn.analyse(apply_overrides(arm, ["sim.duration=6"] if quick else []), keep_series=True)
    out["nn"] = {
        "text": nn.claim_text(res),
        "ratio": res["metrics"]["nn_rel_error"],
        "floor": res["ratio_floor_nonnegative"],
        "ls_ratio": res["ls_ratio"],
        "delta_n_nonnegative_share": res["delta_n_nonnegative_share"],
    }
    (root / "figures").mkdir(parents=True, exist_ok=True)
    fig = nn.plot_series(res, root / "figures" / "nn_chi.png", title="default arm: chi and chi_hat")
    out["figures"].append(fig)
    duration = 60.0 if quick else 3600.0  # about 10 s for the hour
    ly = lyapunov.lyapunov_benettin(arm, duration=duration, dt=arm.sim.control_period)
    out["lyapunov"] = {"exponent": ly["lambda"], "stderr": ly["stderr_blocks"], "duration": duration}
    out["lyapunov_figure"] = _lyapunov_figure(ly, root / "figures" / "lyapunov.png")
    out["figures"].append(out["lyapunov_figure"])
    out["ablation"] = _ablation(root, quick)
    return out


# The ablation of eq 51 the report shows: lyapunov.ablation's defaults (every variant, 24 starts
# over 1000 s, and the default start and ramp 0 over 3600 s); quick mode a small grid over 60 s.
ABLATION_QUICK = dict(duration=60.0, long_duration=60.0, ramps=(0.0, 3.0), q2d0=(-0.09, 1.0), q2ddot0=(0.0,))


def _ablation(root: Path, quick: bool) -> dict:
    """lyapunov.ablation (computed by the study, or reused from ``root``/ablation.json when that
    was computed with the same settings)."""
    from umsnn_mj.studies import lyapunov

    kw = ABLATION_QUICK if quick else {}
    f = root / "ablation.json"
    if f.exists():
        old = json.loads(f.read_text())
        if old.get("settings") == json.loads(json.dumps(kw)) and set(old["variants"]) == set(
            lyapunov.ABLATION_VARIANTS
        ):
            return old
    res = lyapunov.ablation(**kw)
    res["settings"] = json.loads(json.dumps(kw))
    tmp = root / "ablation.json.tmp"
    tmp.write_text(json.dumps(res, indent=1))
    os.replace(tmp, f)
    return res


def ablation_lines(ab: dict) -> list[str]:
    """The ablation table of eq 51 (every variant side by side) and what it measures."""

    def lam(d):
        if not d:
            return "-"
        se = d.get("stderr")
        return f"{d['lambda']:+.4f}" + ("" if se is None else f" +- {se:.4f}")

    v0 = next(iter(ab["variants"].values()))
    longs = v0.get("default_start")
    head = (
        f"| eq 51 variant | default start, {longs['duration']:g} s | same, reference.ramp = 0 | "
        if longs
        else "| eq 51 variant | "
    )
    lines = [
        "",
        f"**The exponent of eq 51, by variant and start** (largest Lyapunov exponent, 1/s; "
        "`python -m umsnn_mj.studies.lyapunov ablation`). The default start is the default "
        "preset's: reference.ramp = 3 s, q2d(0) = -0.09 rad, at rest, Benettin over the "
        f"stated horizon with {ab.get('long_dirs', 1)} direction(s) (+- the standard error over "
        "100 s blocks). The "
        f"spread is over {v0['n']} starts: ramp in {', '.join(f'{r:g}' for r in ab['ramps'])} s, "
        f"q2d(0) in {', '.join(f'{x:g}' for x in ab['q2d0'])} rad, q2d_dot(0) in "
        f"{', '.join(f'{x:g}' for x in ab['q2ddot0'])} rad/s, each over {ab['duration']:g} s with "
        f"{ab['n_dirs']} direction(s); '> floor' is the share above {ab['positive']:.4f} 1/s "
        "(1.5 ln T / T, the estimator's floor over T); 'T/2' the median change of a start's estimate between "
        f"{ab['checkpoint']:g} s and {ab['duration']:g} s (the convergence check).",
        "",
        head + "median | IQR | min .. max | > floor | T/2 |",
        "|---|" + ("---|---|" if longs else "") + "---|---|---|---|---|",
    ]
    for name, v in ab["variants"].items():
        note = " (RK4 unstable at this dt: eps below c2 dt / (2.785 a3))" if v.get("rk4_unstable") else ""
        cells = f"| {name}{note} | " + (
            f"{lam(v.get('default_start'))} | {lam(v.get('ramp0_start'))} | " if longs else ""
        )
        conv = v.get("median_abs_change_from_half")
        lines.append(
            cells + f"{v['median']:+.4f} | [{v['q25']:+.4f}, {v['q75']:+.4f}] | "
            f"{v['min']:+.4f} .. {v['max']:+.4f} | {100 * v['frac_positive']:.0f} % | "
            f"{'-' if conv is None else format(conv, '.4f')} |"
        )
    pos = [n for n, v in ab["variants"].items() if v["frac_positive"] >= 0.5 and not v.get("rk4_unstable")]
    neg = [n for n, v in ab["variants"].items() if v["frac_positive"] < 0.5 and not v.get("rk4_unstable")]

    def names(ns):
        return "; ".join(f'"{n}"' for n in ns) or "no variant"

    lines += [
        "",
        "Above the floor from at least half of the starts: "
        + names(pos)
        + ". From fewer than half: "
        + names(neg)
        + ". From a single start a "
        "variant's exponent can lie anywhere in its min .. max column, so a comparison of two "
        "variants from one start does not rank them.",
    ]
    return lines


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
            ax.step(
                t[per - 1 : nb * per : per],
                blocks,
                where="pre",
                lw=1.0,
                label=f"local exponent, per {ly['block_s']:g} s",
            )
        ax.plot(
            t,
            np.cumsum(g) / np.arange(1, len(g) + 1),
            lw=2,
            label=f"running mean: {ly['lambda']:.3g} 1/s at {t[-1]:g} s",
        )
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("log growth per s (1/s)")
        ax.set_title(
            "Largest Lyapunov exponent of eq 51 along the default reference "
            f"(Benettin, d0 = {ly['d0']:g}, renormalised every {ly['renorm']:g} s)",
            fontsize=9,
        )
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
        axes[0].set_title(
            f"default arm over {t[-1]:.0f} s (log sampled at {1 / np.median(np.diff(t)):.3g} Hz)", fontsize=9
        )
        axes[1].semilogy(t, np.maximum(tau, 1e-6), lw=0.6, color="tab:red", label="|tau|")
        axes[1].axhline(60, color="k", ls="--", lw=0.8, label="60 N m")
        axes[1].set_ylabel("N m")
        axes[1].set_xlabel("t (s)")
        axes[1].legend(fontsize=8)
    return path


def _markdown(runs, metrics, figs, extras, root: Path, quick: bool) -> str:
    lines = ["# Reproduction report", ""]
    lines.append(
        "Every number below is a run's metrics, from every control step (its log's status "
        "record); `umsnn-mj report` regenerates this file, and the runs sit beside it. "
        f'Every "about" of the paper is judged within +-{100 * ABOUT:g} %.'
    )
    if quick:
        lines.append("**Quick mode: shortened runs (6 s / 10 s arm, 1.5 s cart); not the paper's durations.**")
    lines.append("")
    for plant in PRESETS:
        pl = get_plant(plant)
        lines += [f"## {plant}", ""]
        lines.append("| claim (paper) | horizon | paper-literal | default | deviations the default needs for it |")
        lines.append("|---|---|---|---|---|")
        for c in _claims():
            if c.plant != plant:
                continue
            tag = "" if c.horizon == "paper" else "-long"
            lit, dflt = metrics[f"{plant}-paper-literal{tag}"], metrics[f"{plant}-default{tag}"]
            devs = [r for r in runs if r.plant == plant and r.horizon == c.horizon and "minus" in r.name]
            needed = [
                r.label.replace("default without: ", "") for r in devs if c.holds(dflt) and not c.holds(metrics[r.name])
            ]
            cell = (", ".join(needed) or "none of the listed") if c.holds(dflt) else "not recovered by the default"
            mark = lambda m, c=c: ("yes: " if c.holds(m) else "no: ") + c.measure(m)  # noqa: E731
            horizon = _horizon_text(plant, c.horizon, quick)
            lines.append(f"| {c.text} ({c.figure}) | {horizon} | {mark(lit)} | {mark(dflt)} | {cell} |")
        for horizon in ("paper", "long"):
            lines += [
                "",
                f"Runs, {_horizon_text(plant, horizon, quick)} (metrics of every control step):",
                "",
                "| run | diverged | max err q_c | max err q_n | torque range | "
                + ("cart travel |" if pl.cyclic else "NN rel. error |"),
                "|---|---|---|---|---|---|",
            ]
            for r in runs:
                if r.plant != plant or r.horizon != horizon:
                    continue
                m = metrics[r.name]
                names = pl.labels
                last = _f(_cm(m.get("cart_displacement")), " cm") if pl.cyclic else _f(m.get("nn_rel_error"))
                lines.append(
                    f"| {r.label} (`{r.name}`) | "
                    f"{_f(m['t_diverged'], ' s') if m['diverged'] else 'no'} | "
                    f"{_f(m[f'max_{names[0]}'])} | {_f(m[f'max_{names[1]}'])} | "
                    f"[{_f(m['tau_min'])}, {_f(m['tau_max'])}] | {last} |"
                )
        if pl.passive_revolute:  # the studies of the passive link's zero dynamics and of chi: the arm's
            n = extras["nn"]
            ly = extras["lyapunov"]
            lines += [
                "",
                f"**The NN claim:** {n['text']}. The update eq (40e) is driven by phi delta_n, "
                "not by chi - chi_hat (it is not a gradient of the approximation error), so no gain "
                "or layout makes it learn chi (`examples/nn_grid.toml`, "
                "`python -m umsnn_mj.studies.nn`).",
                "",
                f"![chi and chi_hat]({(root / 'figures' / 'nn_chi.png').relative_to(root).as_posix()})",
                "",
                f"**Why q2 leaves q2d:** the passive link follows its zero dynamics (eq 51 along "
                f"q1d), whose largest Lyapunov exponent along the default reference from the "
                f"default start is {_f(ly.get('exponent'), ' 1/s')} (+- {_f(ly.get('stderr'))}, "
                f"Benettin's method over {ly['duration']:g} s); nothing in the law steers q2 (tau "
                "acts on q1, and tau_n only through |delta_n|). The exponent depends on the start "
                "of q2d and of the drive and on how eq 51's friction is written (below). See "
                "`python -m umsnn_mj.studies.lyapunov`.",
                *ablation_lines(extras["ablation"]),
            ]
        for p, alt in (
            (extras["lyapunov_figure"], "the Lyapunov exponent"),
            (extras["hour_figure"], "the default arm over its long run"),
        ):
            lines += ["", f"![{alt}]({p.relative_to(root).as_posix()})"]
        lines += ["", "Figures:", ""]
        for p in figs[plant]:
            if p.suffix == ".png":
                lines.append(f"![{p.stem}]({p.relative_to(root).as_posix()})")
        lines.append("")
    return "\n".join(lines) + "\n"


HORIZON_TEXT = {  # plant -> horizon -> (quick, full)
    "manipulator": {"paper": ("6 s", "60 s"), "long": ("10 s", "1 h")},
    "vibro-cart": {"paper": ("1.5 s", "6.6 s"), "long": ("1.5 s", "10 cycles (66 s)")},
}


def _horizon_text(plant: str, horizon: str, quick: bool) -> str:
    return HORIZON_TEXT[plant][horizon][0 if quick else 1]


def report_cli(*, out: str, quick: bool, progress: bool) -> int:
    path = build_report(out, quick=quick, progress=progress)
    print(path.read_text())
    print(f"written: {path}")
    return 0
