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
States are integrated with explicit Euler at the control period.

Deviations from the printed law for long runs (issue 9), each a switch, all off by default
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

from umsnn_mj.control import rbf
from umsnn_mj.errors import ConfigError


BALL_RTOL = 1e-9  # relative tolerance of "tr(W^T W) = W_N" in the projection's case test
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
        for name in ("K1", "K2", "K3", "Gamma", "rho", "eta_r", "Upsilon", "W_N", "rbf_width",
                     "sign_eps", "mu0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"controller.{name} = {v!r}: must be a finite number > 0")
        for name in ("Gamma_p", "beta_m", "beta", "mu_decay", "kappa0", "rbf_span", "tau_n_max",
                     "eta_leak", "eta_emod", "eta_max", "eta_deadzone"):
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
            raise ConfigError(f"controller.rbf_layout = {self.rbf_layout!r}: "
                              f"allowed {', '.join(rbf.LAYOUTS)}")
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

    ``regressor(q, qd, rho, rho_dot, g)`` is the plant's collocated Y_c; ``alpha_nominal``
    the nominal model's alpha (used only when ``alpha_hat0="nominal"``). The controller
    sees measured q, qdot, time and the reference, nothing else.
    """

    def __init__(self, cfg: ControllerConfig, *, regressor, n_alpha: int, dt: float,
                 alpha_nominal: np.ndarray | None = None):
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"control period {dt!r}: must be > 0")
        self.cfg = cfg
        self.dt = float(dt)
        self._regressor = regressor
        self.n_alpha = n_alpha
        self.Lambda = np.asarray(cfg.Lambda, dtype=float)
        self.centres = rbf.centres(cfg.rbf_layout, cfg.n_nodes, cfg.rbf_span, seed=cfg.rbf_seed)
        self.z_offset = np.asarray(cfg.rbf_offset, dtype=float)
        self.z_scale = np.asarray(cfg.rbf_scale, dtype=float)
        if cfg.alpha_hat0 == "nominal":
            if alpha_nominal is None:
                raise ConfigError("controller.alpha_hat0 = 'nominal' needs a nominal model")
            a0 = np.array(alpha_nominal, dtype=float) * cfg.regressor_sign
        else:
            a0 = np.zeros(n_alpha)
        self.state = ControllerState(alpha_hat=a0.copy(), W_hat=np.zeros(cfg.n_nodes),
                                     eta=float(cfg.eta0), kappa=float(cfg.kappa0),
                                     alpha_anchor=a0.copy())

    # --- building blocks, one per equation -------------------------------------------------
    def sgn(self, x: float) -> float:
        """sgn() of 25b/40b, or its tanh boundary layer."""
        if self.cfg.sign == "tanh":
            return float(np.tanh(x / self.cfg.sign_eps))
        return float(np.sign(x))

    def filtered_errors(self, q, qd, q_d, qdot_d, qddot_d):
        """Eqs (17), (19), (20); with wrap_qn the passive angle error is taken in [-pi, pi)."""
        q_tilde = q - q_d
        if self.cfg.wrap_qn:
            q_tilde = q_tilde.copy()
            q_tilde[1] = wrap_angle(q_tilde[1])
        qdot_tilde = qd - qdot_d
        rho = qdot_d - self.Lambda * q_tilde
        rho_dot = qddot_d - self.Lambda * qdot_tilde
        delta = qd - rho
        return q_tilde, qdot_tilde, rho, rho_dot, delta

    def Y_c(self, q, qd, rho, rho_dot) -> np.ndarray:
        """Collocated regressor (plant's, corrected; times regressor_sign)."""
        return self.cfg.regressor_sign * self._regressor(q, qd, rho, rho_dot, self.cfg.g_model)

    def xi(self, delta_c: float) -> float:
        """Eq (40c): xi = beta_m tanh(n eta_r beta_m delta_c / rho)."""
        c = self.cfg
        if not c.use_xi:
            return 0.0
        return float(c.beta_m * np.tanh(c.n * c.eta_r * c.beta_m * delta_c / c.rho))

    def tau_n(self, delta_c: float, delta_n: float) -> float:
        """Eq (40b): -sgn(delta_c)|delta_n||eta| - K2 sgn(delta_c)|delta_n|; with tau_n_max > 0
        the magnitude is saturated: -sgn(delta_c) min(|delta_n|(|eta| + K2), tau_n_max)."""
        c = self.cfg
        if not c.use_tau_n:
            return 0.0
        s = self.sgn(delta_c)
        if c.tau_n_max > 0.0:
            return -s * min(abs(delta_n) * (abs(self.state.eta) + c.K2), c.tau_n_max)
        return -s * abs(delta_n) * abs(self.state.eta) - c.K2 * s * abs(delta_n)

    def mu(self, t: float) -> float:
        """mu(t) with finite integral (Theorem 1, eqs 25e, 25f)."""
        return self.cfg.mu0 * np.exp(-self.cfg.mu_decay * t)

    def zeta(self, delta_n: float, t: float) -> float:
        """Eq (25e): zeta = -delta_n kappa / (|delta_n| + mu)."""
        return -delta_n * self.state.kappa / (abs(delta_n) + self.mu(t))

    def eta_bracket(self, delta_n: float, chi_hat: float, t: float) -> float:
        """The bracket of eq (40d), or of (25d) with delta_n zeta (Theorem 1)."""
        c = self.cfg
        bracket = -c.K3 * delta_n**2 - abs(delta_n) * chi_hat
        if c.theorem == 1 and c.use_zeta:
            bracket += delta_n * self.zeta(delta_n, t)
        return bracket

    def eta_frozen(self, delta_n: float) -> bool:
        """eta does not move: use_eta off, or inside the dead zone |delta_n| <= eta_deadzone."""
        c = self.cfg
        return not c.use_eta or (c.eta_deadzone > 0.0 and abs(delta_n) <= c.eta_deadzone)

    def eta_leakage(self, delta_n: float) -> float:
        """-eta_leak eta - eta_emod |delta_n| eta (sigma- and e-modification; 0 when off)."""
        c = self.cfg
        return -c.eta_leak * self.state.eta - c.eta_emod * abs(delta_n) * self.state.eta

    def eta_dot(self, delta_n: float, chi_hat: float, t: float) -> float:
        """Eq (40d) (Theorem 2) or (25d) (Theorem 1, with delta_n zeta), plus the leakage
        terms when switched on."""
        c = self.cfg
        if self.eta_frozen(delta_n):
            return 0.0
        d = odd_root(self.state.eta, c.n) * self.eta_bracket(delta_n, chi_hat, t)
        if c.eta_leak > 0.0 or c.eta_emod > 0.0:
            d += self.eta_leakage(delta_n)
        return d

    def eta_next(self, delta_n: float, chi_hat: float, t: float) -> float:
        """eta after one control period: Euler on eta_dot, or (eta_step="exact") the fractional
        part of 40d integrated exactly with the bracket b held over the step,
        |eta|+ = max(0, |eta|^(1-p) + (1-p) b dt)^(1/(1-p)), p = 1/(2n+1), the leakage terms by
        Euler; then the clip to |eta| <= eta_max when on."""
        c = self.cfg
        eta = self.state.eta
        if self.eta_frozen(delta_n):
            new = eta
        elif c.eta_step == "exact":
            p = 1.0 / (2 * c.n + 1)
            m = abs(eta) ** (1.0 - p) + (1.0 - p) * self.eta_bracket(delta_n, chi_hat, t) * self.dt
            new = float(np.sign(eta)) * max(m, 0.0) ** (1.0 / (1.0 - p))
            if c.eta_leak > 0.0 or c.eta_emod > 0.0:
                new += self.dt * self.eta_leakage(delta_n)
        else:
            new = eta + self.dt * self.eta_dot(delta_n, chi_hat, t)
        if c.eta_max > 0.0:
            new = min(max(new, -c.eta_max), c.eta_max)
        return new

    def kappa_dot(self, delta_n: float, t: float) -> float:
        """Eq (25f)."""
        return delta_n**2 / (abs(delta_n) + self.mu(t))

    def alpha_hat_dot(self, Y: np.ndarray, delta_c: float) -> np.ndarray:
        """Eq (25c) (Theorem 1) or eq (34) with leakage to alpha_hat(0) (Theorem 2)."""
        c = self.cfg
        if not c.use_alpha_adapt:
            return np.zeros_like(Y)
        d = -c.Gamma * Y * delta_c
        if c.theorem == 2:
            d -= c.Gamma_p * (self.state.alpha_hat - self.state.alpha_anchor)
        return d

    def W_hat_dot(self, phi: np.ndarray, delta_n: float) -> np.ndarray:
        """Eq (28) (Theorem 1) or eq (40e) (Theorem 2), with the chosen projection labels."""
        c = self.cfg
        W = self.state.W_hat
        d = c.Upsilon * phi * delta_n
        if c.theorem == 2:
            d -= c.beta * c.Upsilon * abs(delta_n) * W
        if c.projection != "off":
            on_ball = W @ W >= c.W_N * (1.0 - BALL_RTOL)
            s = delta_n * (W @ phi)
            outwards = s > 0.0
            apply = outwards if c.projection == "proof" else not outwards
            if on_ball and apply:
                d -= delta_n * (W @ phi) * c.Upsilon * W / c.W_N
        return d

    def W_hat_next(self, d_W: np.ndarray) -> np.ndarray:
        """W_hat after one Euler step along d_W, rescaled onto the ball tr(W^T W) <= W_N in
        the "proof" mode (the discrete step never lands on the ball's surface exactly)."""
        c = self.cfg
        W = self.state.W_hat + self.dt * d_W
        if c.projection == "proof":
            nrm2 = W @ W
            if nrm2 > c.W_N:
                W = W * np.sqrt(c.W_N / nrm2)
        return W

    # --- one control step ---------------------------------------------------------------
    def step(self, t: float, q, qd, q_d, qdot_d, qddot_d) -> ControlOutput:
        """Torque for measured (q, qd) at time t; advances the controller's state by dt."""
        c = self.cfg
        st = self.state
        q_tilde, qdot_tilde, rho, rho_dot, delta = self.filtered_errors(q, qd, q_d, qdot_d, qddot_d)
        delta_c, delta_n = float(delta[0]), float(delta[1])
        Y = self.Y_c(q, qd, rho, rho_dot)
        xi = self.xi(delta_c)
        tau_c = float(Y @ st.alpha_hat) - c.K1 * delta_c - xi  # (40b)
        tau_n = self.tau_n(delta_c, delta_n)  # (40b)
        if c.use_nn:
            z = rbf.rbf_input(q_tilde, qdot_tilde, q_d, qdot_d, qddot_d)  # (22)
            phi = rbf.basis(rbf.scaled(z, self.z_offset, self.z_scale), self.centres, c.rbf_width)
            chi_hat = float(st.W_hat @ phi)  # (11)
        else:
            phi = None
            chi_hat = 0.0
        # state derivatives at the current state, then one Euler step
        d_alpha = self.alpha_hat_dot(Y, delta_c)
        eta_new = self.eta_next(delta_n, chi_hat, t)
        d_kappa = self.kappa_dot(delta_n, t) if c.theorem == 1 else 0.0
        d_W = self.W_hat_dot(phi, delta_n) if c.use_nn else None
        st.alpha_hat = st.alpha_hat + self.dt * d_alpha
        st.eta = eta_new
        st.kappa = st.kappa + self.dt * d_kappa
        if d_W is not None:
            st.W_hat = self.W_hat_next(d_W)
        return ControlOutput(tau=tau_c + tau_n, tau_c=tau_c, tau_n=tau_n, xi=xi, q_tilde=q_tilde,
                             qdot_tilde=qdot_tilde, delta=delta, rho=rho, rho_dot=rho_dot,
                             chi_hat=chi_hat)
