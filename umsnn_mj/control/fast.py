"""A numba-compiled step of the paper's law and of the runner's bookkeeping: the fast path.

The paper's law is :mod:`umsnn_mj.control.equations` (each equation once, compiled), which the
readable :mod:`umsnn_mj.control.adaptive` calls as well; the plants' Y_c, chi, D and h are the
plant modules' compiled functions; the perturbation channels are :func:`measure` and
:func:`actuate` here, which the readable loop calls too. ``tests/test_fast.py`` checks that
both paths give the same trajectory, bit for bit. One call per
control step computes the torque, advances the controller's state, writes the
actuator and the disturbance into MjData's arrays and records the step.

Layouts:
  gains  G_* indices below (ControllerConfig packed by :func:`pack_gains`);
  state  [eta, kappa, alpha_hat (p), alpha_anchor (p), W_hat (k)];
  plant  true parameters for chi (diagnosis only) and tau_d (see :func:`pack_plant`);
  rec    one row per control step of the chunk, columns as in :func:`umsnn_mj.sim.runner.layout`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from umsnn_mj.control import equations as eq
from umsnn_mj.control.equations import (  # noqa: F401  (the gains' layout, re-exported)
    G_DIST,
    G_DT,
    G_LC,
    G_LN,
    G_PLANT,
    G_STATE_MAX,
    G_TAU_MAX,
    N_GAINS,
    pack_gains,
    work_size,
)
from umsnn_mj.plants import manipulator as _arm
from umsnn_mj.plants import vibro_cart as _cart

# status codes returned by control_step
OK, NONFINITE_TAU, TAU_BOUND, NONFINITE_STATE, STATE_BOUND = 0, 1, 2, 3, 4


@dataclass
class CompiledLaw:
    """What a law hands the compiled loop (:meth:`umsnn_mj.Controller.compiled`): its code in
    :data:`LAW_CODE`, its gains (:func:`pack_gains`; the runner fills the loop's own entries:
    :func:`pack_loop`), its state, the RBF centres and input scaling, a baseline's gains."""

    code: int
    gains: np.ndarray
    state: np.ndarray
    centres: np.ndarray
    zmap: np.ndarray
    bgains: np.ndarray


def pack_loop(
    g: np.ndarray, *, dt: float, plant_code: int, tau_max: float, disturbance: bool, state_max: float
) -> np.ndarray:
    """The loop's entries of the gains: control period, plant, torque and state bounds."""
    g[G_DT], g[G_PLANT], g[G_TAU_MAX], g[G_DIST] = dt, plant_code, tau_max, disturbance
    g[G_STATE_MAX] = state_max
    return g


def pack_plant(plant_code: int, p) -> np.ndarray:
    """Parameters of a plant (``plant_code`` 0: the arm, 1: the cart) as the kernels read them
    (the plant module's ``pack_params``): the true ones for chi (diagnosis) and tau_d, the
    nominal ones for computed torque."""
    return (_arm if plant_code == 0 else _cart).pack_params(p)


def pack_state(ctrl) -> np.ndarray:
    s = ctrl.state
    return np.concatenate(([s.eta, s.kappa], s.alpha_hat, s.alpha_anchor, s.W_hat))


@numba.njit(cache=True, nogil=True)
def _chi(plant, q, qd, rho, rhod, p):
    """chi of the plant module (the passive row, true model; diagnosis only)."""
    if plant == 0:
        return _arm.chi_packed(q, qd, rho, rhod, p)
    return _cart.chi_packed(q, qd, rho, rhod, p)


@numba.njit(cache=True, nogil=True)
def check_state(qpos, qvel, qadr, vadr, state_max):
    """The runner's post-step check: NONFINITE_STATE, STATE_BOUND or OK."""
    for i in range(qpos.shape[0]):
        if not np.isfinite(qpos[i]):
            return NONFINITE_STATE
    for i in range(qvel.shape[0]):
        if not np.isfinite(qvel[i]):
            return NONFINITE_STATE
    for i in range(2):
        if abs(qpos[qadr[i]]) > state_max or abs(qvel[vadr[i]]) > state_max:
            return STATE_BOUND
    return OK


# Record columns (runner.layout; tests/test_fast.py checks them): t, /state q, qdot, /reference
# (6), /errors (6), /control tau, tau_c, tau_n, xi, tau_applied, /adaptation alpha_hat (na),
# w_hat_norm, eta, kappa, /nn chi, chi_hat, /disturbance matched, mismatched, push (2).
C_Q, C_REF, C_ERR, C_TAU, C_TAU_APPLIED, C_ALPHA = 1, 5, 11, 17, 21, 22


@numba.njit(cache=True, nogil=True)
def _record_head(r, t, ytrue, ref, qt, qdt, delta, tau, tau_c, tau_n, xi):
    """Columns 0-20 of a record row (runner.layout): t, /state, /reference, /errors, /control."""
    r[0] = t
    r[1], r[2], r[3], r[4] = ytrue[0], ytrue[1], ytrue[2], ytrue[3]
    for i in range(6):
        r[5 + i] = ref[i]
    r[11], r[12], r[13], r[14], r[15], r[16] = qt[0], qt[1], qdt[0], qdt[1], delta[0], delta[1]
    r[17], r[18], r[19], r[20] = tau, tau_c, tau_n, xi


@numba.njit(cache=True, nogil=True)
def _record_tail(r, na, chi, chi_hat, g, p, t):
    """The /nn columns and the disturbance tau_d(t) (the runner applies -tau_d through
    qfrc_applied) of a record row."""
    td0 = 0.0
    td1 = 0.0
    if g[G_DIST] > 0.5:
        s = np.sin(p[-1] * t)
        td0 = p[-3] * s
        td1 = p[-2] * s
    r[C_ALPHA + 3 + na] = chi
    r[C_ALPHA + 4 + na] = chi_hat
    r[C_ALPHA + 5 + na] = td0
    r[C_ALPHA + 6 + na] = td1


@numba.njit(cache=True, nogil=True)
def _verdict(tau, g):
    """OK, or why the command stops the run (non-finite, beyond tau_max)."""
    if not np.isfinite(tau):
        return NONFINITE_TAU
    if abs(tau) > g[G_TAU_MAX]:
        return TAU_BOUND
    return OK


@numba.njit(cache=True, nogil=True)
def control_step(t, y, ytrue, ref, g, centres, zmap, st, p, r, w):
    """One control step of Theorem 1/2 (:func:`umsnn_mj.control.equations.law_step`, which the
    readable controller calls too), recorded into the row ``r`` (all but tau_applied, which the
    actuation writes); ``ytrue`` the plant's state (recorded in /state), ``y`` what the law
    sees. Returns OK or a torque code."""
    plant = int(g[G_PLANT])
    na = 5 if plant == 0 else 4
    nk = centres.shape[0]
    o = w[32 + na + nk : 49 + na + nk]
    eq.law_step(t, y, ref, g, centres, zmap, st, w, o)
    tau = o[0]
    qt, qdt, delta, rho, rhod = o[5:7], o[7:9], o[9:11], o[11:13], o[13:15]
    _record_head(r, t, ytrue, ref, qt, qdt, delta, tau, o[1], o[2], o[3])
    for i in range(na):
        r[C_ALPHA + i] = st[2 + i]
    r[C_ALPHA + na] = eq.w_norm(st[2 + 2 * na : 2 + 2 * na + nk])
    r[C_ALPHA + 1 + na] = st[0]
    r[C_ALPHA + 2 + na] = st[1]
    _record_tail(r, na, _chi(plant, y[0:2], y[2:4], rho, rhod, p), o[4], g, p, t)
    return _verdict(tau, g)


# the baselines (control.baselines): law code and gains in ``bg``
LAW_CODE = {"adaptive-nn": 0, "pd": 1, "computed-torque": 2}
BG_LAW, BG_KP, BG_KD, BG_STICK = range(4)


@numba.njit(cache=True, nogil=True)
def baseline_step(t, y, ytrue, ref, g, bg, p, pn, r, w):
    """One step of a baseline (control.baselines: PD on the driven joint, or collocated
    partial feedback linearisation with the nominal model), recorded like control_step:
    tau_c = tau, the adaptive states zero. Returns OK or a torque code."""
    plant = int(g[G_PLANT])
    na = 5 if plant == 0 else 4
    q, qd, qt, qdt = w[0:2], w[2:4], w[4:6], w[6:8]
    rho, rhod, delta = w[8:10], w[10:12], w[12:14]
    for i in range(2):
        q[i] = y[i]
        qd[i] = y[2 + i]
        lam = g[G_LC] if i == 0 else g[G_LN]
        qt[i] = q[i] - ref[i]
        qdt[i] = qd[i] - ref[2 + i]
        rho[i] = ref[2 + i] - lam * qt[i]
        rhod[i] = ref[4 + i] - lam * qdt[i]
        delta[i] = qd[i] - rho[i]
    kp, kd = bg[BG_KP], bg[BG_KD]
    if int(bg[BG_LAW]) == 1:
        tau = eq.pd_torque(kp, kd, qt[0], qdt[0])
    else:
        tau = eq.ct_torque(plant, q, qd, qt[0], qdt[0], ref[4], kp, kd, bg[BG_STICK], pn, w[22:30])
    _record_head(r, t, ytrue, ref, qt, qdt, delta, tau, tau, 0.0, 0.0)
    for i in range(na + 3):
        r[C_ALPHA + i] = 0.0  # alpha_hat, w_hat_norm, eta, kappa: a baseline does not adapt
    _record_tail(r, na, _chi(plant, q, qd, rho, rhod, p), np.nan, g, p, t)  # no estimate of chi
    return _verdict(tau, g)


# perturbation gains (sim.perturb.Perturbations.gains) and record rows (rows())
PG_MDELAY, PG_TDELAY, PG_ALAG, PG_TLIMIT, PG_LO, PG_HI, PG_NQ, PG_NQD, PG_NTAU, PG_PUSH = range(10)


@numba.njit(cache=True, nogil=True)
def _clip(x, lo, hi):
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@numba.njit(cache=True, nogil=True)
def measure(k, qpos, qvel, qadr, vadr, prow, pg, mbuf, ytrue, y):
    """The plant's [q, qdot] into ``ytrue``; what the law sees into ``y``
    (sim.perturb.Perturbations.measure)."""
    for i in range(2):
        ytrue[i] = qpos[qadr[i]]
        ytrue[2 + i] = qvel[vadr[i]]
        y[i] = ytrue[i]
        y[2 + i] = ytrue[2 + i]
    if pg[PG_NQ] > 0.5:
        for i in range(2):
            y[i] = y[i] + prow[i]
    if pg[PG_NQD] > 0.5:
        for i in range(2):
            y[2 + i] = y[2 + i] + prow[2 + i]
    d = int(pg[PG_MDELAY])
    if d > 0:
        size = d + 1
        slot = k % size
        for i in range(4):
            mbuf[slot, i] = y[i]
        src = (k - d) % size if k >= d else 0
        for i in range(4):
            y[i] = mbuf[src, i]


@numba.njit(cache=True, nogil=True)
def actuate(k, u, prow, pg, tbuf, lag):
    """The applied torque for the law's command u (sim.perturb.Perturbations.actuate)."""
    c = u
    d = int(pg[PG_TDELAY])
    if d > 0:
        size = d + 1
        tbuf[k % size] = u
        c = tbuf[(k - d) % size] if k >= d else 0.0
    if pg[PG_ALAG] < 1.0:
        c = lag[0] + pg[PG_ALAG] * (c - lag[0])
        lag[0] = c
    if pg[PG_TLIMIT] > 0.0:
        c = _clip(c, -pg[PG_TLIMIT], pg[PG_TLIMIT])
    if pg[PG_NTAU] > 0.5:
        c = c + prow[4]
    return _clip(c, pg[PG_LO], pg[PG_HI])


BAD_QACC = 5  # status code: MuJoCo's bad-qacc warning (it has reset the data)


def _mj_step_cfunc():
    """MuJoCo's C mj_step through ctypes, so the compiled loop calls it without Python;
    None where the shared library cannot be found (the runner then steps from Python)."""
    import ctypes
    import glob
    import os

    import mujoco

    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        for path in sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), pattern))):
            try:
                fn = ctypes.CDLL(path).mj_step
            except (OSError, AttributeError):
                continue
            fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
            fn.restype = None
            return fn
    return None


MJ_STEP = _mj_step_cfunc()


@numba.njit(cache=True, nogil=True)
def checked_measure(k, qpos, qvel, qadr, vadr, prow, pg, mbuf, ytrue, y, state_max):
    """:func:`check_state` of the state the previous step's physics left (from step 1 on), then
    :func:`measure`; for a control step whose law runs in Python (one call instead of two)."""
    if k > 0:
        code = check_state(qpos, qvel, qadr, vadr, state_max)
        if code != OK:
            return code
    measure(k, qpos, qvel, qadr, vadr, prow, pg, mbuf, ytrue, y)
    return OK


@numba.njit(cache=True, nogil=True)
def apply_command(k, u, prow, pg, tbuf, lag, ctrl, act, qfrc, vadr, td0, td1):
    """The actuation half of a control step whose law ran in Python (as in run_chunk): the
    applied torque for the command u into ctrl, -tau_d and the pushes into qfrc_applied.
    Returns the applied torque."""
    tau = actuate(k, u, prow, pg, tbuf, lag)
    ctrl[act] = tau
    if pg[PG_PUSH] > 0.5:
        qfrc[vadr[0]] = -td0 + prow[5]
        qfrc[vadr[1]] = -td1 + prow[6]
    else:
        qfrc[vadr[0]] = -td0
        qfrc[vadr[1]] = -td1
    return tau


@numba.njit(cache=True, nogil=True)
def run_chunk(
    k0,
    k1,
    dt_c,
    n_sub,
    mj_step,
    m_ptr,
    d_ptr,
    warnings,
    bad_qacc,
    qpos,
    qvel,
    qadr,
    vadr,
    ctrl,
    act,
    qfrc,
    ref,
    g,
    centres,
    zmap,
    st,
    p,
    rec,
    w,
    pert,
    pg,
    mbuf,
    tbuf,
    lag,
    bg,
    pn,
):
    """Control steps k0 .. k1-1 with their physics, all compiled, without the GIL (a log
    writer thread runs meanwhile). ``ref``, ``rec`` and ``pert`` hold this chunk's rows
    (row j is step k0 + j); ``pg``, ``mbuf``, ``tbuf``, ``lag`` the perturbation channels
    (sim.perturb); ``bg``, ``pn`` the law code with a baseline's gains and the nominal
    plant (pack_baseline, pack_plant). Returns (k, code): code OK and k = k1 when the chunk ran through; else
    the step count done so far and why it stopped (a torque code after recording step
    k-1, a state or BAD_QACC code after its physics)."""
    ytrue = w[14:18]
    y = w[18:22]
    C_DIST = C_ALPHA + 5 + (5 if int(g[G_PLANT]) == 0 else 4)
    law = int(bg[BG_LAW])
    for k in range(k0, k1):
        j = k - k0
        if k > 0:  # the state left by the previous step's physics
            code = check_state(qpos, qvel, qadr, vadr, g[G_STATE_MAX])
            if code != OK:
                return k, code
        measure(k, qpos, qvel, qadr, vadr, pert[j], pg, mbuf, ytrue, y)
        r = rec[j]
        if law == 0:
            code = control_step(k * dt_c, y, ytrue, ref[j], g, centres, zmap, st, p, r, w)
        else:
            code = baseline_step(k * dt_c, y, ytrue, ref[j], g, bg, p, pn, r, w)
        if code != OK:
            r[C_TAU_APPLIED] = np.nan  # nothing applied: the run stops here
            r[C_DIST + 2], r[C_DIST + 3] = pert[j, 5], pert[j, 6]
            return k + 1, code
        tau = actuate(k, r[C_TAU], pert[j], pg, tbuf, lag)
        r[C_TAU_APPLIED] = tau
        r[C_DIST + 2], r[C_DIST + 3] = pert[j, 5], pert[j, 6]
        ctrl[act] = tau
        # tau_d on the left of eq 50/52 -> qfrc_applied = -tau_d; pushes act beside it
        if pg[PG_PUSH] > 0.5:
            qfrc[vadr[0]] = -r[C_DIST] + pert[j, 5]
            qfrc[vadr[1]] = -r[C_DIST + 1] + pert[j, 6]
        else:
            qfrc[vadr[0]] = -r[C_DIST]
            qfrc[vadr[1]] = -r[C_DIST + 1]
        for _ in range(n_sub):
            mj_step(m_ptr, d_ptr)
        if warnings[bad_qacc] > 0:
            return k + 1, BAD_QACC
    return k1, OK
