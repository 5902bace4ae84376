"""The paper's law, each equation written once, in a form numba compiles.

Both the readable controller (:class:`umsnn_mj.control.adaptive.AdaptiveNNController`, one
method per equation: read that first) and the compiled loop
(:func:`umsnn_mj.control.fast.control_step`) call these functions, so the two paths compute
the same numbers, bit for bit. The law's gains and switches are one flat array ``g``
(:func:`pack_gains` of a :class:`~umsnn_mj.control.adaptive.ControllerConfig`; the indices
``G_*`` below); m = 1 and n - m = 1, so delta_c, delta_n and tau are scalars.
"""

from __future__ import annotations

import numba
import numpy as np

from umsnn_mj.plants import manipulator as _arm
from umsnn_mj.plants import vibro_cart as _cart

(
    G_THEOREM,
    G_LC,
    G_LN,
    G_K1,
    G_K2,
    G_K3,
    G_GAMMA_P,
    G_GAMMA,
    G_BETA_M,
    G_RHO,
    G_ETA_R,
    G_UPSILON,
    G_BETA,
    G_N,
    G_TANH,
    G_EPS,
    G_MU0,
    G_MU_DECAY,
    G_WN,
    G_PROJ,
    G_WIDTH,
    G_YSIGN,
    G_GMODEL,
    G_USE_ALPHA,
    G_USE_NN,
    G_USE_TAU_N,
    G_USE_ETA,
    G_USE_XI,
    G_USE_ZETA,
    G_DT,
    G_PLANT,
    G_TAU_MAX,
    G_DIST,
    G_STATE_MAX,
    G_TAU_N_MAX,
    G_ETA_EXACT,
    G_ETA_LEAK,
    G_ETA_EMOD,
    G_ETA_MAX,
    G_ETA_DZ,
    G_WRAP_QN,
) = range(41)
N_GAINS = 41
PROJ = {"off": 0, "proof": 1, "printed": 2}
BALL_RTOL = 1e-9  # relative tolerance of "tr(W^T W) = W_N" in the projection's case test


def pack_gains(c) -> np.ndarray:
    """The law's entries of ``g`` from a ControllerConfig (the loop's: fast.pack_loop)."""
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


@numba.njit(cache=True, nogil=True)
def wrap(x):
    """x - 2 pi floor((x + pi) / (2 pi)), in [-pi, pi)."""
    return x - 2.0 * np.pi * np.floor((x + np.pi) / (2.0 * np.pi))


@numba.njit(cache=True, nogil=True)
def filtered_errors(g, q, qd, ref, qt, qdt, rho, rhod, delta):
    """Eqs (17), (19), (20) into qt, qdt, rho, rhod, delta; ``ref`` = [q_d, qdot_d, qddot_d]:
    q_tilde = q - q_d (the passive one wrapped with wrap_qn), rho = qdot_d - Lambda q_tilde,
    rho_dot = qddot_d - Lambda qdot_tilde, delta = qdot - rho."""
    for i in range(2):
        lam = g[G_LC] if i == 0 else g[G_LN]
        qt[i] = q[i] - ref[i]
        if i == 1 and g[G_WRAP_QN] > 0.5:
            qt[i] = wrap(qt[i])
        qdt[i] = qd[i] - ref[2 + i]
        rho[i] = ref[2 + i] - lam * qt[i]
        rhod[i] = ref[4 + i] - lam * qdt[i]
        delta[i] = qd[i] - rho[i]


@numba.njit(cache=True, nogil=True)
def regressor(plant, q, qd, rho, rhod, gm, ysign, Y):
    """The plant's collocated regressor Y_c (eq 22), times regressor_sign, into Y."""
    if plant == 0:
        _arm.regressor_c_into(q, qd, rho, rhod, gm, Y)
    else:
        _cart.regressor_c_into(q, qd, rho, rhod, gm, Y)
    for i in range(Y.shape[0]):
        Y[i] *= ysign


@numba.njit(cache=True, nogil=True)
def sgn(g, x):
    """sgn() of 25b/40b, or its boundary layer tanh(x / sign_eps)."""
    if g[G_TANH] > 0.5:
        return np.tanh(x / g[G_EPS])
    return np.sign(x)


@numba.njit(cache=True, nogil=True)
def xi(g, dc):
    """Eq (40c): xi = beta_m tanh(n eta_r beta_m delta_c / rho) (0 with use_xi off)."""
    if g[G_USE_XI] > 0.5:
        return g[G_BETA_M] * np.tanh(g[G_N] * g[G_ETA_R] * g[G_BETA_M] * dc / g[G_RHO])
    return 0.0


@numba.njit(cache=True, nogil=True)
def tau_c(g, Y, ah, dc, x):
    """Eq (40b): tau_c = Y_c alpha_hat - K1 delta_c - xi."""
    s = 0.0
    for i in range(Y.shape[0]):
        s += Y[i] * ah[i]
    return s + (-g[G_K1] * dc - x)


@numba.njit(cache=True, nogil=True)
def tau_n(g, dc, dn, eta):
    """Eq (40b): tau_n = -sgn(delta_c)|delta_n||eta| - K2 sgn(delta_c)|delta_n|; with
    tau_n_max > 0 the magnitude saturated: -sgn(delta_c) min(|delta_n|(|eta| + K2), tau_n_max)."""
    if g[G_USE_TAU_N] < 0.5:
        return 0.0
    s = sgn(g, dc)
    if g[G_TAU_N_MAX] > 0.0:
        return -s * min(abs(dn) * (abs(eta) + g[G_K2]), g[G_TAU_N_MAX])
    return -s * abs(dn) * abs(eta) - g[G_K2] * s * abs(dn)


@numba.njit(cache=True, nogil=True)
def rbf(g, qt, qdt, ref, centres, zmap, W, zs, phi):
    """Eqs (22), (10), (11): the basis phi (into ``phi``) of the scaled input
    s = (z - offset) / scale, z = [q_tilde, qdot_tilde, q_d, qdot_d, qddot_d], and the estimate
    chi_hat = W_hat^T phi (returned)."""
    for i in range(2):
        zs[i] = qt[i]
        zs[2 + i] = qdt[i]
        zs[4 + i] = ref[i]
        zs[6 + i] = ref[2 + i]
        zs[8 + i] = ref[4 + i]
    for i in range(10):
        zs[i] = (zs[i] - zmap[0, i]) / zmap[1, i]
    chi_hat = 0.0
    for j in range(centres.shape[0]):
        d2 = 0.0
        for i in range(10):
            d2 += (centres[j, i] - zs[i]) ** 2
        phi[j] = np.exp(-d2 / (2.0 * g[G_WIDTH] * g[G_WIDTH]))
        chi_hat += W[j] * phi[j]
    return chi_hat


@numba.njit(cache=True, nogil=True)
def mu(g, t):
    """mu(t) = mu0 exp(-mu_decay t), finite integral (Theorem 1, eqs 25e, 25f)."""
    return g[G_MU0] * np.exp(-g[G_MU_DECAY] * t)


@numba.njit(cache=True, nogil=True)
def zeta(g, dn, kappa, t):
    """Eq (25e): zeta = -delta_n kappa / (|delta_n| + mu)."""
    return -dn * kappa / (abs(dn) + mu(g, t))


@numba.njit(cache=True, nogil=True)
def eta_bracket(g, dn, chi_hat, kappa, t):
    """The bracket of eq (40d), or of (25d) with delta_n zeta (Theorem 1)."""
    b = -g[G_K3] * dn * dn - abs(dn) * chi_hat
    if int(g[G_THEOREM]) == 1 and g[G_USE_ZETA] > 0.5:
        b += dn * zeta(g, dn, kappa, t)
    return b


@numba.njit(cache=True, nogil=True)
def eta_frozen(g, dn):
    """eta does not move: use_eta off, or inside the dead zone |delta_n| <= eta_deadzone."""
    return g[G_USE_ETA] < 0.5 or (g[G_ETA_DZ] > 0.0 and abs(dn) <= g[G_ETA_DZ])


@numba.njit(cache=True, nogil=True)
def eta_leakage(g, eta, dn):
    """-eta_leak eta - eta_emod |delta_n| eta (sigma- and e-modification)."""
    return -g[G_ETA_LEAK] * eta - g[G_ETA_EMOD] * abs(dn) * eta


@numba.njit(cache=True, nogil=True)
def eta_dot(g, eta, dn, chi_hat, kappa, t):
    """Eq (40d) (or 25d): eta^(1/(2n+1)) times the bracket (the real odd root), plus the
    leakage terms when switched on; 0 when frozen."""
    if eta_frozen(g, dn):
        return 0.0
    d = np.sign(eta) * abs(eta) ** (1.0 / (2.0 * g[G_N] + 1.0)) * eta_bracket(g, dn, chi_hat, kappa, t)
    if g[G_ETA_LEAK] > 0.0 or g[G_ETA_EMOD] > 0.0:
        d += eta_leakage(g, eta, dn)
    return d


@numba.njit(cache=True, nogil=True)
def eta_next(g, eta, dn, chi_hat, kappa, t):
    """eta after one control period: Euler on eta_dot, or (eta_step exact) the fractional part
    of 40d integrated exactly with the bracket b held over the step,
    |eta|+ = max(0, |eta|^(1-p) + (1-p) b dt)^(1/(1-p)), p = 1/(2n+1), the leakage by Euler;
    then the clip to |eta| <= eta_max when on."""
    dt = g[G_DT]
    if eta_frozen(g, dn):
        new = eta
    elif g[G_ETA_EXACT] > 0.5:
        pw = 1.0 / (2.0 * g[G_N] + 1.0)
        m = abs(eta) ** (1.0 - pw) + (1.0 - pw) * eta_bracket(g, dn, chi_hat, kappa, t) * dt
        new = np.sign(eta) * max(m, 0.0) ** (1.0 / (1.0 - pw))
        if g[G_ETA_LEAK] > 0.0 or g[G_ETA_EMOD] > 0.0:
            new += dt * eta_leakage(g, eta, dn)
    else:
        new = eta + dt * eta_dot(g, eta, dn, chi_hat, kappa, t)
    if g[G_ETA_MAX] > 0.0:
        new = min(max(new, -g[G_ETA_MAX]), g[G_ETA_MAX])
    return new


@numba.njit(cache=True, nogil=True)
def kappa_dot(g, dn, t):
    """Eq (25f): kappa_dot = delta_n^2 / (|delta_n| + mu) (Theorem 1; 0 for Theorem 2)."""
    if int(g[G_THEOREM]) == 1:
        return dn * dn / (abs(dn) + mu(g, t))
    return 0.0


@numba.njit(cache=True, nogil=True)
def alpha_dot(g, ah, anchor, Y, dc, d):
    """Eq (25c) (Theorem 1) or eq (34) with leakage to alpha_hat(0) (Theorem 2), into d:
    alpha_hat_dot = -Gamma Y_c delta_c [- Gamma' (alpha_hat - alpha_hat(0))]; 0 when off."""
    for i in range(ah.shape[0]):
        if g[G_USE_ALPHA] < 0.5:
            d[i] = 0.0
            continue
        d[i] = -g[G_GAMMA] * Y[i] * dc
        if int(g[G_THEOREM]) == 2:
            d[i] -= g[G_GAMMA_P] * (ah[i] - anchor[i])


@numba.njit(cache=True, nogil=True)
def alpha_step(g, ah, anchor, Y, dc, d):
    """One Euler step of :func:`alpha_dot` (``d`` scratch of alpha's size)."""
    if g[G_USE_ALPHA] < 0.5:
        return
    alpha_dot(g, ah, anchor, Y, dc, d)
    for i in range(ah.shape[0]):
        ah[i] += g[G_DT] * d[i]


@numba.njit(cache=True, nogil=True)
def w_dot(g, W, phi, dn, d):
    """Eq (28) (Theorem 1) or (40e) (Theorem 2, with -beta Upsilon |delta_n| W_hat) into d,
    with the chosen projection labels: "proof" applies the projection term when W_hat is on the
    ball tr(W^T W) = W_N (within BALL_RTOL) and the step points outwards (delta_n W^T phi > 0),
    "printed" when it points inwards (the print's labels), "off" never."""
    nk = W.shape[0]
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
    for j in range(nk):
        d[j] = g[G_UPSILON] * phi[j] * dn
        if int(g[G_THEOREM]) == 2:
            d[j] -= g[G_BETA] * g[G_UPSILON] * abs(dn) * W[j]
        if apply:
            d[j] -= dn * wphi * g[G_UPSILON] * W[j] / g[G_WN]


@numba.njit(cache=True, nogil=True)
def w_step(g, W, phi, dn, d):
    """One Euler step of :func:`w_dot` (``d`` scratch of W's size); in the "proof" mode W_hat is
    then rescaled onto the ball tr(W^T W) <= W_N (a discrete step never lands on it exactly)."""
    w_dot(g, W, phi, dn, d)
    w_apply(g, W, d)


@numba.njit(cache=True, nogil=True)
def w_apply(g, W, d):
    """W_hat += dt d, then (projection "proof") W_hat rescaled onto the ball tr(W^T W) <= W_N."""
    nk = W.shape[0]
    nrm2 = 0.0
    for j in range(nk):
        W[j] += g[G_DT] * d[j]
        nrm2 += W[j] * W[j]
    if int(g[G_PROJ]) == 1 and nrm2 > g[G_WN]:
        sc = np.sqrt(g[G_WN] / nrm2)
        for j in range(nk):
            W[j] *= sc


@numba.njit(cache=True, nogil=True)
def w_norm(W):
    """sqrt(tr(W_hat^T W_hat)), the logged size of the weights."""
    ww = 0.0
    for j in range(W.shape[0]):
        ww += W[j] * W[j]
    return np.sqrt(ww)


@numba.njit(cache=True, nogil=True)
def law_step(t, y, ref, g, centres, zmap, st, w, out):
    """One control step of Theorem 1/2 on what the law measures ``y`` = [q, qdot]: the torque
    and the state update. ``st`` = [eta, kappa, alpha_hat (p), alpha_hat(0) (p), W_hat (k)] is
    advanced in place; ``w`` is scratch; ``out`` receives [tau, tau_c, tau_n, xi, chi_hat,
    q_tilde (2), qdot_tilde (2), delta (2), rho (2), rho_dot (2)] (17 values)."""
    plant = int(g[G_PLANT])
    na = 5 if plant == 0 else 4
    nk = centres.shape[0]
    q, qd, qt, qdt = w[0:2], w[2:4], w[4:6], w[6:8]
    rho, rhod, delta = w[8:10], w[10:12], w[12:14]
    Y = w[22 : 22 + na]
    phi = w[22 + na : 22 + na + nk]
    zs = w[22 + na + nk : 32 + na + nk]
    dw = w[49 + na + nk : 49 + 2 * na + 2 * nk]  # the derivatives of alpha_hat, then of W_hat
    for i in range(2):
        q[i] = y[i]
        qd[i] = y[2 + i]
    filtered_errors(g, q, qd, ref, qt, qdt, rho, rhod, delta)
    dc, dn = delta[0], delta[1]
    regressor(plant, q, qd, rho, rhod, g[G_GMODEL], g[G_YSIGN], Y)
    eta, kappa = st[0], st[1]
    ah = st[2 : 2 + na]
    anchor = st[2 + na : 2 + 2 * na]
    W = st[2 + 2 * na : 2 + 2 * na + nk]
    x = xi(g, dc)
    tc = tau_c(g, Y, ah, dc, x)
    tn = tau_n(g, dc, dn, eta)
    use_nn = g[G_USE_NN] > 0.5
    chi_hat = rbf(g, qt, qdt, ref, centres, zmap, W, zs, phi) if use_nn else 0.0
    # derivatives at the current state, then one step
    eta_new = eta_next(g, eta, dn, chi_hat, kappa, t)
    d_kappa = kappa_dot(g, dn, t)
    alpha_step(g, ah, anchor, Y, dc, dw[0:na])
    if use_nn:
        w_step(g, W, phi, dn, dw[na : na + nk])
    st[0] = eta_new
    st[1] = kappa + g[G_DT] * d_kappa
    out[0], out[1], out[2], out[3], out[4] = tc + tn, tc, tn, x, chi_hat
    for i in range(2):
        out[5 + i], out[7 + i], out[9 + i], out[11 + i], out[13 + i] = qt[i], qdt[i], delta[i], rho[i], rhod[i]


# --- the baselines (control.baselines), written once too ----------------------------------------


@numba.njit(cache=True, nogil=True)
def pd_torque(kp, kd, qt0, qdt0):
    """PD on the driven joint: tau = -kp q_tilde_c - kd qdot_tilde_c."""
    return -kp * qt0 - kd * qdt0


@numba.njit(cache=True, nogil=True)
def _terms(plant, q, qd, pn, out):
    if plant == 0:
        _arm.terms(q, qd, pn, out)
    else:
        _cart.terms(q, qd, pn, out)


@numba.njit(cache=True, nogil=True)
def ct_torque(plant, q, qd, qt0, qdt0, qddot_d0, kp, kd, stick_speed, pn, w):
    """Collocated partial feedback linearisation on the nominal model (Spong): with
    v = qddot_d,c - kd qdot_tilde_c - kp q_tilde_c, the passive row
    D_nc v + D_nn qddot_n + h_n = 0 eliminated:
        tau = D_cc v + D_cn qddot_n + h_c,   qddot_n = -(D_nc v + h_n) / D_nn.
    ``stick_speed`` > 0 makes it stick/slip-aware: while |qdot_n| <= stick_speed the passive
    joint is at rest, and its Coulomb friction holds it as long as the force it must hold,
    hold = D_nc v + h_n (h_n without its Coulomb term), is within the Coulomb bound F_c: then
    qddot_n = 0 (tau = D_cc v + h_c); beyond it the joint breaks away against the friction,
    qddot_n = -(hold - F_c sgn(hold)) / D_nn. ``w`` is scratch of 8."""
    D = w[0:6]
    v = qddot_d0 - kd * qdt0 - kp * qt0
    if stick_speed > 0.0 and abs(qd[1]) <= stick_speed:
        rest = w[6:8]
        rest[0] = qd[0]
        rest[1] = 0.0  # sgn(0) = 0: h without the passive Coulomb term
        _terms(plant, q, rest, pn, D)
        hold = D[2] * v + D[5]
        fc = _arm.coulomb_passive(pn) if plant == 0 else _cart.coulomb_passive(pn)
        if abs(hold) <= fc:
            return D[0] * v + D[4]
        qdd_n = -(hold - fc * np.sign(hold)) / D[3]
        return D[0] * v + D[1] * qdd_n + D[4]
    _terms(plant, q, qd, pn, D)
    return (D[0] - D[1] * D[2] / D[3]) * v + D[4] - D[1] * D[5] / D[3]


def work_size(n_alpha: int, n_nodes: int) -> int:
    """Length of the scratch array law_step (and the compiled loop's record of it) works in."""
    return 49 + 2 * (n_alpha + n_nodes)
