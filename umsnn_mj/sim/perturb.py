"""Perturbation channels between the plant and the law, for robustness studies (``perturb.*``).

They sit in the runner, so they act alike on every law (the paper's, the baselines) and
in the compiled and the readable loop (tests/test_perturb.py). Per control step k
(t = k dt), with the plant's true q, qdot and the law's command u:

measurements (what the law sees)::

    y_k = [q_k + n_q,k,  qdot_k + n_qd,k]      n_q ~ N(0, q_noise^2), n_qd ~ N(0, qd_noise^2) per joint
    the law gets y_(k - meas_delay)            (y_0 while k < meas_delay)

actuation (what the actuator applies)::

    c_k   = u_(k - tau_delay)                  (0 while k < tau_delay: nothing has arrived)
    l_k   = l_(k-1) + a (c_k - l_(k-1))        a = 1 - exp(-dt / tau_lag), l_(-1) = 0  (tau_lag > 0)
    s_k   = clip(l_k, -tau_limit, +tau_limit)  (tau_limit > 0)
    tau_k = s_k + n_tau,k                      n_tau ~ N(0, tau_noise^2)
    then the MJCF's ctrlrange (MuJoCo clamps ctrl when ctrllimited)

pushes (external torque pulses, through qfrc_applied beside -tau_d)::

    p_j(t) = sum_i A_i exp(-(t - m_i)^2 / (2 w^2))  for |t - m_i| <= 4 w,  w = push_width
    A_i = +-push[j] (random sign),  m_0 = T (0.5 + U),  m_(i+1) = m_i + T (0.5 + U),  T = push_interval

A channel at level 0 is skipped, so it changes nothing, bit for bit. The noise and the
pushes draw from one stream per channel, seeded by (seed, channel): a run is fixed by
its config, and chunking, or switching another channel on, does not change a channel's
draws. The record keeps the true state in ``/state``, the law's view in ``/errors``
(q_tilde = y - q_d), the applied torque in ``/control`` ``tau_applied`` and the pulses
in ``/disturbance`` ``push``.
"""

from __future__ import annotations

import math

import numpy as np

# columns of a chunk's perturbation rows (what both loops read)
P_NQ, P_NQD, P_NTAU, P_PUSH = 0, 2, 4, 5
P_WIDTH = 7
_STREAMS = {"q": 1, "qd": 2, "tau": 3, "push0": 4, "push1": 5}
_SPAN = 4.0  # pulse widths: a pulse is cut off beyond m +- 4 w (exp(-8) = 3e-4 of its peak)


def ctrl_clamp(model, act: int) -> tuple[float, float]:
    """The actuator's ctrlrange as MuJoCo applies it ((-inf, inf) when not ctrllimited)."""
    import mujoco

    lo, hi = model.actuator_ctrlrange[act]
    clamped = not (model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL))
    limited = clamped and bool(model.actuator_ctrllimited[act]) and lo < hi
    return (float(lo), float(hi)) if limited else (-math.inf, math.inf)


class Perturbations:
    """The channels of one run: per chunk, :meth:`rows` gives its noise and pushes; both loops
    get :meth:`gains` and the state arrays (``mbuf``, ``tbuf``, ``lag``) and call the compiled
    :func:`umsnn_mj.control.fast.measure` and :func:`~umsnn_mj.control.fast.actuate` per step
    (the equations of the module docstring, written once)."""

    def __init__(self, cfg, dt: float, *, clamp=(-math.inf, math.inf)):
        p = cfg.perturb
        self.p, self.dt = p, float(dt)
        self.clamp = (float(clamp[0]), float(clamp[1]))
        seed = int(cfg.seed)
        self._rng = {
            name: np.random.default_rng(np.random.SeedSequence([seed, 0x7075, i])) for name, i in _STREAMS.items()
        }
        self.noise_q = p.q_noise != (0.0, 0.0)
        self.noise_qd = p.qd_noise != (0.0, 0.0)
        self.noise_tau = p.tau_noise > 0.0
        self.pushes = p.push != (0.0, 0.0)
        self.a_lag = 1.0 - math.exp(-self.dt / p.tau_lag) if p.tau_lag > 0.0 else 1.0
        self.mbuf = np.zeros((p.meas_delay + 1, 4))  # ring of measurements y
        self.tbuf = np.zeros(p.tau_delay + 1)  # ring of commands u
        self.lag = np.zeros(1)  # l_(k-1)
        self._pulses: list[list[tuple[float, float]]] = [[], []]  # (centre, amplitude) in reach
        self._last = [0.0, 0.0]  # the last centre drawn, per joint (0: none yet)

    # --- what both loops share -------------------------------------------------------------
    def gains(self) -> np.ndarray:
        """[meas_delay, tau_delay, a_lag, tau_limit, ctrl lo, ctrl hi, noise_q, noise_qd,
        noise_tau, pushes] for the compiled loop."""
        p = self.p
        return np.array(
            [
                p.meas_delay,
                p.tau_delay,
                self.a_lag,
                p.tau_limit,
                self.clamp[0],
                self.clamp[1],
                self.noise_q,
                self.noise_qd,
                self.noise_tau,
                self.pushes,
            ],
            dtype=float,
        )

    def rows(self, k0: int, n: int, out: np.ndarray) -> np.ndarray:
        """The chunk's noise and pushes, rows k0 .. k0+n-1, into ``out[:n]`` (zeros where off)."""
        r = out[:n]
        r[:] = 0.0
        p = self.p
        if self.noise_q:
            r[:, P_NQ : P_NQ + 2] = self._rng["q"].standard_normal((n, 2)) * np.asarray(p.q_noise)
        if self.noise_qd:
            r[:, P_NQD : P_NQD + 2] = self._rng["qd"].standard_normal((n, 2)) * np.asarray(p.qd_noise)
        if self.noise_tau:
            r[:, P_NTAU] = self._rng["tau"].standard_normal(n) * p.tau_noise
        if self.pushes:
            t = np.arange(k0, k0 + n) * self.dt
            for j in range(2):
                if p.push[j] > 0.0:
                    r[:, P_PUSH + j] = self._push(j, t)
        return r

    def _push(self, j: int, t: np.ndarray) -> np.ndarray:
        """Pulses on joint j at the times t; centres are drawn in time order, as needed."""
        p, rng = self.p, self._rng[f"push{j}"]
        w, span = p.push_width, _SPAN * p.push_width
        t0, t1 = float(t[0]), float(t[-1])
        while self._last[j] <= t1 + span:
            m = self._last[j] + p.push_interval * (0.5 + rng.random())
            self._pulses[j].append((m, p.push[j] if rng.random() < 0.5 else -p.push[j]))
            self._last[j] = m
        out = np.zeros(len(t))
        for m, a in self._pulses[j]:
            if m - span <= t1 and m + span >= t0:
                near = np.abs(t - m) <= span
                out[near] += a * np.exp(-((t[near] - m) ** 2) / (2.0 * w * w))
        self._pulses[j] = [(m, a) for m, a in self._pulses[j] if m + span >= t1]  # may still act
        return out

    # --- one step, from Python -----------------------------------------------------------
    def actuate(self, k: int, u: float, row) -> float:
        """The torque applied at step k for the law's command u: the compiled loop's own
        :func:`umsnn_mj.control.fast.actuate` (delay, lag, limit, noise, ctrlrange)."""
        from umsnn_mj.control import fast

        return float(fast.actuate(k, float(u), np.asarray(row, dtype=float), self.gains(), self.tbuf, self.lag))
