"""Cross-check: MuJoCo against the paper's equations.

One file per kind of check, each a function returning a plain dict
``{"plant", "check", "rows": [...], "details": {...}}``; every row is
``{"check", "case", "what", "error", "tol", "unit", "bound", "passed", "reason"}``
(:func:`umsnn_mj.crosscheck.common.row`), and each tolerance sits beside the
check it bounds, with its one-line reason:

* :mod:`~umsnn_mj.crosscheck.states` (:func:`check_random_states`): at seeded
  random (q, qdot, tau) states, with gravity on and off, MuJoCo's mass matrix
  (``mj_fullM``) vs D(q), its ``qfrc_bias`` vs C(q, qdot) qdot + G(q), and its
  forward acceleration vs the analytic ``forward_dynamics``.
* :mod:`~umsnn_mj.crosscheck.trajectories` (:func:`check_trajectories`):
  open-loop runs from the paper's initial states, MuJoCo RK4 at several time
  steps vs the analytic ODE integrated tightly by scipy (DOP853), with and
  without disturbance and Coulomb friction, and RK4's observed order.
* :mod:`~umsnn_mj.crosscheck.friction` (:func:`check_cart_friction`): the
  vibro-driven cart under a prescribed pendulum motion below and above the
  friction limit: net displacement and creep of the contact model (several cone
  / noslip settings), the constant Coulomb variant and an analytic stick-slip
  model, and one cycle of the default theta_d.

This module runs them (:func:`run_checks`), prints one table
(:func:`format_table`), optionally writes every number as JSON
(:func:`write_json`), and :func:`crosscheck_cli` raises
:class:`~umsnn_mj.errors.ToleranceError` when a row fails.
"""

from __future__ import annotations

import json
import math
import os
import uuid
from pathlib import Path

import numpy as np

from umsnn_mj.crosscheck.friction import (
    CART_CHECKED,
    CART_SETTINGS,
    KD,
    KP,
    REASON_CYCLE,
    REASON_DRIFT,
    REASON_EXCURSION,
    REASON_TRAVEL,
    SS_STEP,
    TOL_CYCLE_REL,
    TOL_DRIFT,
    TOL_TRAVEL_REL,
    PendulumMotion,
    ReferenceMotion,
    analytic_stick_slip_cart,
    cart_motions,
    check_cart_friction,
    simulate_prescribed_cart,
)
from umsnn_mj.crosscheck.states import (
    MIN_STATES,
    PASSIVE_TERMS,
    REASON_TERMS,
    TOL_TERMS,
    check_random_states,
    validate_n_states,
)
from umsnn_mj.crosscheck.trajectories import (
    DEFAULT_DTS,
    MIN_ORDER_HELD,
    MIN_ORDER_SMOOTH,
    ORDER_FLOOR,
    ORDER_WHAT,
    REASON_ORDER,
    REASON_TRAJ_FRICTION,
    REASON_TRAJ_FRICTION_STIFF,
    REASON_TRAJ_HELD,
    REASON_TRAJ_SMOOTH,
    TOL_TRAJ_FRICTION,
    TOL_TRAJ_FRICTION_STIFF_PER_TC,
    TOL_TRAJ_HELD_PER_DT,
    TOL_TRAJ_SMOOTH,
    TRAJ_CASES,
    TRAJ_TORQUE,
    check_trajectories,
    integrate_stick_slip,
)
from umsnn_mj.errors import ToleranceError
from umsnn_mj.plants import get_plant

__all__ = [
    # the command and its table
    "crosscheck_cli",
    "run_checks",
    "format_table",
    "write_json",
    # random states
    "check_random_states",
    "MIN_STATES",
    "TOL_TERMS",
    "REASON_TERMS",
    "PASSIVE_TERMS",
    # trajectories
    "check_trajectories",
    "integrate_stick_slip",
    "DEFAULT_DTS",
    "ORDER_FLOOR",
    "ORDER_WHAT",
    "TRAJ_CASES",
    "TRAJ_TORQUE",
    "TOL_TRAJ_SMOOTH",
    "REASON_TRAJ_SMOOTH",
    "MIN_ORDER_SMOOTH",
    "REASON_ORDER",
    "TOL_TRAJ_HELD_PER_DT",
    "REASON_TRAJ_HELD",
    "MIN_ORDER_HELD",
    "TOL_TRAJ_FRICTION",
    "REASON_TRAJ_FRICTION",
    "TOL_TRAJ_FRICTION_STIFF_PER_TC",
    "REASON_TRAJ_FRICTION_STIFF",
    # the cart's friction
    "check_cart_friction",
    "PendulumMotion",
    "ReferenceMotion",
    "cart_motions",
    "analytic_stick_slip_cart",
    "simulate_prescribed_cart",
    "CART_SETTINGS",
    "CART_CHECKED",
    "SS_STEP",
    "KP",
    "KD",
    "TOL_DRIFT",
    "REASON_DRIFT",
    "TOL_TRAVEL_REL",
    "REASON_TRAVEL",
    "REASON_EXCURSION",
    "TOL_CYCLE_REL",
    "REASON_CYCLE",
]


def run_checks(*, plants, n_states: int = 200, seed: int = 0, fast: bool = False) -> list[dict]:
    """All checks for ``plants``; ``fast`` shortens the trajectory and friction runs (tests)."""
    n_states = validate_n_states(n_states)
    results = []
    for name in plants:
        get_plant(name)  # ConfigError naming the allowed plants
        results.append(check_random_states(name, n_states=n_states, seed=seed))
        if fast:
            results.append(check_trajectories(name, duration=1.6, dts=(2e-2, 1e-2, 5e-3, 2.5e-3), report_times=(1.0,)))
        else:
            results.append(check_trajectories(name))
        if name == "vibro-cart":
            # >= 3 s: the creep figure compares the first and the last full cycle after the ramp
            results.append(check_cart_friction(duration=3.0 if fast else 5.0))
    return results


def _fmt(x: float) -> str:
    if x == float("inf"):
        return "-"
    if not np.isfinite(x):
        return "nan"
    return f"{x:.2e}"


def format_table(results: list[dict]) -> str:
    """The human-readable table: one line per row, the reasons listed once below."""
    lines = []
    reasons: dict[str, int] = {}
    header = f"{'check':<14} {'case':<44} {'value':>9} {'':2} {'tol':>9} {'':4} {'':>2}  what"
    for res in results:
        lines.append(f"== {res['plant']}: {res['check']} ==")
        lines.append(header)
        for r in res["rows"]:
            key = reasons.setdefault(r["reason"], len(reasons) + 1)
            status = "info" if r["tol"] == float("inf") else ("pass" if r["passed"] else "FAIL")
            lines.append(
                f"{r['check']:<14} {r['case']:<44} {_fmt(r['error']):>9} {r['bound']:2} "
                f"{_fmt(r['tol']):>9} {status:4} [{key}] {r['what']}"
            )
        lines.append("")
    lines.append("Tolerance reasons:")
    for text, key in reasons.items():
        lines.append(f"  [{key}] {text}")
    return "\n".join(lines)


def _jsonable(obj):
    """Plain JSON types, NaN/inf as null (they are not valid JSON)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_json(path, payload) -> None:
    """Write atomically: a temp file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "x") as fh:  # ordinary permissions (umask), unlike mkstemp's 0600
            json.dump(_jsonable(payload), fh, indent=1, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def crosscheck_cli(*, plants, json_path=None, n_states: int = 200, seed: int = 0, fast: bool = False) -> int:
    """``umsnn-mj crosscheck``: print the table, write JSON if asked, 0 or ToleranceError."""
    n_states = validate_n_states(n_states)
    plants = list(plants)
    results = run_checks(plants=plants, n_states=n_states, seed=seed, fast=fast)
    print(format_table(results))
    failed = [
        f"{res['plant']} {r['check']} ({r['case']}): {_fmt(r['error'])} vs {_fmt(r['tol'])}"
        for res in results
        for r in res["rows"]
        if not r["passed"]
    ]
    if json_path is not None:
        write_json(
            json_path, {"plants": plants, "n_states": n_states, "seed": seed, "passed": not failed, "results": results}
        )
    if failed:
        more = f" (+{len(failed) - 1} more)" if len(failed) > 1 else ""
        raise ToleranceError(f"tolerance exceeded: {failed[0]}{more}")
    print(f"all {sum(len(r['rows']) for r in results)} checks passed")
    return 0
