"""Metrics of a run: accumulated online over the full-rate stream (:class:`OnlineMetrics`),
and the same definitions offline on whole arrays (:func:`compute_metrics`, the readable
reference that the online figures are tested against).

A run's metrics come from every control step, whatever rate its log is written at;
they go to ``metrics.json`` and to the log's status record.
"""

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


def _cm(x):
    """Metres to centimetres, None kept."""
    return None if x is None else 100 * x


def _cyclic(plant) -> bool:
    """The plant's task repeats a motion cycle (the cart: travel per cycle, displacement)."""
    from umsnn_mj.plants import get_plant

    return get_plant(plant).cyclic


def joint_names(plant: str) -> tuple[str, str]:
    from umsnn_mj.plants import get_plant

    return get_plant(plant).labels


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


def _cycle_metrics(c: np.ndarray) -> dict:
    mean = float(c.mean()) if len(c) else None
    return {
        "cart_cycles": int(len(c)),
        "cart_travel_cycle_mean": mean,
        "cart_travel_cycle_min": float(c.min()) if len(c) else None,
        "cart_travel_cycle_max": float(c.max()) if len(c) else None,
        "cart_travel_cycle_spread": float(np.abs(c / mean - 1).max()) if len(c) and mean else None,
    }


def compute_metrics(
    topics: dict,
    *,
    plant: str,
    settle_time: float,
    band: float,
    diverged: bool = False,
    t_diverged: float | None = None,
    tau_alarm: float | None = None,
    cycle: float | None = None,
) -> dict:
    """RMS/IAE/max error per joint after ``settle_time``, settling time into ``band``,
    torque min/max and total variation, the first time |tau| exceeds ``tau_alarm``, the NN's
    relative error, cart displacement and mean speed, divergence; for the cart with a
    ``cycle`` (s), the travel per complete cycle: mean, min, max and spread
    (max |travel / mean - 1|)."""
    t = topics["/state"]["t"]
    e = topics["/errors"]["q_tilde"]
    tau = topics["/control"]["tau"]
    q = topics["/state"]["q"]
    names = joint_names(plant)
    out: dict = {
        "n_steps": int(len(t)),
        "t_end": float(t[-1]) if len(t) else 0.0,
        "diverged": bool(diverged),
        "t_diverged": t_diverged,
    }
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
        # a diverged run did not settle, whatever its last samples did before it left
        out[f"settling_time_{nm}"] = _settling_time(t, ej, band) if len(t) and not diverged else None
    finite = tau[np.isfinite(tau)]
    out["tau_min"] = float(finite.min()) if len(finite) else None
    out["tau_max"] = float(finite.max()) if len(finite) else None
    out["tau_total_variation"] = float(np.sum(np.abs(np.diff(finite)))) if len(finite) > 1 else 0.0
    if tau_alarm is not None:
        over = np.nonzero(np.abs(tau) > tau_alarm)[0]
        out["t_tau_alarm"] = float(t[over[0]]) if len(over) else None
    nn = topics.get("/nn")
    out["nn_rel_error"] = None
    if nn is not None and len(nn["chi"]):
        chi, hat = nn["chi"], nn["chi_hat"]
        ok = np.isfinite(chi) & np.isfinite(hat)
        den = float(np.sum(chi[ok] ** 2))
        if den > 0:
            out["nn_rel_error"] = float(np.sqrt(np.sum((chi[ok] - hat[ok]) ** 2) / den))
    cyclic = _cyclic(plant)
    if cyclic and len(t):
        disp = float(q[-1, 1] - q[0, 1])
        out["cart_displacement"] = disp
        span = float(t[-1] - t[0]) + dt
        out["cart_mean_speed"] = disp / span if span > 0 else 0.0
    if cyclic:
        out.update(_cycle_metrics(cycle_travel(t, q[:, 1], cycle) if (cycle and len(t)) else np.zeros(0)))
    out["settle_time"] = settle_time
    out["band"] = band
    return out


class OnlineMetrics:
    """The metrics of :func:`compute_metrics`, accumulated chunk by chunk in O(1) memory.

    ``update(k0, ...)`` takes the full-rate arrays of control steps k0 .. k0+n-1 (in
    order, no gaps; row k at t = k dt); ``result()`` gives what compute_metrics gives on
    the whole arrays (equal to ~1e-15 relative: only the order of the sums differs).
    """

    def __init__(
        self,
        *,
        plant: str,
        dt: float,
        settle_time: float,
        band: float,
        tau_alarm: float | None = None,
        cycle: float | None = None,
    ):
        self.plant, self.dt, self.settle_time, self.band = plant, float(dt), settle_time, band
        self.tau_alarm, self.cycle = tau_alarm, cycle
        # the cart's x at every cycle boundary k T (one value per cycle: O(cycles), tiny)
        self.cyclic = _cyclic(plant)
        self.per = int(round(cycle / self.dt)) if (cycle and self.cyclic) else 0
        self.x_bounds: list[float] = []
        self.n = 0
        self.sq = np.zeros(2)  # sums over t >= settle_time: e^2, |e|, and max |e|
        self.ab = np.zeros(2)
        self.mx = np.zeros(2)
        self.n_after = 0
        self.last_out = [-1, -1]  # last step with |e| > band (-1: none yet)
        self.tau_min = self.tau_max = self.tau_last = None
        self.tau_tv = 0.0
        self.t_alarm = None
        self.t_first = self.t_last = 0.0
        self.q_first = self.q_last = None
        self.chi2 = self.err2 = 0.0

    def update(self, k0: int, t, q, q_tilde, tau, chi=None, chi_hat=None) -> None:
        n = len(t)
        if n == 0:
            return
        if k0 != self.n:
            raise ValueError(f"metrics: chunk starts at step {k0}, expected {self.n}")
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging run's huge values
            self._update(k0, n, t, q, q_tilde, tau, chi, chi_hat)

    def _update(self, k0, n, t, q, q_tilde, tau, chi, chi_hat) -> None:
        m = t >= self.settle_time
        if m.any():
            e = q_tilde[m]
            self.sq += np.sum(e * e, axis=0)
            self.ab += np.sum(np.abs(e), axis=0)
            self.mx = np.maximum(self.mx, np.max(np.abs(e), axis=0))
            self.n_after += int(m.sum())
        for j in range(2):
            outside = np.nonzero(np.abs(q_tilde[:, j]) > self.band)[0]
            if len(outside):
                self.last_out[j] = k0 + int(outside[-1])
        finite = tau[np.isfinite(tau)]
        if len(finite):
            lo, hi = float(finite.min()), float(finite.max())
            self.tau_min = lo if self.tau_min is None else min(self.tau_min, lo)
            self.tau_max = hi if self.tau_max is None else max(self.tau_max, hi)
            if self.tau_last is not None:
                self.tau_tv += abs(float(finite[0]) - self.tau_last)
            self.tau_tv += float(np.sum(np.abs(np.diff(finite))))
            self.tau_last = float(finite[-1])
        if self.tau_alarm is not None and self.t_alarm is None:
            over = np.nonzero(np.abs(tau) > self.tau_alarm)[0]
            if len(over):
                self.t_alarm = float(t[over[0]])
        if self.q_first is None:
            self.q_first, self.t_first = np.array(q[0], dtype=float), float(t[0])
        self.q_last, self.t_last = np.array(q[-1], dtype=float), float(t[-1])
        if chi is not None:
            ok = np.isfinite(chi) & np.isfinite(chi_hat)
            self.chi2 += float(np.sum(chi[ok] ** 2))
            self.err2 += float(np.sum((chi[ok] - chi_hat[ok]) ** 2))
        if self.per > 0:
            self.x_bounds.extend(q[(-k0) % self.per :: self.per, 1].tolist())
        self.n += n

    def result(self, *, diverged: bool = False, t_diverged: float | None = None) -> dict:
        n = self.n
        dt = self.dt if n > 1 else 0.0  # compute_metrics' t[1] - t[0]
        out: dict = {"n_steps": n, "t_end": self.t_last, "diverged": bool(diverged), "t_diverged": t_diverged}
        for j, nm in enumerate(joint_names(self.plant)):
            if self.n_after:
                out[f"rms_{nm}"] = float(np.sqrt(self.sq[j] / self.n_after))
                out[f"iae_{nm}"] = float(self.ab[j] * dt)
                out[f"max_{nm}"] = float(self.mx[j])
            else:
                out[f"rms_{nm}"] = out[f"iae_{nm}"] = out[f"max_{nm}"] = None
            last = self.last_out[j]
            if not n or diverged:  # a diverged run did not settle
                settle = None
            elif last < 0:
                settle = self.t_first
            else:
                settle = float((last + 1) * self.dt) if last + 1 < n else None  # t[last + 1]
            out[f"settling_time_{nm}"] = settle
        out["tau_min"], out["tau_max"] = self.tau_min, self.tau_max
        out["tau_total_variation"] = self.tau_tv
        if self.tau_alarm is not None:
            out["t_tau_alarm"] = self.t_alarm
        out["nn_rel_error"] = float(np.sqrt(self.err2 / self.chi2)) if self.chi2 > 0 else None
        if self.cyclic and n:
            disp = float(self.q_last[1] - self.q_first[1])
            out["cart_displacement"] = disp
            span = self.t_last - self.t_first + dt
            out["cart_mean_speed"] = disp / span if span > 0 else 0.0
        if self.cyclic:
            out.update(_cycle_metrics(self._cycle_travel()))
        out["settle_time"] = self.settle_time
        out["band"] = self.band
        return out

    def _cycle_travel(self) -> np.ndarray:
        """As :func:`cycle_travel` on the whole record: boundary k T is x[min(k per, n - 1)]."""
        n, per = self.n, self.per
        if per <= 0 or n < 2:
            return np.zeros(0)
        k = (n + 1) // per
        x = [self.x_bounds[j] if j * per < n else float(self.q_last[1]) for j in range(k + 1)]
        return np.diff(np.array(x))


def claims_table(metrics: dict, plant: str) -> list[tuple[str, str, str]]:
    """Rows (claim, paper, ours) for the CLI's closing table."""
    rows = []

    def fmt(x, unit="", spec=".3g"):
        return "n/a" if x is None else f"{x:{spec}}{unit}"

    if metrics.get("diverged"):
        rows.append(("divergence", "none", f"diverged at t = {fmt(metrics.get('t_diverged'), ' s')}"))
    if not _cyclic(plant):
        rows.append(
            (
                "settling of q1 into band",
                "about 4 s",
                f"{fmt(metrics.get('settling_time_q1'), ' s')} (band {metrics['band']:g} rad)",
            )
        )
        rows.append(
            (
                "settling of q2 into band",
                "about 4 s",
                f"{fmt(metrics.get('settling_time_q2'), ' s')} (band {metrics['band']:g} rad)",
            )
        )
        rows.append(
            (
                f"max |error| after {metrics['settle_time']:g} s",
                "small",
                f"q1 {fmt(metrics.get('max_q1'), ' rad')}, q2 {fmt(metrics.get('max_q2'), ' rad')}",
            )
        )
        rows.append(
            (
                "torque range",
                "about [-20, 50] N m",
                f"[{fmt(metrics.get('tau_min'))}, {fmt(metrics.get('tau_max'))}] N m",
            )
        )
    else:
        rows.append(
            (
                "cart displacement",
                "about 7 cm in 6.6 s",
                f"{fmt(_cm(metrics.get('cart_displacement')), ' cm')} in {metrics['t_end']:.3g} s",
            )
        )
        if metrics.get("cart_cycles"):
            rows.append(
                (
                    "cart travel per motion cycle",
                    "about 7 cm (one cycle: 6.6 s)",
                    f"{fmt(100 * metrics['cart_travel_cycle_mean'], ' cm')} mean over "
                    f"{metrics['cart_cycles']} cycle(s), spread "
                    f"{fmt(100 * metrics['cart_travel_cycle_spread'], ' %')}",
                )
            )
        rows.append(
            (f"max |theta error| after {metrics['settle_time']:g} s", "tracks", fmt(metrics.get("max_theta"), " rad"))
        )
        rows.append(("torque range", "bounded", f"[{fmt(metrics.get('tau_min'))}, {fmt(metrics.get('tau_max'))}] N m"))
    rows.append(("torque total variation", "-", fmt(metrics.get("tau_total_variation"), " N m")))
    return rows
