"""What two or more of the cross-check's files use: the table row and the cart's bob inertia.

A row is ``{"check", "case", "what", "error", "tol", "unit", "bound", "passed",
"reason"}`` plus any extra figures; :func:`row` builds one and decides ``passed``.
"""

from __future__ import annotations

import numpy as np


def row(check, case, what, error, tol, *, unit="", reason="", lower_bound=False, **extra):
    """One table row; ``lower_bound`` means the figure must be >= tol (an observed order)."""
    error = float(error)
    passed = bool(np.isfinite(error) and (error >= tol if lower_bound else error <= tol))
    r = dict(
        check=check,
        case=case,
        what=what,
        error=error,
        tol=float(tol),
        unit=unit,
        bound=">=" if lower_bound else "<=",
        passed=passed,
        reason=reason,
    )
    r.update(extra)
    return r


def unmodelled_inertia(plant: str, model) -> np.ndarray:
    """diag over [q_c, q_n] of what MuJoCo's D has beyond the analytic D(q).

    The cart's bob is a point mass in eq (52), but MuJoCo needs a positive body
    inertia (1e-12 kg m^2 in the MJCF, read here from the compiled model). It is
    1e-12 in D, but 8e-11 relative to m l^2, i.e. ~2e-8 rad/s^2 at |theta_dd| ~ 250 rad/s^2,
    so the forward-acceleration reference carries it (the raw figure is reported too).
    """
    import mujoco

    if plant != "vibro-cart":
        return np.zeros((2, 2))
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pendulum")
    return np.diag([float(model.body_inertia[bid][1]), 0.0])  # hinge axis is -y
