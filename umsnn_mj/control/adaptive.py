"""The paper's adaptive NN law, Theorem 1 (eqs 25a-25f, 28) and Theorem 2 (eqs 40a-40e, 34).

This is the plain, readable implementation: one method per equation, read it
beside Sec. 3 of the paper. For our plants m = 1 (one actuator) and n - m = 1,
so delta_c, delta_n, tau are scalars and ||.|| is |.|.

Filtered errors (eqs 17, 19, 20):
    q_tilde = q - q_d
    rho     = qdot_d - Lambda q_tilde,          rho_dot = qddot_d - Lambda qdot_tilde
    delta   = qdot - rho = qdot_tilde + Lambda q_tilde
Control (40a, 40b; 25a, 25b are the same):
    tau   = tau_c + tau_n
    tau_c = Y_c alpha_hat - K1 delta_c - xi
    tau_n = -sgn(delta_c) |delta_n| |eta| - K2 sgn(delta_c) |delta_n|
Robust compensator (40c):  xi = beta_m tanh(n eta_r beta_m delta_c / rho)
Auxiliary variable (40d):  eta_dot = eta^(1/(2n+1)) (-K3 |delta_n|^2 - |delta_n| W_hat^T phi [+ delta_n zeta])
    (the bracketed term is Theorem 1's eq 25d, with zeta, kappa of eqs 25e, 25f)
Parameter adaptation:  Theorem 1 (25c): alpha_hat_dot = -Gamma Y_c delta_c
                       Theorem 2 (34):  alpha_tilde_dot = -Gamma' alpha_tilde - Gamma Y_c delta_c
NN weights: Theorem 1 (28), Theorem 2 (40e, with the extra -beta Upsilon |delta_n| W_hat).

Choices the paper leaves open (each a ControllerConfig field, defaults documented there):
  * sgn() as printed or a tanh boundary layer (``sign``, ``sign_eps``);
  * n in 1/(2n+1) and in 40c (``n``, default 2 = the number of DOF, the paper's n);
    the real odd root is taken for negative eta, and eta(0) = ``eta0`` != 0 since
    eta = 0 is a fixed point of 40d;
  * mu(t) = mu0 exp(-mu_decay t), whose integral mu0/mu_decay is finite (Theorem 1);
  * eq (34) is written with the unknown true alpha (alpha_tilde = alpha_hat - alpha).
    Without it we realise -Gamma' alpha_tilde as a leakage towards the anchor
    alpha_hat(0): alpha_hat_dot = -Gamma' (alpha_hat - alpha_hat(0)) - Gamma Y_c delta_c
    (sigma-modification): the controller never sees the true parameters;
  * the projection's case labels in eqs (28)/(40e) contradict the proof of
    Corollary 1: the printed law subtracts the projection term when
    delta_n W_hat^T phi <= 0 (pushing inwards), the proof when it is > 0
    (pushing outwards, which is what keeps tr(W^T W) <= W_N). Default
    ``projection="proof"``; ``"printed"`` follows the print; ``"off"`` drops it.
    On a discrete step the ball's surface is never hit exactly, so the "proof"
    mode applies the term when tr(W^T W) >= W_N (1 - BALL_RTOL) and rescales W_hat
    back onto the ball after each step (a W_hat just rescaled counts as on the ball,
    whatever the rounding of tr(W^T W); without the tolerance the branch taken after a
    rescale depended on the order of a floating-point sum);
  * W_N, alpha_hat(0), eta(0), the RBF layout are not given (see ControllerConfig and
    :mod:`umsnn_mj.control.rbf`: diagonal or random centres, optional per-dimension scaling of z).
States are integrated with explicit Euler at the control period. Each equation is written once,
in :mod:`umsnn_mj.control.equations` (compiled; the fast loop calls the same functions).

Deviations from the printed law for long runs, each a switch, all off by default
(off = the law above, bit for bit). The printed law diverges at 340 s on the default arm: q2
follows its zero dynamics away from q2d, |delta_n| grows, and (a) the Euler step of the
finite-time law 40d overshoots eta = 0 every step, a 2-cycle of amplitude
(K3 dt delta_n^2 / 2)^(5/4); (b) the boundary-layer gain of tau_n,
|delta_n| (|eta| + K2) / sign_eps, passes the sampled loop's limit (about 2 M_eff / dt).
  * ``tau_n_max`` > 0, saturation of tau_n (40b'):
        tau_n = -sgn(delta_c) min(|delta_n| (|eta| + K2), tau_n_max)
  * ``eta_step = "exact"``: 40d integrated exactly over a step with its bracket b held:
        d|eta|^(1-p)/dt = (1-p) b, p = 1/(2n+1), so |eta|+ = max(0, |eta|^(1-p) + (1-p) b dt)^(1/(1-p)),
        sign(eta) kept (eta = 0 is reached in finite time and stays, as in continuous time);
  * ``eta_leak`` = sigma > 0, sigma-modification:  eta_dot = (40d) - sigma eta;
  * ``eta_emod`` = sigma_e > 0, e-modification:    eta_dot = (40d) - sigma_e |delta_n| eta;
  * ``eta_max`` > 0, projection onto |eta| <= eta_max (a clip after each step);
  * ``eta_deadzone`` = d > 0, dead zone:           eta_dot = 0 while |delta_n| <= d;
  * ``wrap_qn``: the passive joint's angle error taken on the circle (a revolute joint only),
        q_tilde_n = q_n - q_nd - 2 pi floor((q_n - q_nd + pi) / (2 pi))  in [-pi, pi),
    so that a link that has slipped whole turns against q_nd is not an error of 2 pi k rad; it
    bounds Lambda_n q_tilde_n, which enters rho_n, delta_n and, through rho_n and rho_n_dot, the
    collocated regressor Y_c (eq 22).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from umsnn_mj.control import equations as eq
from umsnn_mj.control import rbf
from umsnn_mj.control.equations import BALL_RTOL  # noqa: F401  (re-exported)
from umsnn_mj.errors import ConfigError

Z10 = tuple[float, float, float, float, float, float, float, float, float, float]  # one per z entry


MAX_NODES = 100_000  # RBF nodes at most (about 10 MB of state; each step costs O(n_nodes))


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and switches of the adaptive NN law. Defaults: the paper's manipulator gains."""

    theorem: int = 2  # 1: eqs 25a-25f + 28; 2: eqs 40a-40e + 34
    Lambda: tuple[float, float] = (12.0, 30.0)  # 1/s, filter bandwidths [Lambda_c, Lambda_n] (eq 19)
    K1: float = 2.0  # collocated feedback gain (40b)
    K2: float = 5.0  # coupling gain in tau_n (40b)
    K3: float = 20.0  # eta gain (40d)
    Gamma_p: float = 8.0  # Gamma', parameter leakage rate (34), 1/s
    Gamma: float = 4.0  # parameter adaptation gain (25c, 34)
    beta_m: float = 20.0  # bound on the matched disturbance (39, 40c)
    rho: float = 0.5  # robust compensator precision (39, 40c)
    eta_r: float = 0.2785  # tanh constant (40c)
    Upsilon: float = 0.005  # NN adaptation gain (28, 40e)
    beta: float = 0.1  # NN weight leakage (40e)
    n: int = 2  # the "n" of 1/(2n+1) (40d) and of n*eta_r (40c): the number of DOF
    sign: Literal["sgn", "tanh"] = "sgn"  # sgn() as printed, or tanh(x / sign_eps)
    sign_eps: float = 0.05  # boundary-layer width for sign="tanh" (units of delta)
    eta0: float = 0.5  # eta(0); 0 is a fixed point of 40d
    kappa0: float = 0.0  # kappa(0) (Theorem 1)
    mu0: float = 0.1  # mu(t) = mu0 exp(-mu_decay t) (25e, 25f)
    mu_decay: float = 0.1  # 1/s
    W_N: float = 10.0  # bound on tr(W_hat^T W_hat) (28, 40e)
    projection: Literal["proof", "printed", "off"] = "proof"  # labels of eq 28/40e: the proof's, as printed, none
    n_nodes: int = 11  # RBF nodes k
    rbf_span: float = 2.0  # centres on the diagonal, c_i in [-span, span]
    rbf_width: float = 3.0  # common width b of eq (10), in units of the scaled input s
    rbf_layout: Literal["diagonal", "random"] = "diagonal"  # centres on the diagonal, or uniform in the cube
    rbf_seed: int = 0  # seed of the "random" layout's centres (np.random.default_rng)
    # per-dimension scaling of z (eq 22 order): the basis sees s = (z - rbf_offset) / rbf_scale
    rbf_offset: Z10 = (0.0,) * 10  # units of each z entry (rad, rad/s, rad/s^2)
    rbf_scale: Z10 = (1.0,) * 10  # same units; > 0
    alpha_hat0: Literal["zero", "nominal"] = "zero"  # alpha_hat(0): zeros or the nominal model's alpha
    regressor_sign: int = 1  # +1: Y_c derived from eq 22; -1: with the printed overall minus
    g_model: float = 0.0  # m/s^2, in-plane gravity the regressor assumes (structure, not a parameter)
    use_alpha_adapt: bool = True  # False: alpha_hat stays alpha_hat(0)
    use_nn: bool = True  # False: W_hat^T phi = 0, no weight adaptation
    use_tau_n: bool = True  # False: tau_n = 0
    use_eta: bool = True  # False: eta frozen at eta(0)
    use_xi: bool = True  # False: xi = 0 (Case 1 of the proof)
    use_zeta: bool = True  # Theorem 1 only: False drops delta_n zeta from 25d
    # robustness switches (module docstring; 0 / "euler" = the printed law)
    tau_n_max: float = 0.0  # N m, > 0: tau_n = -sgn(delta_c) min(|delta_n|(|eta| + K2), tau_n_max)
    eta_step: Literal["euler", "exact"] = "euler"  # "exact": 40d's fractional power integrated exactly
    eta_leak: float = 0.0  # 1/s, sigma-modification: eta_dot = (40d) - eta_leak eta
    eta_emod: float = 0.0  # s/rad, e-modification: eta_dot = (40d) - eta_emod |delta_n| eta
    eta_max: float = 0.0  # > 0: |eta| <= eta_max (clip after each step)
    eta_deadzone: float = 0.0  # rad/s, > 0: eta_dot = 0 while |delta_n| <= eta_deadzone
    wrap_qn: bool = False  # passive joint revolute: q_tilde_n wrapped to [-pi, pi) (eq 17 on the circle)

    def __post_init__(self) -> None:
        if self.theorem not in (1, 2):
            raise ConfigError(f"controller.theorem = {self.theorem!r}: allowed 1, 2")
        if len(self.Lambda) != 2 or not all(np.isfinite(x) and x > 0 for x in self.Lambda):
            raise ConfigError(f"controller.Lambda = {self.Lambda!r}: two positive numbers")
        for name in ("K1", "K2", "K3", "Gamma", "rho", "eta_r", "Upsilon", "W_N", "rbf_width", "sign_eps", "mu0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"controller.{name} = {v!r}: must be a finite number > 0")
        for name in (
            "Gamma_p",
            "beta_m",
            "beta",
            "mu_decay",
            "kappa0",
            "rbf_span",
            "tau_n_max",
            "eta_leak",
            "eta_emod",
            "eta_max",
            "eta_deadzone",
        ):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"controller.{name} = {v!r}: must be a finite number >= 0")
        if not np.isfinite(self.eta0) or not np.isfinite(self.g_model):
            raise ConfigError("controller.eta0 and controller.g_model must be finite")
        if self.n < 1:
            raise ConfigError(f"controller.n = {self.n!r}: must be an integer >= 1")
        if not 1 <= self.n_nodes <= MAX_NODES:  # memory and step time grow with it
            raise ConfigError(f"controller.n_nodes = {self.n_nodes!r}: must be in [1, {MAX_NODES}]")
        if self.rbf_layout not in rbf.LAYOUTS:
            raise ConfigError(f"controller.rbf_layout = {self.rbf_layout!r}: allowed {', '.join(rbf.LAYOUTS)}")
        if len(self.rbf_offset) != rbf.Z_DIM or not all(np.isfinite(x) for x in self.rbf_offset):
            raise ConfigError(f"controller.rbf_offset = {self.rbf_offset!r}: {rbf.Z_DIM} finite numbers")
        if len(self.rbf_scale) != rbf.Z_DIM or not all(np.isfinite(x) and x > 0 for x in self.rbf_scale):
            raise ConfigError(f"controller.rbf_scale = {self.rbf_scale!r}: {rbf.Z_DIM} finite numbers > 0")
        if self.sign not in ("sgn", "tanh"):
            raise ConfigError(f"controller.sign = {self.sign!r}: allowed sgn, tanh")
        if self.projection not in ("proof", "printed", "off"):
            raise ConfigError(f"controller.projection = {self.projection!r}: allowed proof, printed, off")
        if self.eta_step not in ("euler", "exact"):
            raise ConfigError(f"controller.eta_step = {self.eta_step!r}: allowed euler, exact")
        if self.alpha_hat0 not in ("zero", "nominal"):
            raise ConfigError(f"controller.alpha_hat0 = {self.alpha_hat0!r}: allowed zero, nominal")
        if self.regressor_sign not in (1, -1):
            raise ConfigError(f"controller.regressor_sign = {self.regressor_sign!r}: allowed 1, -1")


@dataclass
class ControllerState:
    """The controller's own state (nothing else writes it)."""

    alpha_hat: np.ndarray  # (p,)
    W_hat: np.ndarray  # (k,)  one output: chi is scalar
    eta: float
    kappa: float
    alpha_anchor: np.ndarray = field(repr=False)  # alpha_hat(0), the leakage anchor of eq 34


@dataclass
class ControlOutput:
    """Everything one step computes; the runner logs it."""

    tau: float
    tau_c: float
    tau_n: float
    xi: float
    q_tilde: np.ndarray
    qdot_tilde: np.ndarray
    delta: np.ndarray
    rho: np.ndarray
    rho_dot: np.ndarray
    chi_hat: float


def wrap_angle(x: float) -> float:
    """x - 2 pi floor((x + pi) / (2 pi)), in [-pi, pi) (the fast path uses the same formula)."""
    return float(x - 2.0 * np.pi * np.floor((x + np.pi) / (2.0 * np.pi)))


def odd_root(x: float, n: int) -> float:
    """Real (2n+1)-th root, defined for negative x: sign(x) |x|^(1/(2n+1))."""
    return float(np.sign(x) * abs(x) ** (1.0 / (2 * n + 1)))


class AdaptiveNNController:
    """Theorem 1 / Theorem 2 for a two-DOF plant with one actuator (q = [q_c, q_n]).

    One method per equation, in the order of Sec. 3; each calls the equation's one
    definition in :mod:`umsnn_mj.control.equations` (compiled by numba, and called by the
    compiled loop too, so both paths agree bit for bit). ``regressor(q, qd, rho, rho_dot, g)``
    is the plant's collocated Y_c (the equations call the same function by ``plant_code``: 0
    the arm, 1 the cart; default from ``n_alpha``); ``alpha_nominal`` the nominal model's alpha
    (used only when ``alpha_hat0="nominal"``). The controller sees measured q, qdot, time and
    the reference, nothing else.
    """

    def __init__(
        self,
        cfg: ControllerConfig,
        *,
        regressor,
        n_alpha: int,
        dt: float,
        alpha_nominal: np.ndarray | None = None,
        plant_code: int | None = None,
    ):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"control period {dt!r}: must be > 0")
        self.cfg = cfg
        self.dt = float(dt)
        self._regressor = regressor
        self.n_alpha = n_alpha
        self.plant_code = int(plant_code if plant_code is not None else (0 if n_alpha == 5 else 1))
        self.g = eq.pack_gains(cfg)
        self.g[eq.G_DT], self.g[eq.G_PLANT] = self.dt, self.plant_code
        self.Lambda = np.asarray(cfg.Lambda, dtype=float)
        self.centres = rbf.centres(cfg.rbf_layout, cfg.n_nodes, cfg.rbf_span, seed=cfg.rbf_seed)
        self.z_offset = np.asarray(cfg.rbf_offset, dtype=float)
        self.z_scale = np.asarray(cfg.rbf_scale, dtype=float)
        self._zmap = np.vstack((self.z_offset, self.z_scale))
        self._zs, self._phi = np.zeros(rbf.Z_DIM), np.zeros(cfg.n_nodes)
        self._da, self._dw = np.zeros(n_alpha), np.zeros(cfg.n_nodes)
        if cfg.alpha_hat0 == "nominal":
            if alpha_nominal is None:
                raise ConfigError("controller.alpha_hat0 = 'nominal' needs a nominal model")
            a0 = np.array(alpha_nominal, dtype=float) * cfg.regressor_sign
        else:
            a0 = np.zeros(n_alpha)
        self.state = ControllerState(
            alpha_hat=a0.copy(),
            W_hat=np.zeros(cfg.n_nodes),
            eta=float(cfg.eta0),
            kappa=float(cfg.kappa0),
            alpha_anchor=a0.copy(),
        )

    # --- building blocks, one per equation -------------------------------------------------
    def sgn(self, x: float) -> float:
        """sgn() of 25b/40b, or its tanh boundary layer."""
        return float(eq.sgn(self.g, float(x)))

    def filtered_errors(self, q, qd, q_d, qdot_d, qddot_d):
        """Eqs (17), (19), (20); with wrap_qn the passive angle error is taken in [-pi, pi)."""
        ref = np.concatenate((q_d, qdot_d, qddot_d)).astype(float)
        out = np.zeros((5, 2))
        eq.filtered_errors(
            self.g, np.asarray(q, dtype=float), np.asarray(qd, dtype=float), ref, out[0], out[1], out[2], out[3], out[4]
        )
        q_tilde, qdot_tilde, rho, rho_dot, delta = out
        return q_tilde, qdot_tilde, rho, rho_dot, delta

    def Y_c(self, q, qd, rho, rho_dot) -> np.ndarray:
        """Collocated regressor (plant's, corrected; times regressor_sign)."""
        Y = np.zeros(self.n_alpha)
        f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
        eq.regressor(self.plant_code, f(q), f(qd), f(rho), f(rho_dot), self.g[eq.G_GMODEL], self.g[eq.G_YSIGN], Y)
        return Y

    def xi(self, delta_c: float) -> float:
        """Eq (40c): xi = beta_m tanh(n eta_r beta_m delta_c / rho)."""
        return float(eq.xi(self.g, float(delta_c)))

    def tau_n(self, delta_c: float, delta_n: float) -> float:
        """Eq (40b): -sgn(delta_c)|delta_n||eta| - K2 sgn(delta_c)|delta_n|; with tau_n_max > 0
        the magnitude is saturated: -sgn(delta_c) min(|delta_n|(|eta| + K2), tau_n_max)."""
        return float(eq.tau_n(self.g, float(delta_c), float(delta_n), float(self.state.eta)))

    def mu(self, t: float) -> float:
        """mu(t) with finite integral (Theorem 1, eqs 25e, 25f)."""
        return float(eq.mu(self.g, float(t)))

    def zeta(self, delta_n: float, t: float) -> float:
        """Eq (25e): zeta = -delta_n kappa / (|delta_n| + mu)."""
        return float(eq.zeta(self.g, float(delta_n), float(self.state.kappa), float(t)))

    def eta_dot(self, delta_n: float, chi_hat: float, t: float) -> float:
        """Eq (40d) (Theorem 2) or (25d) (Theorem 1, with delta_n zeta), plus the leakage
        terms when switched on; 0 while eta is frozen (use_eta off, or in the dead zone)."""
        st = self.state
        return float(eq.eta_dot(self.g, float(st.eta), float(delta_n), float(chi_hat), float(st.kappa), float(t)))

    def eta_next(self, delta_n: float, chi_hat: float, t: float) -> float:
        """eta after one control period: Euler on eta_dot, or (eta_step="exact") the fractional
        part of 40d integrated exactly with the bracket b held over the step,
        |eta|+ = max(0, |eta|^(1-p) + (1-p) b dt)^(1/(1-p)), p = 1/(2n+1), the leakage terms by
        Euler; then the clip to |eta| <= eta_max when on."""
        st = self.state
        return float(eq.eta_next(self.g, float(st.eta), float(delta_n), float(chi_hat), float(st.kappa), float(t)))

    def kappa_dot(self, delta_n: float, t: float) -> float:
        """Eq (25f): delta_n^2 / (|delta_n| + mu) (the step uses it with Theorem 1 only)."""
        return float(delta_n**2 / (abs(delta_n) + self.mu(t)))

    def alpha_hat_dot(self, Y: np.ndarray, delta_c: float) -> np.ndarray:
        """Eq (25c) (Theorem 1) or eq (34) with leakage to alpha_hat(0) (Theorem 2)."""
        st, d = self.state, np.zeros(self.n_alpha)
        eq.alpha_dot(self.g, st.alpha_hat, st.alpha_anchor, np.asarray(Y, dtype=float), float(delta_c), d)
        return d

    def W_hat_dot(self, phi: np.ndarray, delta_n: float) -> np.ndarray:
        """Eq (28) (Theorem 1) or eq (40e) (Theorem 2), with the chosen projection labels."""
        d = np.zeros(self.cfg.n_nodes)
        eq.w_dot(self.g, self.state.W_hat, np.asarray(phi, dtype=float), float(delta_n), d)
        return d

    def W_hat_next(self, d_W: np.ndarray) -> np.ndarray:
        """W_hat after one Euler step along d_W, rescaled onto the ball tr(W^T W) <= W_N in
        the "proof" mode (the discrete step never lands on the ball's surface exactly)."""
        W = np.array(self.state.W_hat, dtype=float)
        eq.w_apply(self.g, W, np.asarray(d_W, dtype=float))
        return W

    def chi_hat(self, q_tilde, qdot_tilde, ref) -> float:
        """Eqs (22), (10), (11): chi_hat = W_hat^T phi(s), s the scaled input; phi is kept in
        ``self.phi`` for the weights' step."""
        return float(
            eq.rbf(self.g, q_tilde, qdot_tilde, ref, self.centres, self._zmap, self.state.W_hat, self._zs, self._phi)
        )

    @property
    def phi(self) -> np.ndarray:
        """The basis of the last chi_hat (eq 10)."""
        return self._phi

    # --- one control step ---------------------------------------------------------------
    def step(self, t: float, q, qd, q_d, qdot_d, qddot_d) -> ControlOutput:
        """Torque for measured (q, qd) at time t; advances the controller's state by dt.
        The order is that of :func:`umsnn_mj.control.equations.law_step`."""
        c, st, g = self.cfg, self.state, self.g
        ref = np.concatenate((q_d, qdot_d, qddot_d)).astype(float)
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        q_tilde, qdot_tilde, rho, rho_dot, delta = self.filtered_errors(q, qd, q_d, qdot_d, qddot_d)
        delta_c, delta_n = float(delta[0]), float(delta[1])
        Y = self.Y_c(q, qd, rho, rho_dot)
        xi = self.xi(delta_c)
        tau_c = float(eq.tau_c(g, Y, st.alpha_hat, delta_c, xi))  # (40b)
        tau_n = self.tau_n(delta_c, delta_n)  # (40b)
        chi_hat = self.chi_hat(q_tilde, qdot_tilde, ref) if c.use_nn else 0.0  # (11)
        # state derivatives at the current state, then one step
        eta_new = self.eta_next(delta_n, chi_hat, t)  # (40d) / (25d)
        d_kappa = float(eq.kappa_dot(g, delta_n, float(t)))  # (25f), Theorem 1
        eq.alpha_step(g, st.alpha_hat, st.alpha_anchor, Y, delta_c, self._da)  # (25c) / (34)
        if c.use_nn:
            eq.w_step(g, st.W_hat, self._phi, delta_n, self._dw)  # (28) / (40e), with the projection
        st.eta = eta_new
        st.kappa = st.kappa + self.dt * d_kappa
        return ControlOutput(
            tau=tau_c + tau_n,
            tau_c=tau_c,
            tau_n=tau_n,
            xi=xi,
            q_tilde=q_tilde,
            qdot_tilde=qdot_tilde,
            delta=delta,
            rho=rho,
            rho_dot=rho_dot,
            chi_hat=chi_hat,
        )
