"""A numba-compiled step of the paper's law and of the runner's bookkeeping: the fast path.

The same equations as :mod:`umsnn_mj.control.adaptive` (the readable reference,
which stays the definition), written on flat arrays so numba can compile them;
``tests/test_fast.py`` checks that both give the same trajectory. One call per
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

from umsnn_mj.control.adaptive import BALL_RTOL, ControllerConfig

(G_THEOREM, G_LC, G_LN, G_K1, G_K2, G_K3, G_GAMMA_P, G_GAMMA, G_BETA_M, G_RHO, G_ETA_R,
 G_UPSILON, G_BETA, G_N, G_TANH, G_EPS, G_MU0, G_MU_DECAY, G_WN, G_PROJ, G_WIDTH, G_YSIGN,
 G_GMODEL, G_USE_ALPHA, G_USE_NN, G_USE_TAU_N, G_USE_ETA, G_USE_XI, G_USE_ZETA, G_DT, G_PLANT,
 G_TAU_MAX, G_DIST, G_STATE_MAX, G_TAU_N_MAX, G_ETA_EXACT, G_ETA_LEAK, G_ETA_EMOD, G_ETA_MAX,
 G_ETA_DZ, G_WRAP_QN) = range(41)
N_GAINS = 41
PROJ = {"off": 0, "proof": 1, "printed": 2}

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


def pack_loop(g: np.ndarray, *, dt: float, plant_code: int, tau_max: float, disturbance: bool,
              state_max: float) -> np.ndarray:
    """The loop's entries of the gains: control period, plant, torque and state bounds."""
    g[G_DT], g[G_PLANT], g[G_TAU_MAX], g[G_DIST] = dt, plant_code, tau_max, disturbance
    g[G_STATE_MAX] = state_max
    return g


def pack_gains(c: ControllerConfig) -> np.ndarray:
    """The law's entries of the gains (see :func:`pack_loop` for the loop's)."""
    g = np.zeros(N_GAINS)
    g[G_THEOREM] = c.theorem
    g[G_LC], g[G_LN] = c.Lambda
    g[G_K1], g[G_K2], g[G_K3] = c.K1, c.K2, c.K3
    g[G_GAMMA_P], g[G_GAMMA] = c.Gamma_p, c.Gamma
    g[G_BETA_M], g[G_RHO], g[G_ETA_R] = c.beta_m, c.rho, c.eta_r
    g[G_UPSILON], g[G_BETA], g[G_N] = c.Upsilon, c.beta, c.n
    g[G_TANH], g[G_EPS] = (1.0 if c.sign == "tanh" else 0.0), c.sign_eps
    g[G_MU0], g[G_MU_DECAY], g[G_WN] = c.mu0, c.mu_decay, c.W_N
    g[G_PROJ], g[G_WIDTH], g[G_YSIGN], g[G_GMODEL] = PROJ[c.projection], c.rbf_width, c.regressor_sign, c.g_model
    g[G_USE_ALPHA], g[G_USE_NN], g[G_USE_TAU_N] = c.use_alpha_adapt, c.use_nn, c.use_tau_n
    g[G_USE_ETA], g[G_USE_XI], g[G_USE_ZETA] = c.use_eta, c.use_xi, c.use_zeta
    g[G_TAU_N_MAX], g[G_ETA_EXACT] = c.tau_n_max, (1.0 if c.eta_step == "exact" else 0.0)
    g[G_ETA_LEAK], g[G_ETA_EMOD], g[G_ETA_MAX], g[G_ETA_DZ] = c.eta_leak, c.eta_emod, c.eta_max, c.eta_deadzone
    g[G_WRAP_QN] = c.wrap_qn
    return g


def pack_plant(plant_code: int, p) -> np.ndarray:
    """Parameters of a plant (``plant_code`` 0: the arm, 1: the cart) as the kernels read them:
    the true ones for chi (diagnosis) and tau_d, the nominal ones for computed torque."""
    if plant_code == 0:
        return np.array([p.m1, p.m2, p.l1, p.lc1, p.lc2, p.I1, p.I2, p.fv1, p.fv2, p.c1, p.c2,
                         p.g_eff, p.a1, p.a2, p.dist_freq])
    return np.array([p.M, p.m, p.l, p.g, p.mu, p.k, p.c, p.fv_cart, p.a1, p.a2, p.dist_freq])


def pack_state(ctrl) -> np.ndarray:
    s = ctrl.state
    return np.concatenate(([s.eta, s.kappa], s.alpha_hat, s.alpha_anchor, s.W_hat))


@numba.njit(cache=True, nogil=True)
def _sgn(x, g):
    if g[G_TANH] > 0.5:
        return np.tanh(x / g[G_EPS])
    return np.sign(x)


@numba.njit(cache=True, nogil=True)
def _regressor(plant, q, qd, rho, rhod, gm, Y):
    """Y_c of plants.manipulator.regressor_c / plants.vibro_cart.regressor_c."""
    if plant == 0:
        s2 = np.sin(q[1])
        c2 = np.cos(q[1])
        Y[0] = rhod[0]
        Y[1] = 2.0 * c2 * rhod[0] + c2 * rhod[1] - s2 * qd[1] * rho[0] - s2 * (qd[0] + qd[1]) * rho[1]
        Y[2] = rhod[1]
        Y[3] = gm * np.cos(q[0])
        Y[4] = gm * np.cos(q[0] + q[1])
    else:
        Y[0] = rhod[0]
        Y[1] = -np.cos(q[0]) * rhod[1] - gm * np.sin(q[0])
        Y[2] = q[0]
        Y[3] = qd[0]


@numba.njit(cache=True, nogil=True)
def _chi(plant, q, qd, rho, rhod, p):
    """chi of plants.*.chi (the passive row, true model; diagnosis only)."""
    if plant == 0:
        m2, l1, lc2, I2, fv2, c2, g = p[1], p[2], p[4], p[6], p[8], p[10], p[11]
        a2 = m2 * lc2 * l1
        a3 = I2 + m2 * lc2 * lc2
        d21 = a2 * np.cos(q[1]) + a3
        h = a2 * np.sin(q[1])
        return (d21 * rhod[0] + a3 * rhod[1] + h * qd[0] * rho[0]
                + m2 * lc2 * g * np.cos(q[0] + q[1]) + fv2 * qd[1] + c2 * np.sign(qd[1]))
    M, m, l, g, mu, fv = p[0], p[1], p[2], p[3], p[4], p[7]
    return (-m * l * np.cos(q[0]) * rhod[0] + (M + m) * rhod[1] + m * l * np.sin(q[0]) * qd[0] * rho[0]
            + fv * qd[1] + mu * (M + m) * g * np.sign(qd[1]))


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


def work_size(n_alpha: int, n_nodes: int) -> int:
    """Length of the scratch array control_step works in (no allocation per step)."""
    return max(32 + n_alpha + n_nodes, 28)


@numba.njit(cache=True, nogil=True)
def control_step(t, y, ytrue, ref, g, centres, zmap, st, p, r, w):
    """One control step of Theorem 1/2 (see adaptive.AdaptiveNNController.step).

    ``y`` = [q, qdot] as measured (what the law sees), ``ytrue`` the plant's (recorded in
    /state); ``ref`` this step's reference row (q_d, qdot_d, qddot_d), ``centres`` the RBF
    centres in the scaled input, ``zmap`` rows (offset, scale) of that scaling, ``r`` its record
    row, ``w`` scratch (:func:`work_size`). Records the step into ``r`` (all but
    tau_applied, which the actuation writes) and returns OK or a torque code."""
    plant = int(g[G_PLANT])
    na = 5 if plant == 0 else 4
    nk = centres.shape[0]
    q, qd, qt, qdt = w[0:2], w[2:4], w[4:6], w[6:8]
    rho, rhod, delta = w[8:10], w[10:12], w[12:14]
    Y = w[22:22 + na]
    phi = w[22 + na:22 + na + nk]
    for i in range(2):
        q[i] = y[i]
        qd[i] = y[2 + i]
    for i in range(2):  # eqs 17, 19, 20
        lam = g[G_LC] if i == 0 else g[G_LN]
        qt[i] = q[i] - ref[i]
        if i == 1 and g[G_WRAP_QN] > 0.5:  # adaptive.wrap_angle
            qt[i] = qt[i] - 2.0 * np.pi * np.floor((qt[i] + np.pi) / (2.0 * np.pi))
        qdt[i] = qd[i] - ref[2 + i]
        rho[i] = ref[2 + i] - lam * qt[i]
        rhod[i] = ref[4 + i] - lam * qdt[i]
        delta[i] = qd[i] - rho[i]
    dc, dn = delta[0], delta[1]
    _regressor(plant, q, qd, rho, rhod, g[G_GMODEL], Y)
    for i in range(na):
        Y[i] *= g[G_YSIGN]
    eta, kappa = st[0], st[1]
    ah = st[2:2 + na]
    anchor = st[2 + na:2 + 2 * na]
    W = st[2 + 2 * na:2 + 2 * na + nk]
    xi = 0.0  # 40c
    if g[G_USE_XI] > 0.5:
        xi = g[G_BETA_M] * np.tanh(g[G_N] * g[G_ETA_R] * g[G_BETA_M] * dc / g[G_RHO])
    tau_c = 0.0  # 40b
    for i in range(na):
        tau_c += Y[i] * ah[i]
    tau_c += -g[G_K1] * dc - xi
    tau_n = 0.0
    if g[G_USE_TAU_N] > 0.5:
        s = _sgn(dc, g)
        if g[G_TAU_N_MAX] > 0.0:  # saturated magnitude (adaptive.tau_n)
            tau_n = -s * min(abs(dn) * (abs(eta) + g[G_K2]), g[G_TAU_N_MAX])
        else:
            tau_n = -s * abs(dn) * abs(eta) - g[G_K2] * s * abs(dn)
    tau = tau_c + tau_n
    chi_hat = 0.0
    use_nn = g[G_USE_NN] > 0.5
    if use_nn:  # eqs 10, 11, 22 on the scaled input s = (z - offset) / scale
        zs = w[22 + na + nk:32 + na + nk]
        for i in range(2):
            zs[i] = qt[i]
            zs[2 + i] = qdt[i]
            zs[4 + i] = ref[i]
            zs[6 + i] = ref[2 + i]
            zs[8 + i] = ref[4 + i]
        for i in range(10):
            zs[i] = (zs[i] - zmap[0, i]) / zmap[1, i]
        for j in range(nk):
            d2 = 0.0
            for i in range(10):
                d2 += (centres[j, i] - zs[i]) ** 2
            phi[j] = np.exp(-d2 / (2.0 * g[G_WIDTH] * g[G_WIDTH]))
            chi_hat += W[j] * phi[j]
    theorem = int(g[G_THEOREM])
    mu = g[G_MU0] * np.exp(-g[G_MU_DECAY] * t)
    # derivatives at the current state
    eta_new = eta  # 40d / 25d, and the eta switches (adaptive.eta_next)
    frozen = g[G_USE_ETA] < 0.5 or (g[G_ETA_DZ] > 0.0 and abs(dn) <= g[G_ETA_DZ])
    if not frozen:
        bracket = -g[G_K3] * dn * dn - abs(dn) * chi_hat
        if theorem == 1 and g[G_USE_ZETA] > 0.5:
            bracket += dn * (-dn * kappa / (abs(dn) + mu))
        leaky = g[G_ETA_LEAK] > 0.0 or g[G_ETA_EMOD] > 0.0
        leak = -g[G_ETA_LEAK] * eta - g[G_ETA_EMOD] * abs(dn) * eta
        pw = 1.0 / (2.0 * g[G_N] + 1.0)
        if g[G_ETA_EXACT] > 0.5:
            m = abs(eta) ** (1.0 - pw) + (1.0 - pw) * bracket * g[G_DT]
            eta_new = np.sign(eta) * max(m, 0.0) ** (1.0 / (1.0 - pw))
            if leaky:
                eta_new += g[G_DT] * leak
        else:
            d_eta = np.sign(eta) * abs(eta) ** pw * bracket
            if leaky:
                d_eta += leak
            eta_new = eta + g[G_DT] * d_eta
    if g[G_ETA_MAX] > 0.0:
        eta_new = min(max(eta_new, -g[G_ETA_MAX]), g[G_ETA_MAX])
    d_kappa = dn * dn / (abs(dn) + mu) if theorem == 1 else 0.0  # 25f
    dt = g[G_DT]
    if g[G_USE_ALPHA] > 0.5:  # 25c / 34
        for i in range(na):
            d = -g[G_GAMMA] * Y[i] * dc
            if theorem == 2:
                d -= g[G_GAMMA_P] * (ah[i] - anchor[i])
            ah[i] += dt * d
    if use_nn:  # 28 / 40e
        proj = int(g[G_PROJ])
        ww = 0.0
        wphi = 0.0
        for j in range(nk):
            ww += W[j] * W[j]
            wphi += W[j] * phi[j]
        apply = False
        if proj != 0 and ww >= g[G_WN] * (1.0 - BALL_RTOL):
            outwards = dn * wphi > 0.0
            apply = outwards if proj == 1 else not outwards
        nrm2 = 0.0
        for j in range(nk):
            d = g[G_UPSILON] * phi[j] * dn
            if theorem == 2:
                d -= g[G_BETA] * g[G_UPSILON] * abs(dn) * W[j]
            if apply:
                d -= dn * wphi * g[G_UPSILON] * W[j] / g[G_WN]
            W[j] += dt * d
            nrm2 += W[j] * W[j]
        if proj == 1 and nrm2 > g[G_WN]:
            sc = np.sqrt(g[G_WN] / nrm2)
            for j in range(nk):
                W[j] *= sc
    st[0] = eta_new
    st[1] = kappa + dt * d_kappa
    # record (layout of runner.layout)
    _record_head(r, t, ytrue, ref, qt, qdt, delta, tau, tau_c, tau_n, xi)
    ww = 0.0
    for j in range(nk):
        ww += W[j] * W[j]
    for i in range(na):
        r[C_ALPHA + i] = ah[i]
    r[C_ALPHA + na] = np.sqrt(ww)
    r[C_ALPHA + 1 + na] = st[0]
    r[C_ALPHA + 2 + na] = st[1]
    _record_tail(r, na, _chi(plant, q, qd, rho, rhod, p), chi_hat, g, p, t)
    return _verdict(tau, g)


# the baselines (control.baselines): law code and gains in ``bg``
LAW_CODE = {"adaptive-nn": 0, "pd": 1, "computed-torque": 2}
BG_LAW, BG_KP, BG_KD = range(3)


@numba.njit(cache=True, nogil=True)
def _bias_terms(plant, q, qd, pn, out):
    """D (4: d00, d01, d10, d11) and h = C qdot + G + K q + F(qdot) (2) of the nominal model,
    for the computed-torque baseline (plants.*.mass_matrix, bias, stiffness, friction)."""
    if plant == 0:
        m1, m2, l1, lc1, lc2, I1, I2, fv1, fv2, c1, c2, g = (pn[0], pn[1], pn[2], pn[3], pn[4],
                                                             pn[5], pn[6], pn[7], pn[8], pn[9],
                                                             pn[10], pn[11])
        a0 = m2 * (l1 * l1 + lc2 * lc2) + m1 * lc1 * lc1 + I1 + I2
        a1 = m2 * lc2 * l1
        a2 = I2 + m2 * lc2 * lc2
        c = np.cos(q[1])
        out[0] = a0 + 2.0 * a1 * c
        out[1] = a1 * c + a2
        out[2] = out[1]
        out[3] = a2
        hh = m2 * lc2 * l1 * np.sin(q[1])
        g12 = m2 * lc2 * g * np.cos(q[0] + q[1])
        out[4] = (-hh * qd[1]) * qd[0] + (-hh * (qd[0] + qd[1])) * qd[1] \
            + (m2 * l1 + m1 * lc1) * g * np.cos(q[0]) + g12 + fv1 * qd[0] + c1 * np.sign(qd[0])
        out[5] = (hh * qd[0]) * qd[0] + g12 + fv2 * qd[1] + c2 * np.sign(qd[1])
    else:
        M, m, l, g, mu, k, c, fv = pn[0], pn[1], pn[2], pn[3], pn[4], pn[5], pn[6], pn[7]
        off = -m * l * np.cos(q[0])
        out[0] = m * l * l
        out[1] = off
        out[2] = off
        out[3] = M + m
        out[4] = -m * g * l * np.sin(q[0]) + k * q[0] + c * qd[0]
        out[5] = (m * l * np.sin(q[0]) * qd[0]) * qd[0] + fv * qd[1] + mu * (M + m) * g * np.sign(qd[1])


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
        tau = -kp * qt[0] - kd * qdt[0]
    else:
        Dh = w[22:28]
        _bias_terms(plant, q, qd, pn, Dh)
        v = ref[4] - kd * qdt[0] - kp * qt[0]
        tau = (Dh[0] - Dh[1] * Dh[2] / Dh[3]) * v + Dh[4] - Dh[1] * Dh[5] / Dh[3]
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
def run_chunk(k0, k1, dt_c, n_sub, mj_step, m_ptr, d_ptr, warnings, bad_qacc, qpos, qvel, qadr,
              vadr, ctrl, act, qfrc, ref, g, centres, zmap, st, p, rec, w, pert, pg, mbuf, tbuf, lag, bg,
              pn):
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
