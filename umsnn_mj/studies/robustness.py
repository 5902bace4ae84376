"""``umsnn-mj robustness PLANT``: the paper's law and its baselines under perturbation families.

After the robustness benchmark of the open double-pendulum platform (pendubot/acrobot):
every law runs under each perturbation family (the channels of
:mod:`umsnn_mj.sim.perturb`, and model error), each swept over levels, with seeds, and
is scored by the fraction of rollouts that still meet the task.

**The task and its success, stated once** (:data:`TASKS`):

* manipulator, 60 s of the paper's scenario: no divergence, RMS q1 error after 10 s
  <= 1e-2 rad, and the law's torque command within +-60 N m throughout;
* vibro-cart, one 6.6 s motion cycle: no divergence, RMS theta error after 1 s
  <= 0.05 rad, and the cart's travel within 30 % of the reference's x_d (6.99 cm).

**Families** (:func:`families`; levels per plant, level 0 = unperturbed):

* ``model``: every physical parameter of the plant MuJoCo simulates off by a uniform
  draw in [-level, +level] % (the laws keep the nominal model);
* ``meas_noise``: Gaussian noise on the measured q (sigma = level) and qdot (10 level);
* ``tau_noise``: Gaussian noise on the applied torque (sigma = level);
* ``lag``: a first-order actuator lag (time constant = level);
* ``delay``: the measurements reach the law ``level`` control steps late;
* ``saturation``: the applied torque clipped to +-level (level "off" = none);
* ``pushes``: Gaussian torque pulses (width 0.05 s, one per 5 s on average) of peak
  +-level on both joints, at seeded random times.

Seeds: the stochastic families (model, meas_noise, tau_noise, pushes) draw anew for
every seed; the deterministic ones (lag, delay, saturation) give one rollout per level,
which the sweep runs once and counts for every seed (identical configs share a row).

**Scores**: a family's score is the fraction of its rollouts at the non-zero levels
that succeeded; the overall score is the mean of the family scores. Output in
``runs/robustness/<plant>/``: ``scorecard.md`` and ``scorecard.json``, one figure per
family (success against level, one line per law) and ``scores.png``; the sweep itself
(resumable; local pool or Ray) in ``sweep/``.

How to add a law: give it a name in :data:`LAWS` with the preset and overrides that
select it (e.g. ``("default", ["law=my-law"])`` once ``my-law`` is a ``law=`` choice of
:mod:`umsnn_mj.control.baselines`), and run ``umsnn-mj robustness PLANT --laws ...,my-law``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsnn_mj.errors import ConfigError

LAWS: dict[str, dict[str, tuple[str, list[str]]]] = {
    "manipulator": {"paper": ("default", []), "theorem1": ("theorem1", []),
                    "pd": ("default", ["law=pd"]), "computed-torque": ("default", ["law=computed-torque"])},
    "vibro-cart": {"paper": ("default", []), "theorem1": ("default", ["controller.theorem=1"]),
                   "pd": ("pd", []), "computed-torque": ("computed-torque", [])},  # gains: presets.py
}

TASKS = {
    "manipulator": {"duration": 60.0, "settle_time": 10.0, "rms": ("rms_q1", 1e-2), "tau_abs": 60.0,
                    "text": "no divergence, RMS q1 error after 10 s <= 1e-2 rad, |tau| <= 60 N m over 60 s"},
    "vibro-cart": {"duration": 6.6, "settle_time": 1.0, "rms": ("rms_theta", 0.05), "travel": 0.30,
                   "text": "no divergence, RMS theta error after 1 s <= 0.05 rad, travel within 30 % "
                           "of x_d over one 6.6 s cycle"},
}

MODEL_PARAMS = {"manipulator": ("m1", "m2", "lc1", "lc2", "I1", "I2", "c1", "c2"),
                "vibro-cart": ("M", "m", "l", "mu")}


@dataclass(frozen=True)
class Family:
    name: str
    label: str  # axis label, with the unit
    levels: tuple  # level 0 (or "off") first
    stochastic: bool


def families(plant: str) -> tuple[Family, ...]:
    arm = plant == "manipulator"
    return (
        Family("model", "model error (+- %)", (0, 5, 10, 20, 30, 50), True),
        Family("meas_noise", "measurement noise sigma (rad; qdot: 10x)", (0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2), True),
        Family("tau_noise", "torque noise sigma (N m)",
               (0, 0.1, 0.3, 1, 3, 10) if arm else (0, 0.003, 0.01, 0.03, 0.1, 0.3), True),
        Family("lag", "actuator lag time constant (ms)",
               (0, 2, 5, 10, 20, 50) if arm else (0, 0.5, 1, 2, 5, 10), False),
        Family("delay", "measurement delay (control steps)",
               (0, 1, 2, 5, 10, 20) if arm else (0, 10, 25, 50, 100, 250), False),
        Family("saturation", "torque limit (N m)",
               ("off", 40, 20, 10, 5, 2) if arm else ("off", 1, 0.7, 0.5, 0.3, 0.2), False),
        Family("pushes", "push peak (N m; cart x: N)",
               (0, 1, 3, 10, 30, 100) if arm else (0, 0.01, 0.03, 0.1, 0.3, 1), True),
    )


def is_zero(level) -> bool:
    return level in (0, "off")


def overrides(plant: str, family: str, level, seed: int) -> dict:
    """The config overrides of one rollout (seed drawn into stochastic families)."""
    if is_zero(level):
        return {}
    if family == "model":
        rng = np.random.default_rng([seed, 0x6D6F64])
        return {f"model_error_pct.{p}": float(rng.uniform(-level, level)) for p in MODEL_PARAMS[plant]}
    if family == "meas_noise":
        return {"perturb.q_noise": f"{level},{level}", "perturb.qd_noise": f"{10 * level},{10 * level}"}
    if family == "tau_noise":
        return {"perturb.tau_noise": level}
    if family == "lag":
        return {"perturb.tau_lag": level * 1e-3}
    if family == "delay":
        return {"perturb.meas_delay": int(level)}
    if family == "saturation":
        return {"perturb.tau_limit": level}
    if family == "pushes":
        return {"perturb.push": f"{level},{level}", "perturb.push_interval": 5.0, "perturb.push_width": 0.05}
    raise ConfigError(f"unknown family {family!r}")


SEEDS = 8  # seeds per level of a stochastic family (--quick: 2)


def n_seeds(*, quick: bool = False, seeds: int | None = None) -> int:
    """Seeds per level of a stochastic family: ``seeds``, else :data:`SEEDS` (2 with ``quick``)."""
    if seeds is None:
        return 2 if quick else SEEDS
    if not (isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1):
        raise ConfigError(f"seeds = {seeds!r}: an integer >= 1")
    return seeds


def plan(plant: str, laws, *, quick: bool = False, seeds: int | None = None) -> list[dict]:
    """Every rollout: law, family, level, seed and its overrides (the nominal run once per law).
    ``seeds``: see :func:`n_seeds`; seed s draws the same perturbation whatever ``seeds`` is, so
    fewer seeds are a subset of more."""
    fams = families(plant)
    seeds = n_seeds(quick=quick, seeds=seeds)
    if quick:  # three levels per family (0, the second, the last)
        fams = tuple(Family(f.name, f.label, (f.levels[0], f.levels[2], f.levels[-1]), f.stochastic)
                     for f in fams)
    out = []
    for law in laws:
        for f in fams:
            for level in f.levels:
                n = seeds if (f.stochastic and not is_zero(level)) else 1
                for s in range(n):
                    out.append({"law": law, "family": f.name, "level": level,
                                "seed": s if n > 1 else 0, "overrides": overrides(plant, f.name, level, s)})
    return out


def build_spec(plant: str, laws, *, quick: bool = False, out: Path, duration: float | None = None,
               seeds: int | None = None):
    from umsnn_mj.studies.spec import parse_spec

    task = TASKS[plant]
    unknown = [law for law in laws if law not in LAWS[plant]]
    if unknown:
        raise ConfigError(f"unknown law(s) {', '.join(unknown)}: allowed {', '.join(LAWS[plant])}")
    rows = plan(plant, laws, quick=quick, seeds=seeds)
    variants = []
    for i, r in enumerate(rows):
        preset, extra = LAWS[plant][r["law"]]
        v = {"name": f"{i:04d}/{r['law']}/{r['family']}/{r['level']}/{r['seed']}", "preset": preset,
             "seed": r["seed"]}
        for o in extra:
            k, x = o.split("=", 1)
            v[k] = x
        v.update(r["overrides"])
        variants.append(v)
    if duration is None:
        duration = 20.0 if (quick and plant == "manipulator") else task["duration"]
    raw = {"name": f"robustness-{plant}", "plant": plant, "duration": duration,
           "metrics": ["rms_q1", "max_q1", "tau_min", "tau_max", "t_tau_alarm"] if plant == "manipulator"
           else ["rms_theta", "max_theta", "cart_displacement", "tau_min", "tau_max"],
           "base": {"sim.settle_time": task["settle_time"], "log.scene": False},
           "out": str(out), "variants": variants}
    return parse_spec(raw, source=f"robustness {plant}"), rows


def nominal_travel(plant_cfg) -> float:
    """The cart reference's x_d travel over one cycle (the task's nominal)."""
    from umsnn_mj.sim.reference import cart_reference

    c = plant_cfg
    dt = c.sim.control_period
    n = int(round(c.reference.period / dt))
    t = np.arange(n + 1) * dt
    x = cart_reference(t, c.q0, c.reference, c.params).q_d[:, 1]
    return float(x[-1] - x[0])


def succeeded(plant: str, row: dict, travel0: float | None = None) -> bool:
    task = TASKS[plant]
    if row["diverged"]:
        return False
    key, bound = task["rms"]
    v = row.get(key)
    if v is None or not (math.isfinite(float(v)) and float(v) <= bound):
        return False
    if "tau_abs" in task:
        lo, hi = row.get("tau_min"), row.get("tau_max")
        if lo is None or hi is None or max(abs(float(lo)), abs(float(hi))) > task["tau_abs"]:
            return False
    if "travel" in task:
        d = row.get("cart_displacement")
        if d is None or travel0 is None or abs(float(d) / travel0 - 1) > task["travel"]:
            return False
    return True


def scorecard(plant: str, laws, rows: list[dict], results: list[dict], travel0=None) -> dict:
    """Success per (law, family, level), family scores, overall score."""
    fams = {f.name: f for f in families(plant)}
    ok = [succeeded(plant, r, travel0) for r in results]
    table: dict = {}
    for (r, s) in zip(rows, ok):
        cell = table.setdefault(r["law"], {}).setdefault(r["family"], {}).setdefault(str(r["level"]), [])
        cell.append(bool(s))
    card = {"plant": plant, "task": TASKS[plant]["text"], "laws": {}}
    for law in laws:
        fam_scores, levels = {}, {}
        for fname, by_level in table.get(law, {}).items():
            levels[fname] = {lv: sum(v) / len(v) for lv, v in by_level.items()}
            nonzero = [x for lv, v in by_level.items() if not is_zero(_level(lv)) for x in v]
            fam_scores[fname] = sum(nonzero) / len(nonzero) if nonzero else None
        scores = [v for v in fam_scores.values() if v is not None]
        card["laws"][law] = {"families": fam_scores, "levels": levels,
                             "overall": sum(scores) / len(scores) if scores else None}
    run_levels = {f: [str(v) for v in x.levels if any(str(v) in card["laws"][law]["levels"].get(f, {})
                                                    for law in laws)] for f, x in fams.items()}
    card["families"] = {f: {"label": x.label, "levels": run_levels[f], "stochastic": x.stochastic}
                        for f, x in fams.items() if run_levels[f]}
    return card


def _level(text: str):
    if text == "off":
        return "off"
    x = float(text)
    return int(x) if x.is_integer() else x


def write_outputs(card: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    laws = list(card["laws"])
    fams = list(card["families"])
    for f in fams:
        info = card["families"][f]
        fig, ax = plt.subplots(figsize=(5.0, 3.2))
        xs = list(range(len(info["levels"])))
        for law in laws:
            lv = card["laws"][law]["levels"].get(f, {})
            ys = [100 * lv[x] if x in lv else np.nan for x in info["levels"]]
            ax.plot(xs, ys, marker="o", label=law)
        ax.set_xticks(xs, info["levels"])
        ax.set_xlabel(info["label"])
        ax.set_ylabel("succeeded (%)")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(f"{card['plant']}: {f}")
        fig.tight_layout()
        p = out / f"fig_{f}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    fig, ax = plt.subplots(figsize=(8.0, 3.4))
    width = 0.8 / max(len(laws), 1)
    groups = fams + ["overall"]
    for i, law in enumerate(laws):
        s = card["laws"][law]
        ys = [100 * (s["families"].get(f) or 0.0) for f in fams] + [100 * (s["overall"] or 0.0)]
        ax.bar(np.arange(len(groups)) + (i - (len(laws) - 1) / 2) * width, ys, width, label=law)
    ax.set_xticks(range(len(groups)), groups, rotation=20)
    ax.set_ylabel("score (% succeeded)")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7, ncol=len(laws))
    ax.set_title(f"{card['plant']}: robustness scores")
    fig.tight_layout()
    p = out / "scores.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    files.append(p)
    (out / "scorecard.json").write_text(json.dumps(card, indent=1, sort_keys=True) + "\n")
    files.append(out / "scorecard.json")
    (out / "scorecard.md").write_text(markdown(card) + "\n")
    files.append(out / "scorecard.md")
    return files


def markdown(card: dict) -> str:
    laws = list(card["laws"])
    fams = list(card["families"])
    lines = [f"### {card['plant']}: robustness scorecard", "",
             f"Task: {card['task']}. A cell is the fraction of the rollouts at the family's "
             "non-zero levels that succeeded"
             + (f" ({card['seeds']} seeds per level of a stochastic family, {card['rollouts']} rollouts)."
                if "seeds" in card else "."), "",
             "| law | " + " | ".join(fams) + " | **overall** |",
             "|---|" + "---|" * (len(fams) + 1)]
    for law in laws:
        s = card["laws"][law]
        cells = [("n/a" if s["families"].get(f) is None else f"{s['families'][f]:.2f}") for f in fams]
        overall = "n/a" if s["overall"] is None else f"**{s['overall']:.2f}**"
        lines.append(f"| {law} | " + " | ".join(cells) + f" | {overall} |")
    lines.append("")
    lines += ["Success per level (level 0 / off: the unperturbed run):", "",
              "| family | levels | " + " | ".join(laws) + " |", "|---|---|" + "---|" * len(laws)]
    for f in fams:
        info = card["families"][f]
        cells = [" ".join(f"{card['laws'][law]['levels'].get(f, {}).get(lv, float('nan')):.2f}"
                          for lv in info["levels"]) for law in laws]
        lines.append(f"| {f} | {info['label']}: {', '.join(info['levels'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def robustness_cli(*, plant: str, laws=None, quick: bool = False, backend: str = "local",
                   address=None, workers=None, out=None, progress: bool = True,
                   duration: float | None = None, seeds: int | None = None) -> int:
    """Run (or resume) the scorecard of ``plant`` and write it; ``duration`` shortens every
    rollout (a smoke test: the task's criteria then judge the shorter runs)."""
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.studies.sweep import read_manifest, result_rows, run_sweep

    get_plant(plant)
    laws = list(laws or LAWS[plant])
    root = Path(out) if out else Path("runs/robustness") / plant
    if quick:
        root = root.with_name(root.name + "-quick") if out is None else root
    root.mkdir(parents=True, exist_ok=True)
    spec, rows = build_spec(plant, laws, quick=quick, out=root / "sweep", duration=duration, seeds=seeds)
    run_sweep(spec, backend=backend, address=address, workers=workers, progress=progress)
    man = read_manifest(root / "sweep")
    by_index = {r["index"]: r for r in result_rows(root / "sweep", man)}
    results = [by_index[i] for i in range(len(rows))]
    travel0 = nominal_travel(get_preset(plant)) if plant == "vibro-cart" else None
    card = scorecard(plant, laws, rows, results, travel0)
    card["quick"] = quick
    card["seeds"] = n_seeds(quick=quick, seeds=seeds)
    card["rollouts"] = len(rows)
    card["distinct_rollouts"] = len({j["key"] for j in man["jobs"]})
    for p in write_outputs(card, root):
        print(p)
    print(markdown(card))
    return 0
