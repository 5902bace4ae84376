"""Each term of the adaptive NN law against hand-computed values on small inputs."""

import dataclasses

import numpy as np
import pytest

from umsnn_mj.control import rbf
from umsnn_mj.control.adaptive import AdaptiveNNController, ControllerConfig, odd_root
from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import manipulator as arm
from umsnn_mj.plants import vibro_cart as cart


def make(**kw):
    cfg = ControllerConfig(**kw)
    return AdaptiveNNController(
        cfg, regressor=arm.regressor_c, n_alpha=5, dt=1e-3, alpha_nominal=arm.ManipulatorParams().alpha()
    )


def test_filtered_errors_eqs_17_19_20():
    c = make(Lambda=(12.0, 30.0))
    q, qd = np.array([0.1, -0.2]), np.array([0.5, 1.0])
    q_d, qdot_d, qddot_d = np.array([0.0, 0.0]), np.array([0.2, 0.1]), np.array([1.0, -1.0])
    qt, qdt, rho, rhod, delta = c.filtered_errors(q, qd, q_d, qdot_d, qddot_d)
    # by hand: q~ = [0.1, -0.2]; q~dot = [0.3, 0.9]; rho = [0.2 - 1.2, 0.1 + 6] ; delta = q~dot + L q~
    np.testing.assert_allclose(qt, [0.1, -0.2])
    np.testing.assert_allclose(rho, [-1.0, 6.1])
    np.testing.assert_allclose(rhod, [1.0 - 3.6, -1.0 - 27.0])
    np.testing.assert_allclose(delta, [0.3 + 1.2, 0.9 - 6.0])


def test_xi_eq_40c():
    c = make(beta_m=20.0, rho=0.5, eta_r=0.2785, n=2)
    # 20 tanh(2 * 0.2785 * 20 * 0.01 / 0.5) = 20 tanh(0.2228)
    assert c.xi(0.01) == pytest.approx(20 * np.tanh(0.2228), rel=1e-12)
    assert make(use_xi=False).xi(0.01) == 0.0


def test_tau_n_eq_40b_sgn_and_tanh():
    c = make(K2=5.0, eta0=0.5, sign="sgn")
    # -sgn(dc)|dn||eta| - K2 sgn(dc)|dn| = -(1)(0.2)(0.5) - 5 (1)(0.2) = -1.1
    assert c.tau_n(0.3, -0.2) == pytest.approx(-1.1)
    assert c.tau_n(-0.3, -0.2) == pytest.approx(1.1)
    assert c.tau_n(0.0, -0.2) == 0.0
    t = make(K2=5.0, eta0=0.5, sign="tanh", sign_eps=0.1)
    assert t.tau_n(0.05, 0.2) == pytest.approx(-np.tanh(0.5) * 1.1)
    assert make(use_tau_n=False).tau_n(0.3, 0.2) == 0.0


def test_eta_eq_40d_real_odd_root():
    assert odd_root(-32.0, 2) == pytest.approx(-2.0)
    assert odd_root(32.0, 2) == pytest.approx(2.0)
    c = make(K3=20.0, eta0=-32.0, n=2)
    # eta^(1/5) (-K3 dn^2 - |dn| chi_hat) = (-2)(-20 * 0.01 - 0.1 * 0.5) = 0.5
    assert c.eta_dot(0.1, 0.5, 0.0) == pytest.approx(0.5)
    # eta = 0 is a fixed point
    assert make(eta0=0.0).eta_dot(0.1, 0.5, 0.0) == 0.0


def test_theorem1_zeta_kappa_eqs_25d_25e_25f():
    c = make(theorem=1, K3=20.0, eta0=1.0, mu0=0.1, mu_decay=0.0, kappa0=2.0)
    dn = 0.1
    zeta = -dn * 2.0 / (0.1 + 0.1)
    assert c.zeta(dn, 0.0) == pytest.approx(zeta)
    assert c.kappa_dot(dn, 0.0) == pytest.approx(0.01 / 0.2)
    # 25d: eta^(1/5) (-K3 dn^2 - |dn| chi_hat + dn zeta), eta = 1
    assert c.eta_dot(dn, 0.0, 0.0) == pytest.approx(-20 * 0.01 + dn * zeta)
    c2 = make(theorem=2, K3=20.0, eta0=1.0, kappa0=2.0)
    assert c2.eta_dot(dn, 0.0, 0.0) == pytest.approx(-20 * 0.01)


def test_alpha_laws_25c_and_34():
    Y = np.array([1.0, 2.0, 0.0, 0.0, -1.0])
    c1 = make(theorem=1, Gamma=4.0)
    np.testing.assert_allclose(c1.alpha_hat_dot(Y, 0.5), -4.0 * Y * 0.5)
    c2 = make(theorem=2, Gamma=4.0, Gamma_p=8.0)
    c2.state.alpha_hat = np.ones(5)
    # leakage towards alpha_hat(0) = 0
    np.testing.assert_allclose(c2.alpha_hat_dot(Y, 0.5), -2.0 * Y - 8.0 * np.ones(5))
    assert not make(use_alpha_adapt=False).alpha_hat_dot(Y, 0.5).any()
    cn = make(alpha_hat0="nominal")
    np.testing.assert_allclose(cn.state.alpha_hat, arm.ManipulatorParams().alpha())


def test_regressor_sign_printed_is_negated():
    q, qd, rho, rhod = [0.3, -0.4], [0.1, 0.2], [0.5, -0.6], [0.7, 0.8]
    c = make(regressor_sign=-1, g_model=9.81)
    np.testing.assert_allclose(c.Y_c(q, qd, rho, rhod), -arm.regressor_c(q, qd, rho, rhod, 9.81))


def _on_ball(c, W):
    c.state.W_hat = W
    return c


def test_projection_keeps_weights_in_ball():
    rng = np.random.default_rng(0)
    for theorem in (1, 2):
        c = make(theorem=theorem, W_N=0.5, Upsilon=5.0, projection="proof")
        for i in range(2000):
            q = rng.normal(size=2)
            qd = rng.normal(size=2)
            c.step(i * 1e-3, q, qd, np.zeros(2), np.zeros(2), np.zeros(2))
            assert c.state.W_hat @ c.state.W_hat <= 0.5 + 1e-12
    # the printed labels do not keep it: weights leave the ball
    c = make(W_N=0.5, Upsilon=5.0, projection="printed")
    grew = 0.0
    for i in range(2000):
        c.step(i * 1e-3, rng.normal(size=2), rng.normal(size=2), np.zeros(2), np.zeros(2), np.zeros(2))
        grew = max(grew, c.state.W_hat @ c.state.W_hat)
        if grew > 0.5:
            break
    assert grew > 0.5


def test_projection_term_labels():
    W = np.array([1.0, 0.0])
    phi = np.array([1.0, 0.0])
    # tr(W^T W) = 1 = W_N, dn W^T phi = 0.5 > 0 (outwards)
    proof = make(n_nodes=2, W_N=1.0, Upsilon=1.0, theorem=1, projection="proof")
    proof.state.W_hat = W.copy()
    # Upsilon phi dn - dn W^T Upsilon phi W / W_N = 0.5 - 0.5 = 0
    np.testing.assert_allclose(proof.W_hat_dot(phi, 0.5), [0.0, 0.0])
    printed = make(n_nodes=2, W_N=1.0, Upsilon=1.0, theorem=1, projection="printed")
    printed.state.W_hat = W.copy()
    np.testing.assert_allclose(printed.W_hat_dot(phi, 0.5), [0.5, 0.0])
    # Theorem 2 adds -beta Upsilon |dn| W
    t2 = make(n_nodes=2, W_N=10.0, Upsilon=1.0, beta=0.1, theorem=2, projection="proof")
    t2.state.W_hat = W.copy()
    np.testing.assert_allclose(t2.W_hat_dot(phi, 0.5), [0.5 - 0.05, 0.0])


def test_step_sums_tau_c_and_tau_n():
    c = make(eta0=0.5, alpha_hat0="nominal", g_model=0.0)
    q, qd = np.array([0.1, -0.1]), np.array([0.0, 0.0])
    out = c.step(0.0, q, qd, np.array([0.2, 0.0]), np.zeros(2), np.zeros(2))
    Y = arm.regressor_c(q, qd, out.rho, out.rho_dot, 0.0)
    tau_c = Y @ arm.ManipulatorParams().alpha() - 2.0 * out.delta[0] - out.xi
    assert out.tau_c == pytest.approx(tau_c)
    assert out.tau == pytest.approx(out.tau_c + out.tau_n)


def test_rbf_basis_eq_10():
    C = rbf.diagonal_centres(3, 1.0, dim=2)
    np.testing.assert_allclose(C, [[-1, -1], [0, 0], [1, 1]])
    phi = rbf.basis(np.array([0.0, 1.0]), C, 2.0)
    # ||z - C_i||^2 = 5, 1, 1 ; exp(-d / 8)
    np.testing.assert_allclose(phi, np.exp(-np.array([5.0, 1.0, 1.0]) / 8.0))


def test_rbf_scaling_is_a_gaussian_with_per_dimension_widths():
    rng = np.random.default_rng(1)
    z, off, sc = rng.normal(size=10), rng.normal(size=10), rng.uniform(0.1, 5.0, size=10)
    C = rbf.random_centres(4, 1.0, rng)
    phi = rbf.basis(rbf.scaled(z, off, sc), C, 0.7)
    # in z: centres off + sc * C_i, width 0.7 * sc_j along dimension j
    by_hand = np.exp(-np.sum(((z - off - sc * C) / (0.7 * sc)) ** 2, axis=1) / 2.0)
    np.testing.assert_allclose(phi, by_hand, rtol=1e-12)


def test_rbf_random_layout_is_seeded_and_in_the_cube():
    a = rbf.centres("random", 20, 1.5, seed=3)
    np.testing.assert_array_equal(a, rbf.centres("random", 20, 1.5, seed=3))
    assert a.shape == (20, rbf.Z_DIM) and np.abs(a).max() <= 1.5
    assert not np.array_equal(a, rbf.centres("random", 20, 1.5, seed=4))
    c = make(rbf_layout="random", n_nodes=20, rbf_span=1.5, rbf_seed=3)
    np.testing.assert_array_equal(c.centres, a)


def test_rbf_diagonal_sees_only_norm_and_sum():
    # ||s - c 1||^2 = ||s||^2 - 2 c sum(s) + 10 c^2: any two inputs with the same norm and sum
    # (here a permutation) give the same phi, whatever k, span and width
    rng = np.random.default_rng(2)
    s = rng.normal(size=10)
    C = rbf.diagonal_centres(11, 2.0)
    np.testing.assert_allclose(rbf.basis(s, C, 3.0), rbf.basis(rng.permutation(s), C, 3.0), rtol=1e-12)


def test_controller_basis_uses_the_scaled_input():
    off, sc = tuple(np.linspace(-1, 1, 10)), tuple(np.linspace(0.5, 2, 10))
    c = make(rbf_offset=off, rbf_scale=sc, Upsilon=1.0, eta0=0.5)
    c.state.W_hat = np.linspace(0.1, 1.1, 11)
    q, qd, q_d, qdot_d, qddot_d = (np.array([0.1 * i, -0.2 * i]) for i in range(1, 6))
    out = c.step(0.0, q, qd, q_d, qdot_d, qddot_d)
    z = rbf.rbf_input(q - q_d, qd - qdot_d, q_d, qdot_d, qddot_d)
    phi = rbf.basis((z - np.array(off)) / np.array(sc), rbf.diagonal_centres(11, 2.0), 3.0)
    assert out.chi_hat == pytest.approx(np.linspace(0.1, 1.1, 11) @ phi, rel=1e-12)


def test_cart_regressor_used_with_four_parameters():
    c = AdaptiveNNController(ControllerConfig(g_model=9.81), regressor=cart.regressor_c, n_alpha=4, dt=2e-5)
    out = c.step(0.0, np.array([1.0, 0.0]), np.zeros(2), np.array([1.1, 0.0]), np.zeros(2), np.zeros(2))
    assert np.isfinite(out.tau) and c.state.alpha_hat.shape == (4,)


# --- the long-horizon switches (off by default) ------------------------------------------


def test_tau_n_saturation():
    c = make(K2=5.0, eta0=0.5, sign="sgn", tau_n_max=0.8)
    # |dn|(|eta| + K2) = 0.2 * 5.5 = 1.1 > 0.8: -sgn(dc) 0.8
    assert c.tau_n(0.3, -0.2) == pytest.approx(-0.8)
    assert c.tau_n(-0.3, 0.2) == pytest.approx(0.8)
    # below the bound it is the printed 40b
    assert c.tau_n(0.3, -0.1) == pytest.approx(make(K2=5.0, eta0=0.5, sign="sgn").tau_n(0.3, -0.1))
    t = make(K2=5.0, eta0=0.5, sign="tanh", sign_eps=0.1, tau_n_max=0.8)
    assert t.tau_n(0.05, 0.2) == pytest.approx(-np.tanh(0.5) * 0.8)


def test_eta_exact_step_is_the_solution_of_40d():
    # eta_dot = eta^(1/5) b with b held: eta^(4/5) falls linearly at 0.8 b
    c = make(K3=20.0, eta0=0.5, n=2, eta_step="exact")
    dn, b = 0.3, -20.0 * 0.09
    want = (0.5**0.8 + 0.8 * b * 1e-3) ** 1.25
    assert c.eta_next(dn, 0.0, 0.0) == pytest.approx(want, rel=1e-12)
    # a fine Euler integration over the same step agrees
    e = 0.5
    for _ in range(10_000):
        e += 1e-7 * e**0.2 * b
    assert c.eta_next(dn, 0.0, 0.0) == pytest.approx(e, rel=1e-6)
    # negative eta: |eta| shrinks the same way, the sign is kept
    c.state.eta = -0.5
    assert c.eta_next(dn, 0.0, 0.0) == pytest.approx(-want, rel=1e-12)
    # a step that would cross zero stops at zero (Euler would overshoot to the other side)
    c.state.eta = 1e-6
    assert c.eta_next(10.0, 0.0, 0.0) == 0.0
    assert make(K3=20.0, eta0=1e-6, n=2).eta_next(10.0, 0.0, 0.0) < 0.0
    c.state.eta = 0.0
    assert c.eta_next(10.0, 0.0, 0.0) == 0.0


def test_eta_leakage_emod_clip_deadzone():
    dn, chi = 0.1, 0.5
    base = make(K3=20.0, eta0=-32.0, n=2)
    d0 = base.eta_dot(dn, chi, 0.0)  # 0.5, see test_eta_eq_40d_real_odd_root
    assert make(K3=20.0, eta0=-32.0, n=2, eta_leak=2.0).eta_dot(dn, chi, 0.0) == pytest.approx(d0 + 64.0)
    assert make(K3=20.0, eta0=-32.0, n=2, eta_emod=2.0).eta_dot(dn, chi, 0.0) == pytest.approx(d0 + 6.4)
    assert make(K3=20.0, eta0=-32.0, n=2, eta_max=3.0).eta_next(dn, chi, 0.0) == -3.0
    dz = make(K3=20.0, eta0=-32.0, n=2, eta_deadzone=0.2)
    assert dz.eta_dot(dn, chi, 0.0) == 0.0 and dz.eta_next(dn, chi, 0.0) == -32.0
    assert dz.eta_dot(0.3, chi, 0.0) == pytest.approx(base.eta_dot(0.3, chi, 0.0))
    # with everything off eta_next is the Euler step of 40d
    assert base.eta_next(dn, chi, 0.0) == -32.0 + 1e-3 * d0


def test_wrap_qn_takes_the_passive_angle_error_on_the_circle():
    from umsnn_mj.control.adaptive import wrap_angle

    assert wrap_angle(0.3) == pytest.approx(0.3)
    assert wrap_angle(2 * np.pi + 0.3) == pytest.approx(0.3)
    assert wrap_angle(-4 * np.pi - 0.3) == pytest.approx(-0.3)
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)  # [-pi, pi)
    c = make(Lambda=(12.0, 30.0), wrap_qn=True)
    q, qd = np.array([0.1, 7.0]), np.array([0.5, 1.0])
    qt, qdt, rho, rhod, delta = c.filtered_errors(q, qd, np.zeros(2), np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(qt, [0.1, 7.0 - 2 * np.pi])
    np.testing.assert_allclose(delta, [0.5 + 1.2, 1.0 + 30.0 * (7.0 - 2 * np.pi)])
    assert make().filtered_errors(q, qd, np.zeros(2), np.zeros(2), np.zeros(2))[0][1] == 7.0


def test_wrap_qn_only_for_the_arm():
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    assert apply_overrides(get_preset("manipulator"), ["controller.wrap_qn=true"]).controller.wrap_qn
    with pytest.raises(ConfigError, match="revolute"):
        apply_overrides(get_preset("vibro-cart"), ["controller.wrap_qn=true"])


@pytest.mark.parametrize(
    "kw",
    [
        dict(tau_n_max=-1.0),
        dict(eta_leak=float("nan")),
        dict(eta_emod=-1.0),
        dict(eta_max=-1.0),
        dict(eta_deadzone=-0.1),
        dict(eta_step="rk4"),
    ],
)
def test_bad_switch_values(kw):
    with pytest.raises(ConfigError):
        ControllerConfig(**kw)


@pytest.mark.parametrize(
    "kw",
    [
        dict(theorem=3),
        dict(K1=-1.0),
        dict(sign="sign"),
        dict(projection="maybe"),
        dict(Lambda=(1.0,)),
        dict(n=0),
        dict(rbf_layout="grid"),
        dict(rbf_scale=(1.0,) * 9 + (0.0,)),
        dict(rbf_scale=(1.0,) * 9),
        dict(rbf_offset=(np.nan,) * 10),
    ],
)
def test_bad_controller_config(kw):
    with pytest.raises(ConfigError):
        ControllerConfig(**kw)


def test_baselines_by_hand():

    from umsnn_mj.control.base import Reference
    from umsnn_mj.control.baselines import BaselineConfig
    from umsnn_mj.control.laws import PD, ComputedTorque
    from umsnn_mj.plants import get_plant
    from umsnn_mj.sim.presets import get_preset

    cfg = get_preset("manipulator")
    nominal = get_plant("manipulator").nominal(cfg)
    pd = PD(BaselineConfig(kp=10.0, kd=2.0))
    pd.reset(nominal, cfg)
    tau = pd.step(0.0, np.array([0.1, 0.0]), np.array([0.5, 0.0]), Reference())
    assert tau == pytest.approx(-10 * 0.1 - 2 * 0.5)
    p = arm.ManipulatorParams(c1=0.0, c2=0.0)
    ct = ComputedTorque(BaselineConfig(kp=10.0, kd=2.0))
    ct.reset(get_plant("manipulator").nominal(dataclasses.replace(cfg, params=p)), cfg)
    q, qd = np.array([0.3, 0.4]), np.array([0.0, 0.0])
    tau = ct.step(0.0, q, qd, Reference.of([0.2, 0.0], np.zeros(2), [1.0, 0.0]))
    # the torque makes the analytic plant's qddot_1 equal v = 1 - 10 * 0.1 = 0
    qdd = arm.forward_dynamics(q, qd, tau, 0.0, p, with_disturbance=False)
    assert qdd[0] == pytest.approx(0.0, abs=1e-12)


def test_stick_slip_computed_torque_by_hand():
    """Computed torque aware of stick/slip: at rest with a small command the cart's friction
    holds it (qddot_n = 0, tau = D_cc v + h_c); a large command breaks it away against the
    friction bound; above stick_speed it is the plain elimination."""
    from umsnn_mj.control import equations as eq
    from umsnn_mj.plants import vibro_cart as cart

    p = cart.VibroCartParams()
    pk = cart.pack_params(p)
    q, rest = np.array([0.4, 0.0]), np.zeros(2)
    D = cart.mass_matrix(q, p)
    h0 = cart.bias(q, rest, p) + cart.stiffness(q, p) + cart.friction(rest, p)  # sgn(0) = 0
    fc = p.mu * (p.M + p.m) * p.g
    for v in (0.01, 5.0):  # qddot_d0 = v with zero errors: v is the command
        tau = eq.ct_torque(1, q, rest, 0.0, 0.0, v, 1.0, 1.0, 1e-3, pk, np.zeros(8))
        hold = D[1, 0] * v + h0[1]
        if abs(hold) <= fc:  # sticks
            assert tau == pytest.approx(D[0, 0] * v + h0[0], rel=1e-12)
        else:  # breaks away: the passive row with friction -fc sgn(hold)
            qdd_n = -(hold - fc * np.sign(hold)) / D[1, 1]
            assert tau == pytest.approx(D[0, 0] * v + D[0, 1] * qdd_n + h0[0], rel=1e-12)
    assert abs(D[1, 0] * 0.01 + h0[1]) <= fc < abs(D[1, 0] * 5.0 + h0[1])  # both branches ran
    moving = np.array([0.0, 0.1])
    plain = eq.ct_torque(1, q, moving, 0.0, 0.0, 1.0, 1.0, 1.0, 1e-3, pk, np.zeros(8))
    h = cart.bias(q, moving, p) + cart.stiffness(q, p) + cart.friction(moving, p)
    want = (D[0, 0] - D[0, 1] * D[1, 0] / D[1, 1]) * 1.0 + h[0] - D[0, 1] * h[1] / D[1, 1]
    assert plain == pytest.approx(want, rel=1e-12)
