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

import numba
import numpy as np

from umsnn_mj.control.adaptive import BALL_RTOL, ControllerConfig

(G_THEOREM, G_LC, G_LN, G_K1, G_K2, G_K3, G_GAMMA_P, G_GAMMA, G_BETA_M, G_RHO, G_ETA_R,
 G_UPSILON, G_BETA, G_N, G_TANH, G_EPS, G_MU0, G_MU_DECAY, G_WN, G_PROJ, G_WIDTH, G_YSIGN,
 G_GMODEL, G_USE_ALPHA, G_USE_NN, G_USE_TAU_N, G_USE_ETA, G_USE_XI, G_USE_ZETA, G_DT, G_PLANT,
 G_TAU_MAX, G_DIST, G_STATE_MAX) = range(34)
N_GAINS = 34
PROJ = {"off": 0, "proof": 1, "printed": 2}

# status codes returned by control_step
OK, NONFINITE_TAU, TAU_BOUND, NONFINITE_STATE, STATE_BOUND = 0, 1, 2, 3, 4


def pack_gains(c: ControllerConfig, *, dt: float, plant: str, tau_max: float, disturbance: bool,
               state_max: float):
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
    g[G_DT], g[G_PLANT], g[G_TAU_MAX], g[G_DIST] = dt, (0 if plant == "manipulator" else 1), tau_max, disturbance
    g[G_STATE_MAX] = state_max
    return g


def pack_plant(plant: str, p) -> np.ndarray:
    """True parameters, for chi (diagnosis) and tau_d only; the law never reads them."""
    if plant == "manipulator":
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


def work_size(n_alpha: int, n_nodes: int) -> int:
    """Length of the scratch array control_step works in (no allocation per step)."""
    return 24 + n_alpha + n_nodes


@numba.njit(cache=True, nogil=True)
def control_step(k, t, qpos, qvel, qadr, vadr, ctrl, act, qfrc, ref, g, centres, zmap, st, p, r, w):
    """One control step of Theorem 1/2 (see adaptive.AdaptiveNNController.step).

    ``ref`` is this step's reference row (q_d, qdot_d, qddot_d), ``centres`` the RBF centres
    in the scaled input, ``zmap`` rows (offset, scale) of that scaling, ``r`` the record row,
    ``w`` scratch (:func:`work_size`). Returns a state code (the state left by the
    previous physics steps) without recording, else records the step into ``r`` and
    returns OK or a torque code."""
    if k > 0:
        code = check_state(qpos, qvel, qadr, vadr, g[G_STATE_MAX])
        if code != OK:
            return code
    plant = int(g[G_PLANT])
    na = 5 if plant == 0 else 4
    nk = centres.shape[0]
    q, qd, qt, qdt = w[0:2], w[2:4], w[4:6], w[6:8]
    rho, rhod, delta = w[8:10], w[10:12], w[12:14]
    Y = w[14:14 + na]
    phi = w[14 + na:14 + na + nk]
    for i in range(2):
        q[i] = qpos[qadr[i]]
        qd[i] = qvel[vadr[i]]
    for i in range(2):  # eqs 17, 19, 20
        lam = g[G_LC] if i == 0 else g[G_LN]
        qt[i] = q[i] - ref[i]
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
        tau_n = -s * abs(dn) * abs(eta) - g[G_K2] * s * abs(dn)
    tau = tau_c + tau_n
    chi_hat = 0.0
    use_nn = g[G_USE_NN] > 0.5
    if use_nn:  # eqs 10, 11, 22 on the scaled input s = (z - offset) / scale
        zs = w[14 + na + nk:24 + na + nk]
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
    d_eta = 0.0
    if g[G_USE_ETA] > 0.5:  # 40d / 25d
        bracket = -g[G_K3] * dn * dn - abs(dn) * chi_hat
        if theorem == 1 and g[G_USE_ZETA] > 0.5:
            bracket += dn * (-dn * kappa / (abs(dn) + mu))
        d_eta = np.sign(eta) * abs(eta) ** (1.0 / (2.0 * g[G_N] + 1.0)) * bracket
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
    st[0] = eta + dt * d_eta
    st[1] = kappa + dt * d_kappa
    # disturbance (the runner's part): tau_d on the left of eq 50/52 -> qfrc_applied = -tau_d
    td0 = 0.0
    td1 = 0.0
    if g[G_DIST] > 0.5:
        s = np.sin(p[-1] * t)
        td0 = p[-3] * s
        td1 = p[-2] * s
    # record (layout of runner.layout)
    r[0] = t
    r[1], r[2], r[3], r[4] = q[0], q[1], qd[0], qd[1]
    for i in range(6):
        r[5 + i] = ref[i]
    r[11], r[12], r[13], r[14], r[15], r[16] = qt[0], qt[1], qdt[0], qdt[1], delta[0], delta[1]
    r[17], r[18], r[19], r[20] = tau, tau_c, tau_n, xi
    ww = 0.0
    for j in range(nk):
        ww += W[j] * W[j]
    for i in range(na):
        r[21 + i] = ah[i]
    r[21 + na] = np.sqrt(ww)
    r[22 + na] = st[0]
    r[23 + na] = st[1]
    r[24 + na] = _chi(plant, q, qd, rho, rhod, p)
    r[25 + na] = chi_hat
    r[26 + na] = td0
    r[27 + na] = td1
    if not np.isfinite(tau):
        return NONFINITE_TAU
    if abs(tau) > g[G_TAU_MAX]:
        return TAU_BOUND
    ctrl[act] = tau
    qfrc[vadr[0]] = -td0
    qfrc[vadr[1]] = -td1
    return OK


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
def run_chunk(k0, k1, dt_c, n_sub, mj_step, m_ptr, d_ptr, warnings, bad_qacc, qpos, qvel, qadr,
              vadr, ctrl, act, qfrc, ref, g, centres, zmap, st, p, rec, w):
    """Control steps k0 .. k1-1 with their physics, all compiled, without the GIL (a log
    writer thread runs meanwhile). ``ref`` and ``rec`` hold this chunk's rows (row j is
    step k0 + j). Returns (k, code): code OK and k = k1 when the chunk ran through; else
    the step count done so far and why it stopped (a torque code after recording step
    k-1, a state or BAD_QACC code after its physics)."""
    for k in range(k0, k1):
        j = k - k0
        code = control_step(k, k * dt_c, qpos, qvel, qadr, vadr, ctrl, act, qfrc, ref[j], g, centres,
                            zmap, st, p, rec[j], w)
        if code == NONFINITE_STATE or code == STATE_BOUND:
            return k, code
        if code != OK:
            return k + 1, code
        for _ in range(n_sub):
            mj_step(m_ptr, d_ptr)
        if warnings[bad_qacc] > 0:
            return k + 1, BAD_QACC
    return k1, OK
