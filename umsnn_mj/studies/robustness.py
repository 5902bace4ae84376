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

Any law of the registry takes part as it is spelt for ``run --law``: ``umsnn-mj robustness
PLANT --laws paper,pd,my_law.py:MyLaw`` (``paper`` and ``theorem1`` are the paper's law on its
presets, :data:`LAWS`); it then runs on the plant's default preset.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsnn_mj.errors import ConfigError

LAWS: dict[str, dict[str, tuple[str, list[str]]]] = {
    "manipulator": {
        "paper": ("default", []),
        "theorem1": ("theorem1", []),
        "pd": ("default", ["law=pd"]),
        "computed-torque": ("default", ["law=computed-torque"]),
    },
    "vibro-cart": {
        "paper": ("default", []),
        "theorem1": ("default", ["controller.theorem=1"]),
        "pd": ("pd", []),
        "computed-torque": ("computed-torque", []),
    },  # gains: presets.py
}

TASKS = {
    "manipulator": {
        "duration": 60.0,
        "quick_duration": 20.0,
        "settle_time": 10.0,
        "rms": ("rms_q1", 1e-2),
        "tau_abs": 60.0,
        "metrics": ("rms_q1", "max_q1", "tau_min", "tau_max", "t_tau_alarm"),
        "text": "no divergence, RMS q1 error after 10 s <= 1e-2 rad, |tau| <= 60 N m over 60 s",
    },
    "vibro-cart": {
        "duration": 6.6,
        "settle_time": 1.0,
        "rms": ("rms_theta", 0.05),
        "travel": 0.30,
        "metrics": ("rms_theta", "max_theta", "cart_displacement", "tau_min", "tau_max"),
        "text": "no divergence, RMS theta error after 1 s <= 0.05 rad, travel within 30 % of x_d over one 6.6 s cycle",
    },
}

MODEL_PARAMS = {"manipulator": ("m1", "m2", "lc1", "lc2", "I1", "I2", "c1", "c2"), "vibro-cart": ("M", "m", "l", "mu")}


@dataclass(frozen=True)
class Family:
    name: str
    label: str  # axis label, with the unit
    levels: tuple  # level 0 (or "off") first
    stochastic: bool


# per plant, the levels of each family: the arm's torques are tens of N m, the cart's tenths
LEVELS = {
    "manipulator": {
        "tau_noise": (0, 0.1, 0.3, 1, 3, 10),
        "lag": (0, 2, 5, 10, 20, 50),
        "delay": (0, 1, 2, 5, 10, 20),
        "saturation": ("off", 40, 20, 10, 5, 2),
        "pushes": (0, 1, 3, 10, 30, 100),
    },
    "vibro-cart": {
        "tau_noise": (0, 0.003, 0.01, 0.03, 0.1, 0.3),
        "lag": (0, 0.5, 1, 2, 5, 10),
        "delay": (0, 10, 25, 50, 100, 250),
        "saturation": ("off", 1, 0.7, 0.5, 0.3, 0.2),
        "pushes": (0, 0.01, 0.03, 0.1, 0.3, 1),
    },
}


def families(plant: str) -> tuple[Family, ...]:
    lv = LEVELS[plant]
    return (
        Family("model", "model error (+- %)", (0, 5, 10, 20, 30, 50), True),
        Family("meas_noise", "measurement noise sigma (rad; qdot: 10x)", (0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2), True),
        Family("tau_noise", "torque noise sigma (N m)", lv["tau_noise"], True),
        Family("lag", "actuator lag time constant (ms)", lv["lag"], False),
        Family("delay", "measurement delay (control steps)", lv["delay"], False),
        Family("saturation", "torque limit (N m)", lv["saturation"], False),
        Family("pushes", "push peak (N m; cart x: N)", lv["pushes"], True),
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
        fams = tuple(Family(f.name, f.label, (f.levels[0], f.levels[2], f.levels[-1]), f.stochastic) for f in fams)
    out = []
    for law in laws:
        for f in fams:
            for level in f.levels:
                n = seeds if (f.stochastic and not is_zero(level)) else 1
                for s in range(n):
                    out.append(
                        {
                            "law": law,
                            "family": f.name,
                            "level": level,
                            "seed": s if n > 1 else 0,
                            "overrides": overrides(plant, f.name, level, s),
                        }
                    )
    return out


def build_spec(
    plant: str, laws, *, quick: bool = False, out: Path, duration: float | None = None, seeds: int | None = None
):
    from umsnn_mj.studies.spec import parse_spec

    task = TASKS[plant]
    entries = {law_name(plant, law): law_entry(plant, law) for law in laws}
    if len(entries) != len(laws):
        raise ConfigError(f"laws {', '.join(laws)}: two of them have the same name")
    laws = list(entries)
    rows = plan(plant, laws, quick=quick, seeds=seeds)
    variants = []
    for i, r in enumerate(rows):
        preset, extra = entries[r["law"]]
        v = {"name": f"{i:04d}/{r['law']}/{r['family']}/{r['level']}/{r['seed']}", "preset": preset, "seed": r["seed"]}
        for o in extra:
            k, x = o.split("=", 1)
            v[k] = x
        v.update(r["overrides"])
        variants.append(v)
    if duration is None:
        duration = task.get("quick_duration", task["duration"]) if quick else task["duration"]
    raw = {
        "name": f"robustness-{plant}",
        "plant": plant,
        "duration": duration,
        "metrics": list(task["metrics"]),
        "base": {"sim.settle_time": task["settle_time"], "log.scene": False},
        "out": str(out),
        "variants": variants,
    }
    return parse_spec(raw, source=f"robustness {plant}"), rows


def law_name(plant: str, law: str) -> str:
    """A scorecard law's name in its tables: a named variant as it is, a registry law by its
    name (a law file's class by its ``name`` or class name, not its path)."""
    if law in LAWS[plant]:
        return law
    from umsnn_mj.control.registry import resolve_law

    return resolve_law(law_entry(plant, law)[1][0].split("=", 1)[1]).name


def law_entry(plant: str, law: str) -> tuple[str, list[str]]:
    """The preset and overrides of a scorecard law: a named variant of :data:`LAWS` (the paper's
    law as ``paper``, ``theorem1``), or any law of the registry (a built-in name, an entry point,
    ``file.py:Class``, ``module:Class``) on the default preset."""
    if law in LAWS[plant]:
        return LAWS[plant][law]
    from umsnn_mj.control.registry import allowed_text, resolve_law

    try:
        spec = resolve_law(law)
    except ConfigError as exc:
        raise ConfigError(f"{exc}; or a scorecard name: {', '.join(LAWS[plant])} (allowed: {allowed_text()})") from None
    return "default", [f"law={spec.spec}"]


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
    for r, s in zip(rows, ok):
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
        card["laws"][law] = {
            "families": fam_scores,
            "levels": levels,
            "overall": sum(scores) / len(scores) if scores else None,
        }
    run_levels = {
        f: [str(v) for v in x.levels if any(str(v) in card["laws"][law]["levels"].get(f, {}) for law in laws)]
        for f, x in fams.items()
    }
    card["families"] = {
        f: {"label": x.label, "levels": run_levels[f], "stochastic": x.stochastic}
        for f, x in fams.items()
        if run_levels[f]
    }
    return card


def _level(text: str):
    if text == "off":
        return "off"
    x = float(text)
    return int(x) if x.is_integer() else x


def _write_whole(path: Path, text: str) -> None:
    """``path`` replaced whole (beside, then renamed): a stop or a full disk leaves the
    previous scorecard, never half of one."""
    import os

    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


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
    _write_whole(out / "scorecard.json", json.dumps(card, indent=1, sort_keys=True) + "\n")
    files.append(out / "scorecard.json")
    _write_whole(out / "scorecard.md", markdown(card) + "\n")
    files.append(out / "scorecard.md")
    return files


def warning(ran: float, full: float) -> str:
    return (
        f"**Warning: rollouts of {ran:g} s, shorter than the task's {full:g} s; the criteria "
        "judge the shorter runs, so these scores are not the task's.**"
    )


def markdown(card: dict) -> str:
    laws = list(card["laws"])
    fams = list(card["families"])
    ran = card.get("duration")
    full = card.get("task_duration")
    head = []
    if ran is not None:
        head = [f"Rollouts of {ran:g} s each."]
        if full is not None and ran < full:
            head = [warning(ran, full)]
        head.append("")
    lines = [
        f"### {card['plant']}: robustness scorecard",
        "",
        *head,
        f"Task: {card['task']}. A cell is the fraction of the rollouts at the family's "
        "non-zero levels that succeeded"
        + (
            f" ({card['seeds']} seeds per level of a stochastic family, {card['rollouts']} rollouts)."
            if "seeds" in card
            else "."
        ),
        "",
        "| law | " + " | ".join(fams) + " | **overall** |",
        "|---|" + "---|" * (len(fams) + 1),
    ]
    for law in laws:
        s = card["laws"][law]
        cells = [("n/a" if s["families"].get(f) is None else f"{s['families'][f]:.2f}") for f in fams]
        overall = "n/a" if s["overall"] is None else f"**{s['overall']:.2f}**"
        lines.append(f"| {law} | " + " | ".join(cells) + f" | {overall} |")
    lines.append("")
    lines += [
        "Success per level (level 0 / off: the unperturbed run):",
        "",
        "| family | levels | " + " | ".join(laws) + " |",
        "|---|---|" + "---|" * len(laws),
    ]
    for f in fams:
        info = card["families"][f]
        cells = [
            " ".join(f"{card['laws'][law]['levels'].get(f, {}).get(lv, float('nan')):.2f}" for lv in info["levels"])
            for law in laws
        ]
        lines.append(f"| {f} | {info['label']}: {', '.join(info['levels'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claim_root(root: Path, plant: str) -> None:
    """Make ``root`` this plant's scorecard folder, or refuse with one line: accepted are a
    new or empty folder and one holding this plant's scorecard or scorecard sweep."""
    from umsnn_mj.errors import check_output_dir, os_error_text

    check_output_dir(root, what="robustness folder")
    if root.is_dir() and any(root.iterdir()):
        own = False
        for f, key in (
            (root / "scorecard.json", "plant"),
            (root / "sweep" / "manifest.json", "study"),
            (root / "sweep" / "manifest.json", "name"),
        ):
            try:
                own = own or json.loads(f.read_text()).get(key) in (plant, f"robustness-{plant}")
            except (OSError, ValueError, AttributeError):
                pass
        if not own:
            raise ConfigError(
                f"{root} is not empty and holds no {plant} robustness study: "
                "choose another --out (a new or empty folder)"
            )
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create {root}: {os_error_text(exc)}; choose another --out") from None


def robustness_cli(
    *,
    plant: str,
    laws=None,
    quick: bool = False,
    backend: str = "local",
    address=None,
    workers=None,
    out=None,
    progress: bool = True,
    duration: float | None = None,
    seeds: int | None = None,
) -> int:
    """Run (or resume) the scorecard of ``plant`` and write it; ``duration`` shortens every
    rollout (a smoke test: the task's criteria then judge the shorter runs)."""
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.studies.sweep import read_manifest, result_rows, run_sweep

    get_plant(plant)
    if laws is not None and not laws:
        raise ConfigError("laws: an empty list; name at least one of " + ", ".join(LAWS[plant]))
    laws = list(laws or LAWS[plant])
    if duration is not None and not (isinstance(duration, (int, float)) and duration > 0):
        raise ConfigError(f"--duration {duration!r}: a positive number of seconds")
    root = Path(out) if out else Path("runs/robustness") / plant
    if quick:
        root = root.with_name(root.name + "-quick") if out is None else root
    claim_root(root, plant)  # before the plan is built: a folder that is not ours fails at once
    spec, rows = build_spec(plant, laws, quick=quick, out=root / "sweep", duration=duration, seeds=seeds)
    laws = list(dict.fromkeys(r["law"] for r in rows))  # as the tables name them
    run_sweep(spec, backend=backend, address=address, workers=workers, progress=progress, study=f"robustness-{plant}")
    man = read_manifest(root / "sweep")
    by_index = {r["index"]: r for r in result_rows(root / "sweep", man)}
    results = [by_index[i] for i in range(len(rows))]
    travel0 = nominal_travel(get_preset(plant)) if "travel" in TASKS[plant] else None
    card = scorecard(plant, laws, rows, results, travel0)
    card["quick"] = quick
    card["seeds"] = n_seeds(quick=quick, seeds=seeds)
    card["rollouts"] = len(rows)
    card["distinct_rollouts"] = len({j["key"] for j in man["jobs"]})
    card["duration"] = spec.duration
    card["task_duration"] = TASKS[plant]["duration"]
    for p in write_outputs(card, root):
        print(p)
    print(markdown(card))
    if spec.duration < TASKS[plant]["duration"]:
        import sys

        print(
            f"umsnn-mj robustness: {warning(spec.duration, TASKS[plant]['duration'])}".replace("**", ""),
            file=sys.stderr,
        )
    return 0
