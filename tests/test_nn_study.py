"""The NN study's tools (umsnn_mj.studies.nn): replay, least squares, alignment, gradient law."""

import numpy as np
import pytest

from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.runner import simulate
from umsnn_mj.studies import nn

SCALED = [
    "controller.rbf_layout=random",
    "controller.n_nodes=20",
    "controller.rbf_span=1",
    "controller.rbf_width=1",
    "controller.rbf_offset=-0.000367,0.0254,0.000958,-0.000553,1.57,-11,0.501,-0.885,-0.000837,-0.453",
    "controller.rbf_scale=0.00113,0.0254,0.00354,0.0055,1.57,10.9,0.658,1.12,1.11,2.29",
]


@pytest.fixture(scope="module")
def short_run():
    cfg = apply_overrides(
        get_preset("manipulator"), ["sim.duration=1.0", "controller.Upsilon=50", "controller.W_N=0.5", *SCALED]
    )
    return cfg, simulate(cfg, keep=True)


def test_replay_reproduces_the_logged_chi_hat(short_run):
    # W_hat is not logged: the replay with the readable law's step must give the chi_hat the
    # compiled loop logged (same equations; sums in another order), ball projection included
    cfg, r = short_run
    phi = nn.basis_matrix(nn.z_array(r.topics), cfg.controller)
    W, dW = nn.replay_law(cfg, phi, r.topics["/errors"]["delta"][:, 1])
    logged = r.topics["/nn"]["chi_hat"]
    assert np.max(np.abs(logged)) > 1e-3  # the case is not trivial
    np.testing.assert_allclose(np.sum(W * phi, axis=1), logged, rtol=1e-9, atol=1e-12)
    assert np.max(np.sum(W * W, axis=1)) <= 0.5 * (1 + 1e-12)  # the ball binds, and holds


def test_z_range_maps_onto_the_unit_cube(short_run):
    _, r = short_run
    z = nn.z_array(r.topics)
    zr = nn.z_range(z)
    s = (z - np.array(zr["offset"])) / np.array(zr["scale"])
    assert np.all(np.abs(s).max(axis=0) < 1.01)  # up to the 3-digit rounding


def test_least_squares_exact_and_in_the_ball():
    rng = np.random.default_rng(0)
    phi = rng.uniform(size=(400, 6))
    W_true = rng.normal(size=6)
    chi = phi @ W_true
    assert nn.least_squares(phi, chi)["ratio"] < 1e-10
    ratios = []
    for W_N in (0.01, 0.1, 1.0):
        fit = nn.least_squares(phi, chi, W_N=W_N)
        assert fit["w_norm2"] <= W_N * (1 + 1e-9)
        ratios.append(fit["ratio"])
    assert ratios[0] > ratios[1] > ratios[2]  # a bigger ball fits better


def test_alignment_of_a_gradient_step_is_one():
    rng = np.random.default_rng(1)
    phi = rng.uniform(size=(200, 5))
    chi, chi_hat = rng.normal(size=200), rng.normal(size=200)
    dW = 0.3 * phi * (chi - chi_hat)[:, None]
    a = nn.alignment(phi, chi, chi_hat, dW, Upsilon=0.3, delta_n=chi, beta=0.0)
    assert a["cos_mean"] == pytest.approx(1.0) and a["cos_positive_share"] == 1.0
    assert a["cos_integrated"] == pytest.approx(1.0)
    b = nn.alignment(phi, chi, chi_hat, -dW, Upsilon=0.3, delta_n=chi, beta=0.0)
    assert b["cos_mean"] == pytest.approx(-1.0)


def test_gradient_law_learns_a_realisable_target():
    rng = np.random.default_rng(2)
    phi = rng.uniform(size=(20000, 4))
    chi = phi @ np.array([1.0, -2.0, 0.5, 3.0])
    hat = nn.gradient_law(phi, chi, gain=100.0, dt=1e-3)
    assert nn.rel_error(chi[-5000:], hat[-5000:]) < 1e-3
    capped = nn.gradient_law(phi, chi, gain=100.0, dt=1e-3, W_N=1.0)
    assert nn.rel_error(chi[-5000:], capped[-5000:]) > 0.3  # the ball keeps W short of W*


def test_basis_matrix_is_the_laws_basis():
    cfg = apply_overrides(get_preset("manipulator"), SCALED)
    from umsnn_mj.control import rbf

    ctrl = nn._law(cfg)
    z = np.random.default_rng(3).normal(size=(5, 10))
    want = np.array(
        [rbf.basis(rbf.scaled(zi, ctrl.z_offset, ctrl.z_scale), ctrl.centres, cfg.controller.rbf_width) for zi in z]
    )
    np.testing.assert_allclose(nn.basis_matrix(z, cfg.controller), want, rtol=1e-12)


def test_nonnegative_floor_by_hand():
    chi = np.array([1.0, -2.0, 2.0, 0.0])
    assert nn.nonnegative_floor(chi) == pytest.approx(2.0 / 3.0)  # sqrt(4 / 9)


def test_chi_hat_stays_nonnegative_while_delta_n_does(short_run):
    # the mechanism behind nn_rel_error >= the floor: the passive link lags (delta_n >= 0), so
    # eq (40e) from W_hat(0) = 0 only ever adds positive multiples of phi > 0
    cfg, r = short_run
    dn = r.topics["/errors"]["delta"][:, 1]
    assert np.all(dn >= 0)
    phi = nn.basis_matrix(nn.z_array(r.topics), cfg.controller)
    W, _ = nn.replay_law(cfg, phi, dn)
    assert W.min() >= 0 and r.topics["/nn"]["chi_hat"].min() >= 0


def test_analyse_short_run_is_consistent():
    cfg = apply_overrides(get_preset("manipulator"), ["sim.duration=0.5", "controller.Upsilon=50", *SCALED])
    res = nn.analyse(cfg, ls_balls=(10.0,), keep_series=True)
    assert res["replay_max_abs_diff"] < 1e-9
    assert 0 <= res["ls_ratio"] <= res["ls_ratio_in_ball"]["10.0"] <= 1.0 + 1e-12
    assert res["delta_n_nonnegative_share"] == 1.0 and res["chi_hat_min"] >= 0
    assert res["metrics"]["nn_rel_error"] >= res["ratio_floor_nonnegative"]
    assert len(res["series"]["t"]) == 500 and res["without_nn"]["max_abs_dq"] >= 0
    assert nn.claim_text(res).startswith("no: ")
