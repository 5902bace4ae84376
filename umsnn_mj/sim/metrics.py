"""Metrics of a run, computed from the recorded arrays (a Rollout or a RunLog's topics)."""

from __future__ import annotations

import numpy as np

# What the paper claims (Sec. 4), beside which the CLI prints our figures.
PAPER_CLAIMS = {
    "manipulator": {
        "settling": "error converges to a small set after about 4 s",
        "torque": "torque within about [-20, 50] N m",
    },
    "vibro-cart": {
        "displacement": "cart travels about 7 cm in 6.6 s",
        "tracking": "pendulum tracks its reference",
    },
}


def _settling_time(t, err, band):
    """First time after which |err| stays within band (None if it never settles)."""
    outside = np.nonzero(np.abs(err) > band)[0]
    if len(outside) == 0:
        return float(t[0]) if len(t) else None
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < len(t) else None


def cart_cycle(reference: dict | object) -> float | None:
    """The cart reference's motion cycle in s (shape "cycle"), else None; from a config or a dict."""
    get = reference.get if isinstance(reference, dict) else lambda k, d=None: getattr(reference, k, d)
    return float(get("period")) if get("shape", "cycle") == "cycle" and get("period") else None


def cycle_travel(t, x, cycle: float) -> np.ndarray:
    """The cart's travel over each complete cycle [k T, (k + 1) T] of the record.

    The record ends one step before the last boundary (it holds the state before each
    step); that boundary uses the last record, which falls in the hold, where the cart rests.
    """
    if len(t) < 2:
        return np.zeros(0)
    dt = float(t[1] - t[0])
    per = int(round(cycle / dt))
    k = int((len(t) + 1) // per) if per > 0 else 0
    idx = np.minimum(np.arange(k + 1) * per, len(t) - 1)
    return np.diff(x[idx])


def compute_metrics(topics: dict, *, plant: str, settle_time: float, band: float,
                    diverged: bool = False, t_diverged: float | None = None,
                    cycle: float | None = None) -> dict:
    """RMS/IAE/max error per joint after ``settle_time``, settling time into ``band``,
    torque min/max and total variation, cart displacement and mean speed, divergence;
    for the cart with a ``cycle`` (s), the travel per complete cycle: mean, min, max and
    spread (max |travel / mean - 1|)."""
    t = topics["/state"]["t"]
    e = topics["/errors"]["q_tilde"]
    tau = topics["/control"]["tau"]
    q = topics["/state"]["q"]
    names = ("q1", "q2") if plant == "manipulator" else ("theta", "x")
    out: dict = {"n_steps": int(len(t)), "t_end": float(t[-1]) if len(t) else 0.0,
                 "diverged": bool(diverged), "t_diverged": t_diverged}
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    m = t >= settle_time
    for j, nm in enumerate(names):
        ej = e[:, j] if len(t) else np.zeros(0)
        if m.any():
            out[f"rms_{nm}"] = float(np.sqrt(np.mean(ej[m] ** 2)))
            out[f"iae_{nm}"] = float(np.sum(np.abs(ej[m])) * dt)
            out[f"max_{nm}"] = float(np.max(np.abs(ej[m])))
        else:
            out[f"rms_{nm}"] = out[f"iae_{nm}"] = out[f"max_{nm}"] = None
        out[f"settling_time_{nm}"] = _settling_time(t, ej, band) if len(t) else None
    finite = tau[np.isfinite(tau)]
    out["tau_min"] = float(finite.min()) if len(finite) else None
    out["tau_max"] = float(finite.max()) if len(finite) else None
    out["tau_total_variation"] = float(np.sum(np.abs(np.diff(finite)))) if len(finite) > 1 else 0.0
    if plant == "vibro-cart" and len(t):
        disp = float(q[-1, 1] - q[0, 1])
        out["cart_displacement"] = disp
        span = float(t[-1] - t[0]) + dt
        out["cart_mean_speed"] = disp / span if span > 0 else 0.0
    if plant == "vibro-cart":
        c = cycle_travel(t, q[:, 1], cycle) if (cycle and len(t)) else np.zeros(0)
        mean = float(c.mean()) if len(c) else None
        out["cart_cycles"] = int(len(c))
        out["cart_travel_cycle_mean"] = mean
        out["cart_travel_cycle_min"] = float(c.min()) if len(c) else None
        out["cart_travel_cycle_max"] = float(c.max()) if len(c) else None
        out["cart_travel_cycle_spread"] = (float(np.abs(c / mean - 1).max())
                                           if len(c) and mean else None)
    out["settle_time"] = settle_time
    out["band"] = band
    return out


def claims_table(metrics: dict, plant: str) -> list[tuple[str, str, str]]:
    """Rows (claim, paper, ours) for the CLI's closing table."""
    rows = []

    def fmt(x, unit="", spec=".3g"):
        return "n/a" if x is None else f"{x:{spec}}{unit}"

    if metrics.get("diverged"):
        rows.append(("divergence", "none", f"diverged at t = {fmt(metrics.get('t_diverged'), ' s')}"))
    if plant == "manipulator":
        rows.append(("settling of q1 into band", "about 4 s",
                     f"{fmt(metrics.get('settling_time_q1'), ' s')} (band {metrics['band']:g} rad)"))
        rows.append(("settling of q2 into band", "about 4 s",
                     f"{fmt(metrics.get('settling_time_q2'), ' s')} (band {metrics['band']:g} rad)"))
        rows.append((f"max |error| after {metrics['settle_time']:g} s", "small",
                     f"q1 {fmt(metrics.get('max_q1'), ' rad')}, q2 {fmt(metrics.get('max_q2'), ' rad')}"))
        rows.append(("torque range", "about [-20, 50] N m",
                     f"[{fmt(metrics.get('tau_min'))}, {fmt(metrics.get('tau_max'))}] N m"))
    else:
        rows.append(("cart displacement", "about 7 cm in 6.6 s",
                     f"{fmt(None if metrics.get('cart_displacement') is None else 100 * metrics['cart_displacement'], ' cm')}"
                     f" in {metrics['t_end']:.3g} s"))
        if metrics.get("cart_cycles"):
            rows.append(("cart travel per motion cycle", "about 7 cm (one cycle: 6.6 s)",
                         f"{fmt(100 * metrics['cart_travel_cycle_mean'], ' cm')} mean over "
                         f"{metrics['cart_cycles']} cycle(s), spread "
                         f"{fmt(100 * metrics['cart_travel_cycle_spread'], ' %')}"))
        rows.append((f"max |theta error| after {metrics['settle_time']:g} s", "tracks",
                     fmt(metrics.get("max_theta"), " rad")))
        rows.append(("torque range", "bounded",
                     f"[{fmt(metrics.get('tau_min'))}, {fmt(metrics.get('tau_max'))}] N m"))
    rows.append(("torque total variation", "-", fmt(metrics.get("tau_total_variation"), " N m")))
    return rows
