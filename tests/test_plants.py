"""The analytic plant models: hand-computed golden values, identities, validation.

Golden values are worked out by hand from the paper's printed formulas (eq 50,
Sec. 4.1; eq 52, Sec. 4.2) with the paper's parameters; a pocket calculator
supplied cos/sin. They are literals here, not outputs of the functions under
test and not MuJoCo's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import PLANTS, get_plant, manipulator, vibro_cart
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.plants.vibro_cart import VibroCartParams

# Golden values: exact decimals or products of them; 1e-12 is round-off on O(10) numbers.
GOLD_TOL = 1e-12

# --- manipulator -------------------------------------------------------------------------------
# m1 = m2 = 2, l1 = 1.5, lc1 = lc2 = 0.75, I1 = I2 = 0.2528, g = 9.81:
#   alpha1 = m2 (l1^2 + lc2^2) + m1 lc1^2 + I1 + I2 = 2 (2.25 + 0.5625) + 1.125 + 0.5056 = 7.2556
#   alpha2 = m2 lc2 l1 = 2.25,  alpha3 = I2 + m2 lc2^2 = 1.3778
#   alpha4 = m2 l1 + m1 lc1 = 4.5,  alpha5 = m2 lc2 = 1.5
# D11 = alpha1 + 2 alpha2 cos q2, D12 = alpha2 cos q2 + alpha3, D22 = alpha3
# C qd = [-h qd2 qd1 - h (qd1 + qd2) qd2, h qd1^2], h = alpha2 sin q2
# G = [alpha4 g cos q1 + alpha5 g cos(q1 + q2), alpha5 g cos(q1 + q2)]   (gravity "printed")
ARM_GOLDEN = [
    # q = [0, 0], qd = [1, 2]: cos q2 = 1, sin q2 = 0, cos q1 = cos(q1 + q2) = 1
    #   D11 = 7.2556 + 4.5 = 11.7556, D12 = 2.25 + 1.3778 = 3.6278; C qd = 0
    #   G1 = (4.5 + 1.5) 9.81 = 58.86, G2 = 1.5 * 9.81 = 14.715
    dict(q=[0.0, 0.0], qd=[1.0, 2.0], D=[[11.7556, 3.6278], [3.6278, 1.3778]], Cqd=[0.0, 0.0], G=[58.86, 14.715]),
    # q = [pi/2, pi/2], qd = [1, -1]: cos q2 = 0, sin q2 = 1, cos q1 = 0, cos(q1 + q2) = -1
    #   h = 2.25: C qd = [-2.25 (-1)(1) - 2.25 (0)(-1), 2.25 * 1] = [2.25, 2.25]
    #   G = [-14.715, -14.715]
    dict(
        q=[np.pi / 2, np.pi / 2],
        qd=[1.0, -1.0],
        D=[[7.2556, 1.3778], [1.3778, 1.3778]],
        Cqd=[2.25, 2.25],
        G=[-14.715, -14.715],
    ),
    # q = [0.3, -1.1], qd = [0.5, -0.7]: cos(-1.1) = 0.4535961214255773,
    #   sin(-1.1) = -0.8912073600614354, cos 0.3 = 0.955336489125606, cos(-0.8) = 0.6967067093471654
    #   D11 = 7.2556 + 4.5 * 0.4535961214... = 9.296782546415098
    #   D12 = 2.25 * 0.4535961214... + 1.3778 = 2.398391273207549
    #   h = -2.005216560138230; C qd1 = -h (qd2 qd1 + (qd1 + qd2) qd2) = -h (-0.35 + 0.14) = 0.21 h
    #       = -0.4210954776290284; C qd2 = h * 0.25 = -0.5013041400345575
    #   G1 = 44.145 * 0.955336489125606 + 14.715 * 0.6967067093471654 = 52.425368540493416
    #   G2 = 14.715 * 0.6967067093471654 = 10.252039228043538
    dict(
        q=[0.3, -1.1],
        qd=[0.5, -0.7],
        D=[[9.296782546415098, 2.398391273207549], [2.398391273207549, 1.3778]],
        Cqd=[-0.4210954776290284, -0.5013041400345575],
        G=[52.425368540493416, 10.252039228043538],
    ),
]

# --- vibro-cart --------------------------------------------------------------------------------
# M = 0.5, m = 0.138, l = 0.3, g = 9.81: m l^2 = 0.01242, m l = 0.0414, M + m = 0.638,
# m g l = 0.406134.  D = [[m l^2, -m l cos th], [-m l cos th, M + m]],
# C qd = [0, m l sin(th) thd^2],  G = [-m g l sin th, 0]
CART_GOLDEN = [
    # theta = 0, qd = [1, 0.5]: sin = 0, cos = 1
    dict(q=[0.0, 0.0], qd=[1.0, 0.5], D=[[0.01242, -0.0414], [-0.0414, 0.638]], Cqd=[0.0, 0.0], G=[0.0, 0.0]),
    # theta = pi/2, qd = [2, -1]: C qd2 = 0.0414 * 1 * 4 = 0.1656, G1 = -0.406134
    dict(q=[np.pi / 2, 0.3], qd=[2.0, -1.0], D=[[0.01242, 0.0], [0.0, 0.638]], Cqd=[0.0, 0.1656], G=[-0.406134, 0.0]),
    # theta = 2.5, qd = [-3, 0.2]: cos 2.5 = -0.8011436155469337, sin 2.5 = 0.5984721441039565
    #   D12 = 0.0414 * 0.8011436155... = 0.03316734568364305
    #   C qd2 = 0.0414 * 0.5984721441... * 9 = 0.2229907208931342
    #   G1 = -0.406134 * 0.5984721441... = -0.2430598857735163
    dict(
        q=[2.5, -0.4],
        qd=[-3.0, 0.2],
        D=[[0.01242, 0.03316734568364305], [0.03316734568364305, 0.638]],
        Cqd=[0.0, 0.2229907208931342],
        G=[-0.2430598857735163, 0.0],
    ),
]


@pytest.mark.parametrize("case", ARM_GOLDEN, ids=lambda c: f"q={c['q']}")
def test_manipulator_golden(case):
    p = ManipulatorParams(gravity="printed")
    q, qd = np.array(case["q"]), np.array(case["qd"])
    np.testing.assert_allclose(manipulator.mass_matrix(q, p), case["D"], rtol=0, atol=GOLD_TOL)
    Cqd = manipulator.coriolis_matrix(q, qd, p) @ qd
    np.testing.assert_allclose(Cqd, case["Cqd"], rtol=0, atol=GOLD_TOL)
    np.testing.assert_allclose(manipulator.gravity(q, p), case["G"], rtol=0, atol=GOLD_TOL)
    np.testing.assert_allclose(manipulator.bias(q, qd, p), np.add(case["Cqd"], case["G"]), rtol=0, atol=GOLD_TOL)


def test_manipulator_alpha_golden():
    # the hand-computed alpha of the comment above ARM_GOLDEN
    np.testing.assert_allclose(ManipulatorParams().alpha(), [7.2556, 2.25, 1.3778, 4.5, 1.5], rtol=0, atol=GOLD_TOL)


def test_manipulator_horizontal_has_no_gravity():
    q = np.array([0.3, -1.1])
    assert np.all(manipulator.gravity(q, ManipulatorParams(gravity="horizontal")) == 0.0)


@pytest.mark.parametrize("case", CART_GOLDEN, ids=lambda c: f"q={c['q']}")
def test_vibro_cart_golden(case):
    p = VibroCartParams()
    q, qd = np.array(case["q"]), np.array(case["qd"])
    np.testing.assert_allclose(vibro_cart.mass_matrix(q, p), case["D"], rtol=0, atol=GOLD_TOL)
    Cqd = vibro_cart.coriolis_matrix(q, qd, p) @ qd
    np.testing.assert_allclose(Cqd, case["Cqd"], rtol=0, atol=GOLD_TOL)
    np.testing.assert_allclose(vibro_cart.gravity(q, p), case["G"], rtol=0, atol=GOLD_TOL)


def test_vibro_cart_coulomb_force_golden():
    # mu (M + m) g = 0.01 * 0.638 * 9.81 = 0.0625878 N
    assert VibroCartParams().coulomb_force == pytest.approx(0.0625878, abs=1e-15)


def test_vibro_cart_drive_and_normal_force_golden():
    # theta = 2.5, thd = -3, thdd = 4 (hand): cos = -0.8011436155469337, sin = 0.5984721441039565
    # P = m l (cos thdd - sin thd^2) = 0.0414 (-3.204574462187735 - 5.386249296935609)
    #   = 0.0414 * -8.590823759123344 = -0.35566010362770645
    # N = (M + m) g - m l (sin thdd + cos thd^2) = 6.25878 - 0.0414 (2.393888576415826
    #   - 7.210292539922404) = 6.25878 + 0.0414 * 4.816403963506578 = 6.458179124089173
    p = VibroCartParams()
    P = vibro_cart.drive_force(2.5, -3.0, 4.0, p)
    assert P == pytest.approx(-0.35566010362770645, abs=1e-14)
    assert vibro_cart.normal_force(2.5, -3.0, 4.0, p) == pytest.approx(6.458179124089173, abs=1e-13)


# --- identities at random states ---------------------------------------------------------------

IDENTITY_TOL = 1e-12  # round-off on O(10) sums of products


def _random_args(plant, rng, n=100):
    if plant == "manipulator":
        q = rng.uniform(-np.pi, np.pi, (n, 2))
    else:
        q = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 1, n)])
    return q, rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, (n, 2)), rng.uniform(-5, 5, (n, 2))


def _params(plant):
    """Non-trivial params for the identities (gravity, stiffness, damping all on)."""
    if plant == "manipulator":
        return ManipulatorParams(gravity="printed", fv1=0.3, fv2=0.2)
    return VibroCartParams(k=0.05, c=0.01, fv_cart=0.02)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_regressor_identity(plant):
    """Y_c(q, qd, rho, rho_dot) alpha = [D rho_dot + C rho + G]_1 (+ k theta + c theta_dot)."""
    mod = get_plant(plant).module
    p = _params(plant)
    g = p.g_eff if plant == "manipulator" else p.g
    q, qd, rho, rho_dot = _random_args(plant, np.random.default_rng(1))
    for i in range(len(q)):
        lhs = mod.regressor_c(q[i], qd[i], rho[i], rho_dot[i], g) @ p.alpha()
        row = (
            mod.mass_matrix(q[i], p) @ rho_dot[i] + mod.coriolis_matrix(q[i], qd[i], p) @ rho[i] + mod.gravity(q[i], p)
        )[0]
        if plant == "vibro-cart":
            row += p.k * q[i][0] + p.c * qd[i][0]
        assert lhs == pytest.approx(row, abs=IDENTITY_TOL)


def test_manipulator_regressor_horizontal():
    """With g = 0 the gravity columns vanish, in line with gravity='horizontal'."""
    p = ManipulatorParams()
    q, qd, rho, rho_dot = _random_args("manipulator", np.random.default_rng(2), 20)
    for i in range(len(q)):
        Y = manipulator.regressor_c(q[i], qd[i], rho[i], rho_dot[i], p.g_eff)
        assert Y[3] == 0.0 and Y[4] == 0.0
        row = (manipulator.mass_matrix(q[i], p) @ rho_dot[i] + manipulator.coriolis_matrix(q[i], qd[i], p) @ rho[i])[0]
        assert Y @ p.alpha() == pytest.approx(row, abs=IDENTITY_TOL)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_chi_identity(plant):
    """chi = passive row of D rho_dot + C rho + G + K q + F (eq 22)."""
    mod = get_plant(plant).module
    p = _params(plant)
    q, qd, rho, rho_dot = _random_args(plant, np.random.default_rng(3))
    for i in range(len(q)):
        full = (
            mod.mass_matrix(q[i], p) @ rho_dot[i]
            + mod.coriolis_matrix(q[i], qd[i], p) @ rho[i]
            + mod.gravity(q[i], p)
            + mod.friction(qd[i], p)
        )
        if plant == "vibro-cart":
            full = full + mod.stiffness(q[i], p)
        chi = mod.chi(q[i], qd[i], rho[i], rho_dot[i], p)
        assert chi.shape == (1,)
        assert chi[0] == pytest.approx(full[1], abs=IDENTITY_TOL)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_compiled_terms_are_the_matrices(plant):
    """The compiled D and h (what laws on the nominal model use, NominalModel.terms) equal
    mass_matrix and bias + K q + friction."""
    mod = get_plant(plant).module
    p = _params(plant)
    q, qd, _, _ = _random_args(plant, np.random.default_rng(4))
    out = np.empty(6)
    for i in range(len(q)):
        mod.terms(np.asarray(q[i], dtype=float), np.asarray(qd[i], dtype=float), mod.pack_params(p), out)
        h = mod.bias(q[i], qd[i], p) + mod.friction(qd[i], p)
        if plant == "vibro-cart":
            h = h + mod.stiffness(q[i], p)
        np.testing.assert_allclose(out[0:4].reshape(2, 2), mod.mass_matrix(q[i], p), rtol=0, atol=IDENTITY_TOL)
        np.testing.assert_allclose(out[4:6], h, rtol=0, atol=IDENTITY_TOL)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_mass_matrix_symmetric_positive_definite(plant):
    mod = get_plant(plant).module
    p = _params(plant)
    q, _, _, _ = _random_args(plant, np.random.default_rng(4))
    for qi in q:
        D = mod.mass_matrix(qi, p)
        assert np.array_equal(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 1e-4  # the cart's smallest is m l^2 M/(M+m) ~ 9.7e-3


@pytest.mark.parametrize("plant", list(PLANTS))
def test_passivity_skew(plant):
    """D_dot - 2 C is skew-symmetric; D_dot by central differences along qd.

    Tolerance 1e-7: central-difference error h^2 |D'''| ~ 1e-12 plus round-off eps |D| / h ~ 1e-9.
    """
    mod = get_plant(plant).module
    p = _params(plant)
    q, qd, _, _ = _random_args(plant, np.random.default_rng(5))
    h = 1e-6
    for qi, qdi in zip(q, qd):
        Ddot = (mod.mass_matrix(qi + h * qdi, p) - mod.mass_matrix(qi - h * qdi, p)) / (2 * h)
        N = Ddot - 2 * mod.coriolis_matrix(qi, qdi, p)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-7)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_bias_is_coriolis_plus_gravity(plant):
    mod = get_plant(plant).module
    p = _params(plant)
    q, qd, _, _ = _random_args(plant, np.random.default_rng(6), 20)
    for qi, qdi in zip(q, qd):
        np.testing.assert_allclose(
            mod.bias(qi, qdi, p), mod.coriolis_matrix(qi, qdi, p) @ qdi + mod.gravity(qi, p), rtol=0, atol=IDENTITY_TOL
        )


@pytest.mark.parametrize("plant", list(PLANTS))
def test_forward_dynamics_solves_eq(plant):
    """D qdd + C qd + G (+K q) + F + tau_d = [tau, 0] for the returned qdd."""
    mod = get_plant(plant).module
    p = _params(plant)
    q, qd, _, _ = _random_args(plant, np.random.default_rng(7), 20)
    for qi, qdi in zip(q, qd):
        tau, t = 0.7, 1.3
        qdd = mod.forward_dynamics(qi, qdi, tau, t, p)
        lhs = mod.mass_matrix(qi, p) @ qdd + mod.bias(qi, qdi, p) + mod.friction(qdi, p) + mod.disturbance(t, p)
        if plant == "vibro-cart":
            lhs = lhs + mod.stiffness(qi, p)
        np.testing.assert_allclose(lhs, [tau, 0.0], rtol=0, atol=1e-12)


def test_disturbance_golden():
    # tau_d(t) = [a1 sin t, a2 sin t], a1 = a2 = 0.2: at t = pi/2 it is [0.2, 0.2]
    for p in (ManipulatorParams(), VibroCartParams()):
        mod = manipulator if isinstance(p, ManipulatorParams) else vibro_cart
        np.testing.assert_allclose(mod.disturbance(np.pi / 2, p), [0.2, 0.2], rtol=0, atol=1e-15)


def test_friction_golden():
    # Fv qd + Fc sgn(qd) with fv = 0.1, c = 0.02: qd = [2, -3] -> [0.22, -0.32]
    p = ManipulatorParams(fv1=0.1, fv2=0.1)
    np.testing.assert_allclose(manipulator.friction([2.0, -3.0], p), [0.22, -0.32], atol=1e-15)
    # cart: [c thd, fv x_dot + mu (M + m) g sgn(x_dot)], c = 0.01, fv = 0.02: qd = [2, -1]
    pc = VibroCartParams(c=0.01, fv_cart=0.02)
    np.testing.assert_allclose(vibro_cart.friction([2.0, -1.0], pc), [0.02, -0.02 - 0.0625878], atol=1e-15)


# --- validation --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "cls,field",
    [
        (ManipulatorParams, "m1"),
        (ManipulatorParams, "I2"),
        (ManipulatorParams, "lc1"),
        (VibroCartParams, "M"),
        (VibroCartParams, "m"),
        (VibroCartParams, "l"),
    ],
)
def test_negative_mass_or_length_rejected(cls, field):
    with pytest.raises(ConfigError) as exc:
        cls(**{field: -1.0})
    msg = str(exc.value)
    assert "\n" not in msg
    assert f".{field} = -1.0" in msg


@pytest.mark.parametrize(
    "cls,field",
    [
        (ManipulatorParams, "c1"),
        (ManipulatorParams, "fv2"),
        (VibroCartParams, "mu"),
        (VibroCartParams, "k"),
    ],
)
def test_negative_friction_rejected(cls, field):
    with pytest.raises(ConfigError, match=field):
        cls(**{field: -0.01})


@pytest.mark.parametrize("cls,field", [(ManipulatorParams, "m2"), (VibroCartParams, "g")])
def test_non_finite_rejected(cls, field):
    with pytest.raises(ConfigError, match=field):
        cls(**{field: float("nan")})


def test_bad_modes_name_the_allowed_values():
    with pytest.raises(ConfigError, match="horizontal, printed"):
        ManipulatorParams(gravity="sideways")
    with pytest.raises(ConfigError, match="contact, coulomb"):
        VibroCartParams(friction_model="viscous")


def test_params_are_frozen():
    p = ManipulatorParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m1 = 3.0  # type: ignore[misc]


def test_rod_inertia_variant():
    p = ManipulatorParams.rod_inertia()
    assert p.I1 == pytest.approx(0.375) and p.I2 == pytest.approx(0.375)  # 2 * 1.5^2 / 12


def test_unknown_plant_names_allowed():
    with pytest.raises(ConfigError) as exc:
        get_plant("pendubot")
    msg = str(exc.value)
    assert "\n" not in msg
    assert "pendubot" in msg and "manipulator" in msg and "vibro-cart" in msg


@pytest.mark.parametrize("plant", list(PLANTS))
def test_addresses_follow_joint_names(plant):
    pl = get_plant(plant)
    model = pl.load_model()
    qadr, vadr = pl.addresses(model)
    import mujoco

    for name, a in zip(pl.joints, vadr):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert model.jnt_dofadr[jid] == a
    assert len(set(vadr.tolist())) == 2
