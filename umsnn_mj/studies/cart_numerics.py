"""``umsnn-mj study cart-numerics``: what the vibro-cart's numerics cost, and what they change.

At the cart's 2e-5 s step (the paper's gains need it), each :class:`Setting` (MuJoCo's
integrator, the cart's collision geometry on the floor, the friction cone, noslip
iterations, the constraint solver's iterations and tolerance) is measured for

* **cost**: bare ``mj_step`` at rest (us per step, best of ``repeats``), and the closed
  loop of the default preset (the fast path, no log) in wall and CPU seconds per simulated
  second, best of ``repeats`` (CPU time is the fairer figure on a shared machine);
* **the answers that matter**, from that closed loop over one 6.6 s cycle: the travel per
  cycle (against the reference's x_d), the largest |theta error| after 1 s, the torque range
  (and, reported without a tolerance, the torque's total variation: its chatter);
  and, with the pendulum prescribed (:mod:`umsnn_mj.crosscheck.friction`): the creep under the
  sub-threshold drive (drift of the cycle mean of x, and its largest |x|), the supra-threshold
  travel against the analytic stick-slip cart, and one default cycle against it (the
  cross-check's figures, here at the study's step).

Each figure is compared with the reference setting (:data:`REFERENCE`: RK4, box corners,
elliptic cone, 20 noslip iterations, ``models/vibro_cart_reference.xml``) under the tolerances of
:data:`TOLERANCES` (each with its reason); a setting is *within* when all of them hold. The
study prints a markdown table and writes ``cart_numerics.{md,csv,json}`` into a folder it
creates (or one it wrote before).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from umsnn_mj.errors import ConfigError

STEP = 2e-5  # s, the cart's physics and control step (the default preset's)


@dataclasses.dataclass(frozen=True)
class Setting:
    """The numerics of the contact cart's MuJoCo model (``vibro_cart.load_model`` options)."""

    integrator: str = "rk4"  # MuJoCo's integrator (sim.integrator)
    contact: str = "box"  # collision geometry under the cart (vibro_cart.CONTACTS)
    cone: str = "elliptic"  # friction cone
    noslip: int = 20  # noslip iterations (0: off)
    iterations: int = 100  # constraint solver's iterations
    tolerance: float = 1e-8  # constraint solver's tolerance

    @property
    def label(self) -> str:
        return f"{self.integrator} {self.contact} {self.cone} ns{self.noslip} it{self.iterations} tol{self.tolerance:g}"

    def model_options(self) -> dict:
        return {
            "integrator": self.integrator,
            "contact": self.contact,
            "cone": self.cone,
            "noslip_iterations": self.noslip,
            "iterations": self.iterations,
            "tolerance": self.tolerance,
        }


REFERENCE = Setting()  # RK4, box corners, elliptic, noslip 20, solver 100 / 1e-8 (MuJoCo's)
REFERENCE_MJCF = "vibro_cart_reference.xml"  # REFERENCE as an MJCF (run it with sim.integrator=rk4)


def mjcf_setting(path=None) -> Setting:
    """The numerics the shipped contact MJCF (or ``path``) compiles to, as a :class:`Setting`."""
    from umsnn_mj.models import INTEGRATORS, integrator_enum
    from umsnn_mj.plants import vibro_cart

    model = vibro_cart.load_model(None, path=path)
    integ = next(n for n in INTEGRATORS if integrator_enum(n) == model.opt.integrator)
    names = vibro_cart.cart_contact_geoms(model)
    contact = "box" if names == ["cart"] else None
    for key, shape in vibro_cart.CONTACTS.items():
        if (
            shape is not None
            and len(names) == len(shape[1])
            and all(
                model.geom_type[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)]
                == getattr(mujoco.mjtGeom, f"mjGEOM_{shape[0].upper()}")
                for n in names
            )
        ):
            contact = key
    cone = "elliptic" if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else "pyramidal"
    return Setting(
        integrator=integ,
        contact=contact,
        cone=cone,
        noslip=int(model.opt.noslip_iterations),
        iterations=int(model.opt.iterations),
        tolerance=float(model.opt.tolerance),
    )


def _e(**kw) -> Setting:
    return dataclasses.replace(REFERENCE, integrator="euler", **kw)


# One factor at a time around REFERENCE and around Euler, then the combinations of the cheap ones.
GRID = (
    REFERENCE,
    dataclasses.replace(REFERENCE, integrator="implicitfast"),
    _e(),
    _e(contact="spheres"),
    _e(contact="capsule"),
    _e(contact="sphere"),
    _e(cone="pyramidal"),
    _e(noslip=0),
    _e(noslip=5),
    _e(cone="pyramidal", noslip=0),
    _e(iterations=5, tolerance=1e-6),
    _e(contact="spheres", noslip=0),
    _e(contact="capsule", noslip=0),
    _e(contact="sphere", noslip=0),
    _e(contact="sphere", noslip=5),
    _e(contact="sphere", noslip=0, iterations=5, tolerance=1e-6),
)
QUICK_GRID = (REFERENCE, _e())
# The shipped default (models/vibro_cart.xml, the cart presets' sim.integrator): see
# docs/cart_numerics.md for why this one among the settings within the tolerances.
DEFAULT = _e(contact="spheres", noslip=0)

# Tolerances against REFERENCE: (figure, kind, bound, reason). kind "rel": |x / x_reference - 1|;
# "range": |x - x_reference| / (reference's torque range); "abs": |x| itself.
TOLERANCES = (
    (
        "travel_cm",
        "rel",
        0.01,
        (
            "the cart's travel per cycle within 1 % of the reference setting's 7.11 cm (the figure "
            "the paper gives is 'about 7 cm'; x_d is 6.99 cm, 1.7 % below)"
        ),
    ),
    (
        "theta_err_max",
        "rel",
        0.25,
        (
            "max |theta error| after 1 s is ~6e-5 rad, 1/800 of the task's 0.05 rad; the integrators "
            "differ by their own truncation (measured: Euler 12 % below RK4), 25 % keeps the figure's "
            "first digit"
        ),
    ),
    (
        "tau_min",
        "range",
        0.01,
        ("the torque follows the reference; 1 % of the range (1e-2 N m) is the printed figure's last digit"),
    ),
    ("tau_max", "range", 0.01, "as tau_min"),
    (
        "creep_drift_m",
        "abs",
        1e-8,
        (
            "the cross-check's creep bound: an exact Coulomb contact below its limit does not move; "
            "1e-8 m is 1e-6 of the supra-threshold travel"
        ),
    ),
    ("creep_excursion_m", "abs", 1e-5, "the cross-check's bound on the soft friction's elastic give (solref 0.02 s)"),
    ("supra_travel_err", "abs", None, "the cross-check's: |x(T) - stick-slip| <= 1 % of the analytic travel + 1e-5 m"),
    (
        "cycle_travel_rel",
        "abs",
        0.03,
        (
            "the cross-check's: one default cycle within 3 % of the stick-slip cart (the soft "
            "friction's turn-round, +1.7 % measured)"
        ),
    ),
)


def _bare_us(model, n: int, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        for _ in range(min(n, 2000)):  # the cart settles into its contacts
            mujoco.mj_step(model, data)
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, data)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def closed_loop(setting: Setting, *, duration: float, repeats: int = 1) -> dict:
    """The default cart preset with ``setting``'s model: cost and the answers of its metrics."""
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.runner import simulate
    from umsnn_mj.studies.robustness import nominal_travel

    cfg = get_preset("vibro-cart")
    cfg = apply_overrides(
        cfg, [f"sim.integrator={setting.integrator}", f"sim.timestep={STEP}", f"sim.duration={duration}"]
    )
    model = get_plant("vibro-cart").load_model(cfg.true_params(), timestep=STEP, **setting.model_options())
    simulate(apply_overrides(cfg, ["sim.duration=0.01"]), model=model)  # warm-up (numba cache)
    wall = cpu = math.inf
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        r = simulate(cfg, model=model)
        wall = min(wall, time.perf_counter() - w0)
        cpu = min(cpu, time.process_time() - c0)
    m = r.metrics
    travel = m.get("cart_travel_cycle_mean")
    return {
        "wall_per_sim_s": wall / duration,
        "cpu_per_sim_s": cpu / duration,
        "diverged": bool(m["diverged"]),
        "travel_cm": None if travel is None else 100.0 * travel,
        "x_d_travel_cm": 100.0 * nominal_travel(cfg),
        "theta_err_max": m.get("max_theta"),
        "theta_err_rms": m.get("rms_theta"),
        "tau_min": m["tau_min"],
        "tau_max": m["tau_max"],
        "tau_total_variation": m["tau_total_variation"],
    }


class _Analytic:
    """The analytic stick-slip figures (one per motion), computed once per study."""

    def __init__(self, creep_duration: float, supra_duration: float):
        from umsnn_mj.crosscheck import friction as fr
        from umsnn_mj.plants.vibro_cart import VibroCartParams

        self.p = VibroCartParams()
        self.motions = fr.cart_motions(self.p)
        self.cycle = fr.ReferenceMotion()
        self.creep_duration, self.supra_duration = creep_duration, supra_duration
        self.supra = (
            fr.analytic_stick_slip_cart(self.motions["supra-threshold"], self.p, supra_duration)["x_end"]
            if supra_duration
            else None
        )
        self.cycle_x = fr.analytic_stick_slip_cart(self.cycle, self.p, self.cycle.config.period)["x_end"]


def prescribed(setting: Setting, ref: _Analytic, *, cycle: bool = True) -> dict:
    """Creep, supra-threshold travel and one default cycle, the pendulum prescribed."""
    from umsnn_mj.crosscheck import friction as fr

    opts = setting.model_options()
    cone, noslip = opts.pop("cone"), opts.pop("noslip_iterations")
    kw = {"cone": cone, "noslip_iterations": noslip, "timestep": STEP, "model_options": opts}
    sub = ref.motions["sub-threshold"]
    r = fr.simulate_prescribed_cart(sub, ref.p, ref.creep_duration, **kw)
    out = {
        "creep_drift_m": abs(fr._drift(r["t"], r["x"], 2 * np.pi / sub.w, sub.ramp)),
        "creep_excursion_m": r["x_max"],
    }
    if ref.supra_duration > 0:
        r = fr.simulate_prescribed_cart(ref.motions["supra-threshold"], ref.p, ref.supra_duration, **kw)
        out["supra_travel_err"] = abs(r["x_end"] - ref.supra)
        out["supra_travel_tol"] = fr.TOL_TRAVEL_REL * abs(ref.supra) + 1e-5
    if cycle:
        r = fr.simulate_prescribed_cart(ref.cycle, ref.p, ref.cycle.config.period, **kw)
        out["cycle_travel_rel"] = abs(r["x_end"] / ref.cycle_x - 1.0)
    return out


def judge(row: dict, reference: dict) -> list[str]:
    """The figures of ``row`` outside their tolerance against ``reference`` (empty: within)."""
    bad = []
    span = reference["tau_max"] - reference["tau_min"]
    for name, kind, bound, _ in TOLERANCES:
        x = row.get(name)
        if x is None:
            continue
        if kind == "rel":
            ok = reference.get(name) is not None and abs(x / reference[name] - 1.0) <= bound
        elif kind == "range":
            ok = abs(x - reference[name]) <= bound * span
        else:
            ok = abs(x) <= (row["supra_travel_tol"] if bound is None else bound)
        if not ok:
            bad.append(name)
    if row.get("diverged"):
        bad.append("diverged")
    return bad


def run_study(
    *,
    grid=GRID,
    duration: float = 6.6,
    creep_duration: float = 5.0,
    supra_duration: float = 5.0,
    cycle: bool = True,
    repeats: int = 2,
    bare_steps: int = 20000,
    progress=print,
) -> dict:
    """Every setting of ``grid``: cost and answers, judged against the first (``REFERENCE``)."""
    from umsnn_mj.plants import get_plant

    if not grid or grid[0] != REFERENCE:
        raise ConfigError("the study's grid starts with the reference setting (REFERENCE)")
    if not (duration > 0 and creep_duration >= 3.0 and supra_duration >= 0):
        raise ConfigError(
            "cart-numerics: duration > 0, creep_duration >= 3 s (a full cycle "
            "after the 1 s ramp and one before the end), supra_duration >= 0"
        )
    ref = _Analytic(creep_duration, supra_duration)
    plant = get_plant("vibro-cart")
    rows = []
    for s in grid:
        model = plant.load_model(None, timestep=STEP, **s.model_options())
        row = {
            "setting": s.label,
            **dataclasses.asdict(s),
            "contacts": _ncon(model),
            "bare_us": _bare_us(model, bare_steps, repeats),
        }
        row.update(closed_loop(s, duration=duration, repeats=repeats))
        row.update(prescribed(s, ref, cycle=cycle))
        rows.append(row)
        if progress:
            progress(f"  {s.label}: {row['cpu_per_sim_s']:.2f} s CPU per simulated s")
    reference = rows[0]
    for row in rows:
        row["outside"] = judge(row, reference)
        row["within"] = not row["outside"]
        row["real_time_factor"] = 1.0 / row["cpu_per_sim_s"]
    ok = [r for r in rows if r["within"]]
    best = min(ok, key=lambda r: r["cpu_per_sim_s"])["setting"] if ok else None
    return {
        "step_s": STEP,
        "duration_s": duration,
        "creep_duration_s": creep_duration,
        "supra_duration_s": supra_duration,
        "repeats": repeats,
        "rows": rows,
        "cheapest_within": best,
        "machine": _machine(),
        "mujoco": mujoco.__version__,
        "date_utc": time.strftime("%Y-%m-%d", time.gmtime()),
        "tolerances": [{"figure": n, "kind": k, "bound": b, "reason": why} for n, k, b, why in TOLERANCES],
    }


def _ncon(model) -> int:
    """Contacts of the cart at rest, once it has settled on the floor (0.004 s)."""
    data = mujoco.MjData(model)
    for _ in range(round(0.004 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return int(data.ncon)


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


COLUMNS = (  # (key, header, format)
    ("setting", "setting", "{}"),
    ("contacts", "contacts", "{}"),
    ("bare_us", "mj_step (us)", "{:.2f}"),
    ("cpu_per_sim_s", "loop CPU s / sim s", "{:.2f}"),
    ("wall_per_sim_s", "loop wall s / sim s", "{:.2f}"),
    ("travel_cm", "travel (cm)", "{:.4f}"),
    ("x_d_travel_cm", "x_d (cm)", "{:.4f}"),
    ("theta_err_max", "max theta err (rad)", "{:.2e}"),
    ("tau_min", "tau min", "{:.4f}"),
    ("tau_max", "tau max", "{:.4f}"),
    ("tau_total_variation", "tau TV (N m)", "{:.2f}"),
    ("creep_drift_m", "creep (m)", "{:.1e}"),
    ("creep_excursion_m", "excursion (m)", "{:.1e}"),
    ("supra_travel_err", "supra travel err (m)", "{:.1e}"),
    ("cycle_travel_rel", "cycle vs stick-slip", "{:.2%}"),
    ("within", "within", "{}"),
)


def _cell(row, key, fmt) -> str:
    x = row.get(key)
    if x is None:
        return "-"
    if key == "within":
        return "yes" if x else "no: " + ", ".join(row["outside"])
    return fmt.format(x)


def markdown(study: dict) -> str:
    head = "| " + " | ".join(h for _, h, _ in COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in COLUMNS) + "|"
    lines = [head, sep]
    for r in study["rows"]:
        lines.append("| " + " | ".join(_cell(r, k, f) for k, _, f in COLUMNS) + " |")
    lines.append("")
    lines.append(
        f"step {study['step_s']:g} s; closed loop over {study['duration_s']:g} s, best of "
        f"{study['repeats']}; creep over {study['creep_duration_s']:g} s; MuJoCo "
        f"{study['mujoco']}; {study['machine']}; {study['date_utc']}."
    )
    lines.append(f"cheapest setting within the tolerances: {study['cheapest_within']}")
    return "\n".join(lines) + "\n"


def to_csv(study: dict) -> str:
    keys = [k for k in study["rows"][0] if k != "outside"] + ["outside"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in study["rows"]:
        w.writerow({**r, "outside": ";".join(r["outside"])})
    return buf.getvalue()


OUTPUTS = ("cart_numerics.md", "cart_numerics.csv", "cart_numerics.json")


def check_out(out) -> Path:
    """``out`` if the study may write there: absent, or a folder holding only its own files."""
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise ConfigError(f"{out}: exists and is not a folder")
        foreign = sorted(p.name for p in out.iterdir() if p.name not in OUTPUTS)
        if foreign:
            raise ConfigError(
                f"{out}: holds files this study did not write ({', '.join(foreign[:3])}); choose another --out"
            )
    return out


def write_outputs(study: dict, out: Path) -> list[Path]:
    """Write the three files into ``out`` (created; or one holding only these files)."""
    out = check_out(out)
    out.mkdir(parents=True, exist_ok=True)
    texts = (markdown(study), to_csv(study), json.dumps(study, indent=2, allow_nan=False) + "\n")
    paths = []
    for name, text in zip(OUTPUTS, texts):
        path = out / name
        tmp = out / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(text)
        os.replace(tmp, path)
        paths.append(path)
    return paths


def study_cli(*, quick: bool = False, out: str | None = None) -> int:
    """``umsnn-mj study cart-numerics``: the whole grid (``--quick``: two settings, short runs)."""
    root = check_out(Path(out) if out else Path("runs") / ("cart-numerics-quick" if quick else "cart-numerics"))
    if quick:
        study = run_study(
            grid=QUICK_GRID,
            duration=0.2,
            creep_duration=3.0,
            supra_duration=0.0,
            cycle=False,
            repeats=1,
            bare_steps=2000,
        )
    else:
        study = run_study()
    print(markdown(study), end="")
    for p in write_outputs(study, root):
        print(f"wrote {p}")
    return 0
