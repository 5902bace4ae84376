"""Long horizons: how far q2 departs from q2d, how fast, and when the torque leaves 60 N m.

The passive link of the arm obeys the passive row of eq (50) whatever the law does. Along
q1 = q1d that row is the zero dynamics, and q2d (eq 51) is one of its solutions, started at
q2d(0). A perturbation eps of the initial condition, q2(0) = q2d(0) + eps, is set here with
``reference.q2d0_offset = eps`` (the plant keeps q0, the reference starts eps below it), so
one key moves it and a sweep spec can grid over it. Three measurements:

* :func:`zero_dynamics_separation`: eq 51 alone (no MuJoCo, no law), RK4 on the control grid
  exactly as :func:`umsnn_mj.sim.reference.manipulator_reference` integrates it, from q2d(0)
  and from q2d(0) + eps: |q2d(eps) - q2d(0)| against t, the tangent growth along the reference;
* :func:`lyapunov_benettin`: the same equation, the separation renormalised to d0 every
  ``renorm`` seconds (Benettin's method): the largest Lyapunov exponent along the reference as
  the mean log growth per second, with the standard error over blocks. It is the exponent of one
  solution: it depends on q2d(0), q2d_dot(0) and the drive's start (reference.ramp) as well as
  on eq 51's terms, and on how its Coulomb term is written (reference.q2d_friction: sgn as
  printed, tanh of a width, none);
* :func:`ablation`: that exponent for every variant of eq 51 (:data:`ABLATION_VARIANTS`) from
  many starts, as a spread (median, quartiles, range, share above the estimator's floor), with
  the estimate at half the horizon as a convergence check; the estimator itself is pinned on
  rest points of known exponent (tests/test_lyapunov.py);
* ``friction`` / ``lawfit`` / ``matched``: the friction MuJoCo's elbow applies
  (:func:`umsnn_mj.crosscheck.friction.passive_joint_friction`, a soft constraint: its force
  reading along the reference is fitted best by c2 tanh(v / 2e-5 rad/s)); which law makes eq 51
  follow MuJoCo's passive joint along q1d (:func:`friction_law_vs_plant`: sgn, closest of those
  tried); and the hour of the default arm with q2d's friction sgn and tanh of the fitted width;
* :func:`run_case` / :func:`run_cases`: the closed loop in MuJoCo (the runner's fast path),
  reduced to one row per second (max |q2 - q2d|, max |tau|, ...) and a few scalars, among them
  the first t with |tau| > 60 N m.

* :func:`mechanism`: the eta 2-cycle and the sampled loop's gain limit behind the blow-up;
* :func:`steering_evidence`: whether the law steers q2 at all (see there).

``python -m umsnn_mj.studies.lyapunov WHAT --out DIR``, WHAT one of zero, ablation, friction, lawfit,
matched, departure, torque, candidates, robust, cart, steer, mechanism, figure,
writes ``.npz``/``.json`` files to DIR and the figures from them (the commands and what they
measured: docs/long_horizon.md). ``candidates`` and ``robust`` start every candidate from the
printed law (:data:`PRINTED`: the default preset's two long-horizon switches off), as
``examples/long_horizon.toml`` does, and so does ``torque`` (the printed law of the default and
theorem1 presets: when its torque first leaves 60 N m).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numba
import numpy as np

from umsnn_mj.sim.config import RunConfig, apply_overrides
from umsnn_mj.sim.reference import _q1d, eq51_constants

TAU_LIMIT = 60.0  # N m, the long-horizon torque bound (the paper's Fig. 5 shows [-20, 50])


# --- eq 51 alone, compiled, many initial conditions at once --------------------------------


@numba.njit(cache=True)
def _accel(q1, dq1, ddq1, x, v, t, pp):
    """passive_reference_accel with pp = (a2, a3, m2 lc2 g, fv2, c2, a2_dist, w_dist, fric, dist, eps);
    fric = 0 none, 1 c2 sgn(v), 2 c2 tanh(v / eps) (ManipulatorReferenceConfig.friction_code)."""
    rest = (pp[0] * math.cos(x) + pp[1]) * ddq1 + pp[0] * math.sin(x) * dq1 * dq1 + pp[2] * math.cos(q1 + x)
    if pp[7] == 1.0:
        rest += pp[3] * v + pp[4] * (v > 0) - pp[4] * (v < 0)
    elif pp[7] == 2.0:
        rest += pp[3] * v + pp[4] * math.tanh(v / pp[9])
    if pp[8] > 0.5:
        rest += pp[5] * math.sin(pp[6] * t)
    return -rest / pp[1]


@numba.njit(cache=True)
def _rk4(k0, k1, dt, X, V, drive, mid, pp):
    """RK4 steps k0 .. k1-1 of every (X[j], V[j]) in place; drive[k] = q1d, q1d', q1d'' at k dt,
    mid[k] at the step's midpoint (the stages of manipulator_reference)."""
    for k in range(k0, k1):
        t, t1 = k * dt, (k + 1) * dt
        h = t1 - t
        tm = t + 0.5 * h
        for j in range(X.shape[0]):
            x, v = X[j], V[j]
            k1x, k1v = v, _accel(drive[k, 0], drive[k, 1], drive[k, 2], x, v, t, pp)
            k2x = v + 0.5 * h * k1v
            k2v = _accel(mid[k, 0], mid[k, 1], mid[k, 2], x + 0.5 * h * k1x, v + 0.5 * h * k1v, tm, pp)
            k3x = v + 0.5 * h * k2v
            k3v = _accel(mid[k, 0], mid[k, 1], mid[k, 2], x + 0.5 * h * k2x, v + 0.5 * h * k2v, tm, pp)
            k4x = v + h * k3v
            k4v = _accel(drive[k + 1, 0], drive[k + 1, 1], drive[k + 1, 2], x + h * k3x, v + h * k3v, t + h, pp)
            X[j] = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            V[j] = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)


class ZeroDynamics:
    """RK4 of eq 51 along q1d on the grid t = k dt, for many (q2, q2dot) at once, compiled; the
    stages are those of manipulator_reference, so one trajectory equals its q2d (tested)."""

    def __init__(self, cfg: RunConfig, dt: float, duration: float):
        p, c = cfg.params, cfg.reference
        self.dt, self.n = float(dt), int(round(duration / dt))
        t = np.arange(self.n + 1) * self.dt
        self.drive = np.ascontiguousarray(np.column_stack(_q1d(t, cfg.q0[0], c)))
        h = np.diff(t)
        self.mid = np.ascontiguousarray(np.column_stack(_q1d(t[:-1] + 0.5 * h, cfg.q0[0], c)))
        k = eq51_constants(p, c)  # the reference's own constants; here the switch before the width
        self.pp = np.array([*k[:8], float(k[9]), k[8]])

    def advance(self, k0: int, k1: int, X, V) -> None:
        _rk4(k0, k1, self.dt, X, V, self.drive, self.mid, self.pp)


def zero_dynamics_separation(cfg: RunConfig, eps, *, duration: float, dt: float, every: float = 1.0):
    """|q2d(eps) - q2d(0)| of eq 51 from q2d(0) + eps (q2d_dot(0) = 0), sampled every ``every`` s.
    Returns (t (m,), sep (m, len(eps)), q2d of the unperturbed solution (m,))."""
    eps = np.asarray(eps, dtype=float)
    zd = ZeroDynamics(cfg, dt, duration)
    x0 = float(cfg.q0[1]) - cfg.reference.q2d0_offset
    X = x0 + np.concatenate(([0.0], eps))
    V = np.zeros_like(X)
    m = int(round(every / dt))
    ts, seps, base = [0.0], [np.abs(X[1:] - X[0])], [X[0]]
    for k in range(0, zd.n - m + 1, m):
        zd.advance(k, k + m, X, V)
        ts.append((k + m) * dt)
        seps.append(np.abs(X[1:] - X[0]))
        base.append(X[0])
    return np.array(ts), np.array(seps), np.array(base)


def benettin_starts(
    cfg: RunConfig,
    starts,
    *,
    duration: float,
    dt: float,
    d0: float = 1e-8,
    renorm: float = 1.0,
    n_dirs: int = 8,
    seed: int = 0,
    t_skip: float = 10.0,
    block: float = 100.0,
    checkpoints=(),
) -> list[dict]:
    """:func:`lyapunov_benettin` from several starts (q2d(0), q2d_dot(0)) of eq 51 along the
    same drive (cfg's q1d), integrated together: every start gets ``n_dirs`` companions in the
    same random directions (from ``seed``). ``checkpoints``: times (s) at which the running
    estimate sum log(d/d0) / (t - t_skip) is also reported (the convergence check)."""
    rng = np.random.default_rng(seed)
    zd = ZeroDynamics(cfg, dt, duration)
    ang = rng.uniform(0, 2 * np.pi, n_dirs)
    ux, uv = np.cos(ang), np.sin(ang)
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    ns, w = len(starts), n_dirs + 1
    X = np.empty(ns * w)
    V = np.empty(ns * w)
    for i, (x, v) in enumerate(starts):
        X[i * w], V[i * w] = x, v
        X[i * w + 1 : (i + 1) * w], V[i * w + 1 : (i + 1) * w] = x + d0 * ux, v + d0 * uv
    base = np.arange(ns) * w
    comp = (base[:, None] + 1 + np.arange(n_dirs)[None, :]).ravel()
    owner = np.repeat(base, n_dirs)
    m = int(round(renorm / dt))
    logs, times = [], []
    for k in range(0, zd.n - m + 1, m):
        zd.advance(k, k + m, X, V)
        dx, dv = X[comp] - X[owner], V[comp] - V[owner]
        d = np.hypot(dx, dv)
        logs.append(np.log(d / d0).reshape(ns, n_dirs))
        times.append((k + m) * dt)
        X[comp] = X[owner] + d0 * dx / d
        V[comp] = V[owner] + d0 * dv / d
    logs, times = np.array(logs), np.array(times)  # (n_renorm, ns, n_dirs)
    keep = times > t_skip
    L, T = logs[keep], keep.sum() * renorm
    per_block = int(round(block / renorm))
    nb = len(L) // per_block
    tk = times[keep]
    out = []
    for i in range(ns):
        Li = L[:, i, :]
        lam = Li.sum(axis=0) / T
        blocks = Li[: nb * per_block].mean(axis=1).reshape(nb, per_block).sum(axis=1) / block
        run = {
            float(c): float(Li[tk <= c].mean(axis=1).sum() / ((tk <= c).sum() * renorm))
            for c in checkpoints
            if (tk <= c).any()
        }
        out.append(
            {
                "lambda_per_direction": lam.tolist(),
                "lambda": float(lam.mean()),
                "stderr_blocks": float(blocks.std(ddof=1) / np.sqrt(nb)) if nb > 1 else None,
                "n_blocks": int(nb),
                "block_s": block,
                "duration": duration,
                "dt": dt,
                "d0": d0,
                "renorm": renorm,
                "t_skip": t_skip,
                "lambda_at": run,
                "start": [float(starts[i, 0]), float(starts[i, 1])],
                "log_growth_per_s": (Li.mean(axis=1) / renorm).tolist(),
                "times": tk.tolist(),
            }
        )
    return out


def lyapunov_benettin(
    cfg: RunConfig,
    *,
    duration: float,
    dt: float,
    d0: float = 1e-8,
    renorm: float = 1.0,
    n_dirs: int = 8,
    seed: int = 0,
    t_skip: float = 10.0,
    block: float = 100.0,
    q2d_dot0: float = 0.0,
) -> dict:
    """Largest Lyapunov exponent of eq 51 along the reference by Benettin's method: ``n_dirs``
    companions at distance d0 (random directions in (q2, q2_dot), from ``seed``), each
    renormalised to d0 every ``renorm`` s; lambda = sum log(d/d0) / time after ``t_skip``.
    From q2d(0) = q2(0) - reference.q2d0_offset and ``q2d_dot0``. Returns lambda per companion,
    the mean, and the standard error over ``block``-second blocks (of the companions' mean).

    The exponent is a property of one solution of eq 51, i.e. of its start and of the drive's
    start (reference.ramp): :func:`ablation` reports its spread over starts."""
    x = float(cfg.q0[1]) - cfg.reference.q2d0_offset
    return benettin_starts(
        cfg,
        [(x, q2d_dot0)],
        duration=duration,
        dt=dt,
        d0=d0,
        renorm=renorm,
        n_dirs=n_dirs,
        seed=seed,
        t_skip=t_skip,
        block=block,
    )[0]


# --- the ablation of eq 51 as a distribution over starts ---------------------------------------

# The variants of eq 51 (overrides of the default preset): its Coulomb term as printed (sgn),
# smoothed (tanh, several widths; 2e-5 rad/s is the width that fits the force reading of MuJoCo's
# elbow along the reference, crosscheck.friction.passive_joint_friction), none, and without the
# disturbance.
ABLATION_VARIANTS = {
    "sgn (as printed)": [],
    "no friction": ["reference.q2d_friction=none"],
    **{
        f"tanh {e:g}": ["reference.q2d_friction=tanh", f"reference.q2d_friction_eps={e!r}"]
        for e in (1e-2, 1e-3, 1e-4, 2e-5, 1e-5, 1e-6)
    },
    "sgn, no disturbance": ["reference.q2d_disturbance=false"],
    "no friction, no disturbance": ["reference.q2d_friction=none", "reference.q2d_disturbance=false"],
    "tanh 0.001, no disturbance": [
        "reference.q2d_friction=tanh",
        "reference.q2d_friction_eps=0.001",
        "reference.q2d_disturbance=false",
    ],
}
# The starts: the drive's ramp (s) and (q2d(0), q2d_dot(0)); q1(0) = 0.09 rad (the default q0).
ABLATION_RAMPS = (0.0, 3.0, 10.0)
ABLATION_Q2D0 = (-0.09, 0.5, 1.0, 2.0)
ABLATION_Q2DDOT0 = (0.0, 0.5)


def positive_floor(duration: float) -> float:
    """1/s: an exponent counts as positive above 1.5 ln(T) / T, the estimator's floor over T
    (a tangent growing only linearly in t, as in the neutral case, gives about ln(T) / T)."""
    return 1.5 * math.log(duration) / duration


def _fmt_se(se) -> str:
    return "-" if se is None else f"{se:.4f}"


def rk4_stable_eps(cfg: RunConfig, dt: float) -> float:
    """The smallest tanh width RK4 integrates stably at dt: the friction's stiffness
    c2 / (a3 eps) times dt must stay below RK4's real-axis limit 2.785."""
    p = cfg.params
    return p.c2 * dt / (2.785 * (p.I2 + p.m2 * p.lc2**2))


def ablation(
    *,
    duration: float = 1000.0,
    dt: float = 1e-3,
    n_dirs: int = 1,
    variants=None,
    ramps=ABLATION_RAMPS,
    q2d0=ABLATION_Q2D0,
    q2ddot0=ABLATION_Q2DDOT0,
    checkpoints=None,
    long_duration: float = 3600.0,
    long_dirs: int = 1,
) -> dict:
    """The largest exponent of every eq 51 variant from every start (ramp x q2d(0) x q2d_dot(0)),
    ``n_dirs`` companions over ``duration``, and per variant its spread: median, quartiles, min,
    max, the fraction above :func:`positive_floor`. Convergence: each start's estimate at
    duration / 2 beside the final one. Beside them, Benettin over ``long_duration`` with
    ``long_dirs`` directions (the ``zero`` command's estimate, which uses 8) from the default
    start (ramp 3 s, q2d(0) = -0.09, at rest) and from the same with ramp 0 (0 skips them).
    Cost: (starts x (n_dirs + 1) x duration + 2 x (long_dirs + 1) x long_duration) trajectory-
    seconds per variant, about 3e-4 s of one core each."""
    from umsnn_mj.sim.presets import get_preset

    variants = ABLATION_VARIANTS if variants is None else variants
    half = duration / 2
    checkpoints = (half,) if checkpoints is None else checkpoints
    starts = [(x, v) for x in q2d0 for v in q2ddot0]
    positive = positive_floor(duration)
    out = {
        "duration": duration,
        "dt": dt,
        "n_dirs": n_dirs,
        "ramps": list(ramps),
        "q2d0": list(q2d0),
        "q2ddot0": list(q2ddot0),
        "positive": positive,
        "checkpoint": half,
        "long_dirs": long_dirs,
        "variants": {},
    }
    for name, ov in variants.items():
        rows = []
        for ramp in ramps:
            cfg = apply_overrides(get_preset("manipulator", "default"), [*ov, f"reference.ramp={ramp!r}"])
            for (x, v), b in zip(
                starts, benettin_starts(cfg, starts, duration=duration, dt=dt, n_dirs=n_dirs, checkpoints=checkpoints)
            ):
                rows.append(
                    {
                        "ramp": ramp,
                        "q2d0": x,
                        "q2ddot0": v,
                        "lambda": b["lambda"],
                        "stderr": b["stderr_blocks"],
                        "lambda_half": b["lambda_at"].get(half),
                    }
                )
        lam = np.array([r["lambda"] for r in rows])
        conv = np.array([abs(r["lambda"] - r["lambda_half"]) for r in rows if r["lambda_half"] is not None])

        def pick(ramp, rows=rows):
            return next(r for r in rows if r["ramp"] == ramp and r["q2d0"] == -0.09 and r["q2ddot0"] == 0.0)

        cfg = apply_overrides(get_preset("manipulator", "default"), ov)
        c = cfg.reference
        longs = {}
        for lab, ramp in (("default_start", 3.0), ("ramp0_start", 0.0)) if long_duration > 0 else ():
            b = lyapunov_benettin(
                apply_overrides(cfg, [f"reference.ramp={ramp!r}"]), duration=long_duration, dt=dt, n_dirs=long_dirs
            )
            longs[lab] = {
                "lambda": b["lambda"],
                "stderr": b["stderr_blocks"],
                "duration": long_duration,
                "n_dirs": len(b["lambda_per_direction"]),
                "ramp": ramp,
            }
        out["variants"][name] = {
            "overrides": ov,
            "rows": rows,
            "median": float(np.median(lam)),
            "q25": float(np.quantile(lam, 0.25)),
            "q75": float(np.quantile(lam, 0.75)),
            "min": float(lam.min()),
            "max": float(lam.max()),
            "frac_positive": float(np.mean(lam > positive)),
            "n": int(lam.size),
            "median_abs_change_from_half": float(np.median(conv)) if conv.size else None,
            "default_start_short": pick(3.0) if 3.0 in ramps and -0.09 in q2d0 else None,
            **longs,
            "rk4_unstable": bool(c.q2d_friction == "tanh" and c.q2d_friction_eps < rk4_stable_eps(cfg, dt)),
        }
        v = out["variants"][name]
        print(
            f"{name}: median {v['median']:+.4f} IQR [{v['q25']:+.4f}, {v['q75']:+.4f}] "
            f"range [{v['min']:+.4f}, {v['max']:+.4f}] frac>{positive:.4f} {v['frac_positive']:.2f} "
            f"(n = {v['n']}; median |lambda(T) - lambda(T/2)| {v['median_abs_change_from_half']:.4f})"
            + "".join(f"; {k} {d['lambda']:+.4f} +- {_fmt_se(d['stderr'])}" for k, d in longs.items()),
            flush=True,
        )
    return out


def fit_growth(t, d, *, t_lo: float, d_hi: float, d_lo: float = 0.0):
    """Least-squares slope of log d against t over t >= t_lo, d_lo < d, up to the first sample
    with d >= d_hi (the saturation). Returns (slope 1/s, its standard error, t_start, t_end) or
    None when fewer than 10 samples fit."""
    t, d = np.asarray(t), np.asarray(d)
    i0 = np.searchsorted(t, t_lo)
    over = np.nonzero(d[i0:] >= d_hi)[0]
    i1 = i0 + over[0] if len(over) else len(t)
    tt, dd = t[i0:i1], d[i0:i1]
    ok = dd > d_lo
    tt, dd = tt[ok], dd[ok]
    if len(tt) < 10:
        return None
    A = np.column_stack((tt, np.ones_like(tt)))
    y = np.log(dd)
    coef, res, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    s2 = (r @ r) / (len(tt) - 2)
    se = float(np.sqrt(s2 * np.linalg.inv(A.T @ A)[0, 0]))
    return float(coef[0]), se, float(tt[0]), float(tt[-1])


def zero_dynamics_along(t, q1, q1dot, q1ddot, x0: float, cfg: RunConfig) -> np.ndarray:
    """q2 from eq 51 driven by a given q1(t) (e.g. the one MuJoCo measured) instead of q1d:
    the same RK4, the drive at each step's midpoint taken as the mean of its ends."""
    zd = ZeroDynamics(cfg, float(t[1] - t[0]), float(t[1] - t[0]))
    zd.n = len(t) - 1
    zd.drive = np.ascontiguousarray(np.column_stack((q1, q1dot, q1ddot)))
    zd.mid = np.ascontiguousarray(0.5 * (zd.drive[:-1] + zd.drive[1:]))
    X, V = np.array([float(x0)]), np.array([0.0])
    out = np.empty(len(t))
    out[0] = x0
    for k in range(zd.n):
        zd.advance(k, k + 1, X, V)
        out[k + 1] = X[0]
    return out


def friction_law_vs_plant(
    *, duration: float = 60.0, times=(10.0, 20.0, 40.0, 60.0), laws=None, timestep: float = 1e-3
) -> dict:
    """Which friction law makes eq 51 follow MuJoCo's elbow: MuJoCo's arm with the shoulder on
    q1d (a stiff PD, no law) and tau_d2 at the elbow, and eq 51 driven by the q1 MuJoCo measured
    (:func:`zero_dynamics_along`) from the same start, per law; max |q2_51 - q2_MuJoCo| up to
    each of ``times``, MuJoCo and eq 51 both at ``timestep``. What is left with the best law is
    the two integrators' own error (MuJoCo holds qfrc_applied over a step: first order in dt)."""
    from umsnn_mj.crosscheck.friction import reference_motion_states
    from umsnn_mj.sim.presets import get_preset

    laws = laws or {
        "sgn": ["reference.q2d_friction=sgn"],
        "no friction": ["reference.q2d_friction=none"],
        **{
            f"tanh {e:g}": ["reference.q2d_friction=tanh", f"reference.q2d_friction_eps={e!r}"]
            for e in (1e-3, 1e-4, 2e-5, 1e-5)
        },
    }
    t, q, qd = reference_motion_states(duration=duration, timestep=timestep)
    dt = float(t[1] - t[0])
    qdd1 = np.gradient(qd[:, 0], dt)
    out = {"duration": duration, "timestep": timestep, "times": [a for a in times if a <= duration], "laws": {}}
    for name, ov in laws.items():
        cfg = apply_overrides(get_preset("manipulator"), ov)
        q2 = zero_dynamics_along(t, q[:, 0], qd[:, 0], qdd1, float(q[0, 1]), cfg)
        err = np.abs(q2 - q[:, 1])
        out["laws"][name] = {f"{a:g}": float(err[t <= a + 1e-9].max()) for a in out["times"]}
    return out


def steering_evidence(*, duration: float = 250.0, times=(10, 50, 100, 150, 200, 249)) -> dict:
    """Does the law steer q2? Measured on the default arm before its torque leaves 60 N m:
    (a) the run without the law's non-collocated terms (tau_n, eta, NN off) against the full law;
    (b) the identity tau_n = -tanh(delta_c / eps) |delta_n| (|eta| + K2): delta_n enters only as
    |delta_n|; (c) the correlation of the q1 error with the q2 error (t > 10 s); (d) q2 from eq 51
    driven by the q1 that MuJoCo measured (q1ddot by central differences) against MuJoCo's q2
    and q2d."""
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.runner import simulate

    base = apply_overrides(get_preset("manipulator"), [f"sim.duration={duration}"])
    off = ["controller.use_tau_n=false", "controller.use_eta=false", "controller.use_nn=false"]
    full, bare = simulate(base, keep=True), simulate(apply_overrides(base, off), keep=True)
    t = full.t
    dt = float(t[1] - t[0])

    def win(a, x):
        return float(np.abs(x[(t > a - 1) & (t < a)]).max())

    out: dict = {"duration": duration, "times": list(times)}
    for name, r in (("full", full), ("no_noncollocated", bare)):
        e = r.topics["/errors"]["q_tilde"]
        out[name] = {
            "max_q2err_in_second_before": [win(a, e[:, 1]) for a in times],
            "rms_q1_after_10s": float(np.sqrt(np.mean(e[t > 10, 0] ** 2))),
        }
    dq = np.abs(full.topics["/state"]["q"][:, 1] - bare.topics["/state"]["q"][:, 1])
    out["max_abs_q2_full_minus_bare_up_to"] = [float(dq[t <= a].max()) for a in times]
    c = full.config.controller
    dn, dc = full.topics["/errors"]["delta"][:, 1], full.topics["/errors"]["delta"][:, 0]
    eta = full.topics["/adaptation"]["eta"]
    eta_used = np.concatenate(([c.eta0], eta[:-1]))
    pred = -np.tanh(dc / c.sign_eps) * np.abs(dn) * (np.abs(eta_used) + c.K2)
    out["max_abs_tau_n_minus_identity"] = float(np.abs(pred - full.topics["/control"]["tau_n"]).max())
    e = full.topics["/errors"]["q_tilde"]
    m = t > 10
    out["corr_q1err_q2err"] = float(np.corrcoef(e[m, 0], e[m, 1])[0, 1])
    q, qd = full.topics["/state"]["q"], full.topics["/state"]["qdot"]
    q2_51 = zero_dynamics_along(t, q[:, 0], qd[:, 0], np.gradient(qd[:, 0], dt), q[0, 1], base)
    q2d = full.topics["/reference"]["q_d"][:, 1]
    idx = [int(round(a / dt)) for a in times]
    out["eq51_along_measured_q1"] = {
        "abs_q2_mujoco_minus_eq51": [float(abs(q[i, 1] - q2_51[i])) for i in idx],
        "abs_q2_mujoco_minus_q2d": [float(abs(q[i, 1] - q2d[i])) for i in idx],
        "abs_eq51_minus_q2d": [float(abs(q2_51[i] - q2d[i])) for i in idx],
    }
    return out


def mechanism(*, dt: float, duration: float, times=(60, 150, 250, 300, 330)) -> dict:
    """The two discrete-time effects behind the printed law's blow-up, on the default arm.

    (a) The Euler step of 40d, eta+ = eta - dt K3 delta_n^2 sgn(eta) |eta|^(1/5) (chi_hat ~ 0), has
    a 2-cycle +-A with 2A = dt K3 delta_n^2 A^(1/5), i.e. A = (dt K3 delta_n^2 / 2)^(5/4): eta
    flips sign every step at that amplitude instead of reaching 0 (continuous time) and staying.
    (b) Near delta_c = 0 the torque's slope in delta_c is k = K1 + n eta_r beta_m^2 / rho
    + |delta_n| (|eta| + K2) / sign_eps; the sampled loop M_eff delta_c' = -k delta_c (torque held
    over dt, M_eff = D11 - D12^2 / D22 the driven link's inertia with the passive one free) is
    stable only while k dt / M_eff < 2. Returns, per second in ``times``, max |eta|, the
    predicted A and the sign flips, and the first t with k dt / M_eff > 2 beside the first t with
    |tau| > 60 N m."""
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.runner import simulate

    cfg = apply_overrides(get_preset("manipulator"), [f"sim.duration={duration}", f"sim.timestep={dt}"])
    r = simulate(cfg, keep=True)
    c, p = cfg.controller, cfg.params
    t, dn = r.t, r.topics["/errors"]["delta"][:, 1]
    eta, tau, q2 = r.topics["/adaptation"]["eta"], r.topics["/control"]["tau"], r.topics["/state"]["q"][:, 1]
    eta_used = np.concatenate(([c.eta0], eta[:-1]))
    A = (dt * c.K3 * dn**2 / 2) ** 1.25
    res: dict = {"dt": dt, "diverged": r.diverged, "t_end": float(t[-1]), "per_second": {}}
    for a in times:
        sl = (t > a - 1) & (t < a)
        if not sl.any():
            continue
        res["per_second"][a] = {
            "max_abs_eta": float(np.abs(eta[sl]).max()),
            "A_pred": float(A[sl].max()),
            "sign_flips": int(np.sum(np.diff(np.sign(eta[sl])) != 0)),
            "steps": int(sl.sum()),
        }
    a1 = p.I1 + p.m1 * p.lc1**2 + p.m2 * p.l1**2
    a2 = p.m2 * p.lc2 * p.l1
    a3 = p.I2 + p.m2 * p.lc2**2
    m_eff = a1 - a2**2 * np.cos(q2) ** 2 / a3
    xi_slope = c.n * c.eta_r * c.beta_m**2 / c.rho
    ratio = (c.K1 + xi_slope + np.abs(dn) * (np.abs(eta_used) + c.K2) / c.sign_eps) * dt / m_eff
    over, tover = np.nonzero(ratio > 2)[0], np.nonzero(np.abs(tau) > TAU_LIMIT)[0]
    res.update(
        first_t_gain_ratio_over_2=float(t[over[0]]) if len(over) else None,
        first_t_tau_over_60=float(t[tover[0]]) if len(tover) else None,
        max_gain_ratio=float(ratio.max()),
        M_eff_range=[float(m_eff.min()), float(m_eff.max())],
        xi_slope=xi_slope,
    )
    return res


# --- the closed loop, reduced to one row per second ----------------------------------------------


def perturbed(cfg: RunConfig, eps: float, where: str = "reference") -> RunConfig:
    """The same run with q2(0) = q2d(0) + eps (x(0) = x_d(0) + eps for the cart).

    where="reference": the plant keeps q0, the reference starts eps below it (one key,
    ``reference.q2d0_offset``); where="plant": the plant starts eps above q0 and the reference
    keeps its start, so every eps has the same q2d(t) and the runs' q2 can be compared."""
    # the reference's offset of the passive coordinate's start: q2d0_offset (arm), x_d0_offset (cart)
    key = "reference." + next(f for f in ("q2d0_offset", "x_d0_offset") if hasattr(cfg.reference, f))
    if where == "reference":
        return apply_overrides(cfg, {key: eps})
    if where != "plant":
        raise ValueError(f"where = {where!r}: reference or plant")
    q0 = (cfg.q0[0], cfg.q0[1] + eps)
    return apply_overrides(cfg, {key: eps, "q0": ",".join(repr(float(x)) for x in q0)})


def reduce_rollout(r, *, every: float = 1.0, settle: float = 10.0, tau_limit: float = TAU_LIMIT) -> dict:
    """Per-``every``-second maxima and the run's scalars (errors are q - q_d, index 1 passive).
    ``q2wrap_*``: q2 - q2d wrapped to (-pi, pi] (the same configuration of the link); ``sat_frac``:
    the fraction of steps whose printed |tau_n| magnitude |delta_n|(|eta| + K2) exceeds
    controller.tau_n_max (when that switch is on)."""
    t = r.t
    # q - q_d from the state and the reference (the law's own q_tilde may be wrapped: wrap_qn)
    e = r.topics["/state"]["q"] - r.topics["/reference"]["q_d"]
    tau = r.topics["/control"]["tau"]
    tau_n = r.topics["/control"]["tau_n"]
    eta = r.topics["/adaptation"]["eta"]
    dn = r.topics["/errors"]["delta"][:, 1]
    dt = float(t[1] - t[0])
    m = int(round(every / dt))
    nb = len(t) // m

    def blockmax(a):
        return np.abs(a[: nb * m]).reshape(nb, m).max(axis=1)

    over = np.nonzero(np.abs(tau) > tau_limit)[0]
    late = t > settle
    finite = np.isfinite(tau)
    wrapped = np.angle(np.exp(1j * e[:, 1]))
    c = r.config.controller
    sat = None
    if c.tau_n_max > 0:
        eta_used = np.concatenate(([c.eta0], eta[:-1]))  # tau_n uses eta before the step's update
        sat = float(np.mean(np.abs(dn) * (np.abs(eta_used) + c.K2) > c.tau_n_max))
    out = {
        "diverged": bool(r.diverged),
        "reason": r.reason,
        "t_diverged": r.t_diverged,
        "t_end": float(t[-1]),
        "dt": dt,
        "t_tau_over": float(t[over[0]]) if len(over) else None,
        "max_tau": float(np.abs(tau[finite]).max()),
        "max_tau_n": float(np.abs(tau_n[np.isfinite(tau_n)]).max()),
        "rms_q1": float(np.sqrt(np.mean(e[late, 0] ** 2))) if late.any() else None,
        "max_q1": float(np.abs(e[late, 0]).max()) if late.any() else None,
        "max_q2": float(np.abs(e[:, 1]).max()),
        "eta_min": float(np.nanmin(eta)),
        "eta_max": float(np.nanmax(eta)),
        "max_delta_n": float(np.abs(dn).max()),
        "q2wrap_max": float(np.abs(wrapped).max()),
        "q2wrap_frac_over_0.1": float(np.mean(np.abs(wrapped) > 0.1)),
        "q2wrap_rms_late": float(np.sqrt(np.mean(wrapped[late] ** 2))) if late.any() else None,
        "sat_frac": sat,
    }
    series = {
        "t": (np.arange(nb) + 1) * every,
        "q2err": blockmax(e[:, 1]),
        "q1err": blockmax(e[:, 0]),
        "tau": blockmax(tau),
        "tau_n": blockmax(tau_n),
        "eta": blockmax(eta),
        "delta_n": blockmax(dn),
        "q2": r.topics["/state"]["q"][m - 1 : nb * m : m, 1],
        "q2d": r.topics["/reference"]["q_d"][m - 1 : nb * m : m, 1],
    }
    return {"summary": out, "series": series}


def run_case(case: dict) -> dict:
    """One closed-loop run: ``case`` = {name, plant, preset, overrides (list), eps}."""
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.runner import simulate

    cfg = perturbed(
        apply_overrides(get_preset(case["plant"], case["preset"]), case["overrides"]),
        case["eps"],
        case.get("where", "reference"),
    )
    t0 = time.perf_counter()
    r = simulate(cfg, keep=case.get("keep", True))  # an int n keeps every n-th step (thinned)
    red = reduce_rollout(r, every=case.get("every", 1.0), settle=case.get("settle", 10.0))
    red["summary"]["wall_s"] = time.perf_counter() - t0
    red["case"] = case
    return red


def run_cases(cases: list[dict], *, workers: int = 2, out: Path | None = None, tag: str = "") -> list[dict]:
    """Cases on ``workers`` processes (spawn); with ``out``, one .npz + .json per case, and cases
    whose files exist are read back instead of rerun."""
    out = Path(out) if out else None
    todo, results = [], [None] * len(cases)
    for i, c in enumerate(cases):
        f = out / f"{tag}{c['name']}.json" if out else None
        if f is not None and f.exists():
            results[i] = load_case(f)
        else:
            todo.append(i)
    if todo:
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            futs = {ex.submit(run_case, cases[i]): i for i in todo}
            for fut in futs:
                i = futs[fut]
                res = fut.result()
                results[i] = res
                if out is not None:
                    save_case(out / f"{tag}{cases[i]['name']}", res)
                s = res["summary"]
                print(
                    f"{cases[i]['name']}: diverged={s['diverged']} t_end={s['t_end']:.1f} "
                    f"t_tau>60={s['t_tau_over']} max|tau|={s['max_tau']:.3g} "
                    f"rms_q1={'-' if s['rms_q1'] is None else format(s['rms_q1'], '.3g')} "
                    f"max|q2-q2d|={s['max_q2']:.3g} "
                    f"wall={s['wall_s']:.0f}s",
                    flush=True,
                )
    return results


def save_case(stem: Path, res: dict) -> None:
    """``stem``.npz (the per-second series) and ``stem``.json (summary and case); names may hold
    dots (dt0.001), so the suffix is appended, never substituted."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(f"{stem}.npz", **res["series"])
    Path(f"{stem}.json").write_text(json.dumps({"summary": res["summary"], "case": res["case"]}, indent=1))


def load_case(path: Path) -> dict:
    """A case saved by :func:`save_case`, from its .json path."""
    path = Path(path)
    d = json.loads(path.read_text())
    with np.load(str(path)[: -len(".json")] + ".npz") as z:
        d["series"] = {k: z[k] for k in z.files}
    return d


# --- command line ------------------------------------------------------------------------------

EPS_DEPARTURE = (1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3)
EPS_SIGNED = (0.0, 1e-9, -1e-9, 1e-7, -1e-7, 1e-5, -1e-5, 1e-3, -1e-3)


def _eps_name(e: float) -> str:
    return "0" if e == 0 else f"{e:+.0e}".replace("+", "p").replace("-", "m")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m umsnn_mj.studies.lyapunov", description=__doc__.splitlines()[0])
    ap.add_argument(
        "what",
        choices=(
            "zero",
            "ablation",
            "friction",
            "lawfit",
            "matched",
            "departure",
            "torque",
            "candidates",
            "robust",
            "cart",
            "steer",
            "mechanism",
            "figure",
        ),
    )
    ap.add_argument(
        "--candidate",
        default="tau_n_max40+wrap",
        choices=sorted(CANDIDATES),
        help="for 'robust': a CANDIDATES name (default: the default preset's)",
    )
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", nargs="*", default=[], dest="overrides", help="extra overrides for every run")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    from umsnn_mj.sim.presets import get_preset

    if a.what == "zero":
        dur = a.duration or 3600.0
        res = {}
        for dt in (1e-3, 5e-4):
            cfg = get_preset("manipulator", "default")
            t, sep, base = zero_dynamics_separation(cfg, EPS_DEPARTURE, duration=dur, dt=dt)
            np.savez_compressed(a.out / f"zero_sep_dt{dt:g}.npz", t=t, sep=sep, eps=np.array(EPS_DEPARTURE), q2d=base)
            b = lyapunov_benettin(cfg, duration=dur, dt=dt)
            res[f"{dt:g}"] = {k: v for k, v in b.items() if k not in ("log_growth_per_s", "times")}
            np.savez_compressed(
                a.out / f"benettin_dt{dt:g}.npz", t=np.array(b["times"]), g=np.array(b["log_growth_per_s"])
            )
            print(
                f"dt={dt:g}: lambda = {b['lambda']:.4f} +- {b['stderr_blocks']:.4f} 1/s "
                f"(directions {min(b['lambda_per_direction']):.4f}..{max(b['lambda_per_direction']):.4f})",
                flush=True,
            )
        (a.out / "benettin.json").write_text(json.dumps(res, indent=1))
        # sensitivity of the estimate (1 ms, the default start only): d0, renormalisation interval,
        # the terms of eq 51 (their spread over starts: the "ablation" command), and a neutral
        # linear case (q1d constant, no friction) that shows the estimator's floor
        base = get_preset("manipulator", "default")
        variants = {
            "d0=1e-6": (base, dict(d0=1e-6)),
            "renorm=10 s": (base, dict(renorm=10.0)),
            "d0=1e-10, renorm=0.1 s": (base, dict(d0=1e-10, renorm=0.1)),
            "no friction in eq 51": (apply_overrides(base, ["reference.q2d_friction=false"]), {}),
            "no disturbance in eq 51": (apply_overrides(base, ["reference.q2d_disturbance=false"]), {}),
            "neither": (apply_overrides(base, ["reference.q2d_friction=false", "reference.q2d_disturbance=false"]), {}),
            "neutral: q1d constant, c2 = 0": (
                apply_overrides(base, ["reference.amplitude=0", "reference.ramp=0", "params.c2=0", "q0=0,-0.09"]),
                {},
            ),
        }
        var = {}
        for name, (cfg, kw) in variants.items():
            b = lyapunov_benettin(cfg, duration=dur, dt=1e-3, **kw)
            var[name] = {"lambda": b["lambda"], "stderr_blocks": b["stderr_blocks"]}
            print(f"{name}: lambda = {b['lambda']:.4f} +- {b['stderr_blocks']:.4f} 1/s", flush=True)
        (a.out / "benettin_variants.json").write_text(json.dumps(var, indent=1))
        return 0
    if a.what == "ablation":  # eq 51's variants over many starts
        res = ablation(duration=a.duration or 1000.0)
        (a.out / "ablation.json").write_text(json.dumps(res, indent=1))
        return 0
    if a.what == "friction":  # the law MuJoCo's frictionloss applies on the elbow
        from umsnn_mj.crosscheck.friction import passive_joint_friction

        r = passive_joint_friction()
        (a.out / "passive_friction.json").write_text(json.dumps(r, indent=1))
        for k in ("reversal", "sticking", "reference"):
            d = r[k]
            print(
                f"{k}: rms(f + c2 sgn v) = {d['rms_sgn']:.2e}, best tanh eps = {d['eps_best']:.2g} rad/s "
                f"(rms {d['rms_tanh_best']:.2e}), slope in |f| < c2/2 as eps: {d['eps_slope_median']:.2g} rad/s",
                flush=True,
            )
        return 0
    if a.what == "lawfit":  # eq 51 per friction law against MuJoCo's elbow along q1d
        res = {}
        for dt in (1e-3, 2.5e-4):
            r = res[f"{dt:g}"] = friction_law_vs_plant(duration=a.duration or 60.0, timestep=dt)
            for name, e in r["laws"].items():
                print(
                    f"dt {dt:g}, {name}: max |q2_51 - q2_MuJoCo| "
                    + ", ".join(f"{v:.2e} (<= {k} s)" for k, v in e.items()),
                    flush=True,
                )
        (a.out / "friction_law_vs_plant.json").write_text(json.dumps(res, indent=1))
        return 0
    if a.what == "matched":  # the hour with q2d's friction sgn (as printed) and tanh of the fitted width
        dur = a.duration or 3600.0
        eps_f = matched_friction_eps(a.out)
        laws = {
            "sgn": ["reference.q2d_friction=sgn"],
            f"tanh{eps_f:g}": ["reference.q2d_friction=tanh", f"reference.q2d_friction_eps={eps_f!r}"],
        }
        cases = [
            dict(
                name=f"matched_{law}_{lab}",
                plant="manipulator",
                preset="default",
                overrides=[f"sim.duration={dur}", *ov, *a.overrides],
                eps=e,
                where=where,
                keep=100,
            )
            for law, ov in laws.items()
            for lab, e, where in MATCHED_STARTS
        ]
        run_cases(cases, workers=a.workers, out=a.out)
        return 0
    if a.what == "departure":  # |q2 - q2d| for eps 1e-9..1e-3, two time steps, both placements
        dur = a.duration or 600.0
        cases = [
            dict(
                name=f"departure_dt{dt:g}_eps{_eps_name(e)}",
                plant="manipulator",
                preset="default",
                overrides=[f"sim.duration={dur}", f"sim.timestep={dt}", *a.overrides],
                eps=e,
            )
            for dt in (1e-3, 5e-4)
            for e in (0.0, *EPS_DEPARTURE)
        ]
        cases += [
            dict(
                name=f"departure_plant_dt{dt:g}_eps{_eps_name(e)}",
                plant="manipulator",
                preset="default",
                overrides=[f"sim.duration={dur}", f"sim.timestep={dt}", *a.overrides],
                eps=e,
                where="plant",
            )
            for dt in (1e-3, 5e-4)
            for e in EPS_DEPARTURE
        ]
        run_cases(cases, workers=a.workers, out=a.out)
        return 0
    if a.what == "torque":  # first |tau| > 60 per preset's printed law, 9 signed perturbations
        dur = a.duration or 3600.0
        cases = [
            dict(
                name=f"torque_{pre}_eps{_eps_name(e)}",
                plant="manipulator",
                preset=pre,
                overrides=[f"sim.duration={dur}", *PRINTED, *a.overrides],
                eps=e,
            )
            for pre in ("default", "theorem1")
            for e in EPS_SIGNED
        ]
        run_cases(cases, workers=a.workers, out=a.out)
        return 0
    if a.what == "candidates":
        dur = a.duration or 3600.0
        cases = [
            dict(
                name=f"cand_{name}_eps{_eps_name(e)}",
                plant="manipulator",
                preset="default",
                overrides=[f"sim.duration={dur}", *PRINTED, *ov, *a.overrides],
                eps=e,
            )
            for name, ov in CANDIDATES.items()
            for e in EPS_SIGNED
        ]
        run_cases(cases, workers=a.workers, out=a.out)
        return 0
    if a.what == "robust":  # one candidate beyond the nine perturbations of the comparison
        dur = a.duration or 3600.0
        ov = [f"sim.duration={dur}", *PRINTED, *CANDIDATES[a.candidate], *a.overrides]
        cases = [
            dict(
                name=f"robust_{a.candidate}_{lab}",
                plant="manipulator",
                preset="default",
                overrides=ov + extra,
                eps=e,
                where=where,
            )
            for lab, extra, e, where in ROBUST
        ]
        run_cases(cases, workers=a.workers, out=a.out)
        return 0
    if a.what == "mechanism":
        res = {f"{dt:g}": mechanism(dt=dt, duration=d) for dt, d in ((1e-3, 345.0), (5e-4, 600.0))}
        (a.out / "mechanism.json").write_text(json.dumps(res, indent=1))
        print(json.dumps(res, indent=1))
        return 0
    if a.what == "steer":
        ev = steering_evidence(duration=a.duration or 250.0)
        (a.out / "steer.json").write_text(json.dumps(ev, indent=1))
        print(json.dumps(ev, indent=1))
        return 0
    if a.what == "cart":  # 10 cycles of the default reference (6.6 s each)
        dur = a.duration or 66.0
        cases = [
            dict(
                name=f"cart_{where}_eps{_eps_name(e)}",
                plant="vibro-cart",
                preset="default",
                overrides=[f"sim.duration={dur}", *a.overrides],
                eps=e,
                where=where,
                every=0.1,
                settle=1.0,
            )
            for e, where in ((0.0, "reference"), (1e-4, "plant"))
        ]
        run_cases(cases, workers=a.workers, out=a.out)
        return 0
    from umsnn_mj.studies.lyapunov_figures import make_figures, write_tables

    make_figures(a.out)
    print(write_tables(a.out))
    return 0


# The starts of the "matched" hour runs (label, eps, where): on q2d, the plant 1e-5 either side
# (the same q2d(t)), and the reference 1e-3 either side (another q2d(t) each).
MATCHED_STARTS = [
    ("eps0", 0.0, "reference"),
    ("plant_p1e-5", 1e-5, "plant"),
    ("plant_m1e-5", -1e-5, "plant"),
    ("ref_p1e-3", 1e-3, "reference"),
    ("ref_m1e-3", -1e-3, "reference"),
]


def matched_friction_eps(out: Path) -> float:
    """The tanh width that fits the force reading of MuJoCo's elbow friction along the reference
    (the "reference" motion of :func:`~umsnn_mj.crosscheck.friction.passive_joint_friction`), to
    one digit; measured once and kept in ``out``/passive_friction.json. (The trajectory test,
    :func:`friction_law_vs_plant`, finds sgn closer to MuJoCo's passive joint.)"""
    f = Path(out) / "passive_friction.json"
    if not f.exists():
        from umsnn_mj.crosscheck.friction import passive_joint_friction

        f.write_text(json.dumps(passive_joint_friction(), indent=1))
    return float(f"{json.loads(f.read_text())['reference']['eps_best']:.1g}")


# The printed law: the default preset with its two long-horizon switches off.
PRINTED = ["controller.tau_n_max=0", "controller.wrap_qn=false"]

# Candidate deviations from the printed law (controller switches; adaptive.py docstring), each
# applied on top of PRINTED.
CANDIDATES = {  # the printed law itself is the "torque" command's default preset runs
    "tau_n_max10": ["controller.tau_n_max=10"],
    "tau_n_max40": ["controller.tau_n_max=40"],
    "tau_n_max10+eta_exact": ["controller.tau_n_max=10", "controller.eta_step=exact"],
    "eta_exact": ["controller.eta_step=exact"],
    "eta_leak1": ["controller.eta_leak=1"],
    "eta_emod1": ["controller.eta_emod=1"],
    "eta_max1": ["controller.eta_max=1"],
    "eta_deadzone1": ["controller.eta_deadzone=1"],
    # the passive angle error on the circle (a link that slipped whole turns against q2d)
    "wrap": ["controller.wrap_qn=true"],
    "eta_exact+wrap": ["controller.eta_step=exact", "controller.wrap_qn=true"],
    "tau_n_max10+wrap": ["controller.tau_n_max=10", "controller.wrap_qn=true"],
    "tau_n_max40+wrap": ["controller.tau_n_max=40", "controller.wrap_qn=true"],
}


# Beyond the comparison's perturbations: the plant started off (the same q2d for every eps),
# larger offsets, the finer time step, and model error in MuJoCo only (label, overrides, eps, where).
ROBUST = [
    ("plant_p1e-5", [], 1e-5, "plant"),
    ("plant_m1e-5", [], -1e-5, "plant"),
    ("plant_p1e-3", [], 1e-3, "plant"),
    ("plant_m1e-3", [], -1e-3, "plant"),
    ("ref_p1e-2", [], 1e-2, "reference"),
    ("ref_m1e-2", [], -1e-2, "reference"),
    ("ref_p1e-1", [], 1e-1, "reference"),
    ("ref_m1e-1", [], -1e-1, "reference"),
    ("dt5e-4", ["sim.timestep=5e-4"], 0.0, "reference"),
    ("lc2_p1pct", ["model_error_pct.lc2=1"], 0.0, "reference"),
    ("lc2_m1pct", ["model_error_pct.lc2=-1"], 0.0, "reference"),
    ("m2_p5pct", ["model_error_pct.m2=5"], 0.0, "reference"),
]


if __name__ == "__main__":
    raise SystemExit(main())
