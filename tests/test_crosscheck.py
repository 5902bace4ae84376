"""The cross-check (MuJoCo vs the paper's equations) and its command line."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from umsnn_mj import crosscheck as cc
from umsnn_mj.cli import main
from umsnn_mj.errors import ConfigError, ModelError, ToleranceError
from umsnn_mj.plants import PLANTS, get_plant
from umsnn_mj.plants.manipulator import ManipulatorParams


def _failed(result):
    return [r for r in result["rows"] if not r["passed"]]


@pytest.mark.parametrize("plant", list(PLANTS))
def test_random_states_pass(plant):
    res = cc.check_random_states(plant, n_states=100, seed=3)
    assert not _failed(res), cc.format_table([res])
    assert len(res["rows"]) == 8  # 4 comparisons x gravity on/off
    assert all(r["tol"] == cc.TOL_TERMS for r in res["rows"])


def test_random_states_are_seeded():
    a = cc.check_random_states("vibro-cart", n_states=100, seed=5)
    b = cc.check_random_states("vibro-cart", n_states=100, seed=5)
    assert a == b


def test_random_states_detect_a_wrong_model(monkeypatch):
    """A 1 % error in one link's inertia must show up far above the 1e-8 tolerance."""
    from umsnn_mj.plants import manipulator

    true_mass_matrix = manipulator.mass_matrix

    def wrong(q, p):
        return true_mass_matrix(q, dataclasses.replace(p, I2=p.I2 * 1.01))

    monkeypatch.setattr(manipulator, "mass_matrix", wrong)
    res = cc.check_random_states("manipulator", n_states=100)
    assert {r["check"] for r in _failed(res)} >= {"mass matrix", "forward accel"}


@pytest.mark.slow
@pytest.mark.parametrize("plant", list(PLANTS))
def test_trajectories_pass(plant):
    res = cc.check_trajectories(plant, duration=1.6, dts=(2e-2, 1e-2, 5e-3, 2.5e-3))
    assert not _failed(res), cc.format_table([res])
    orders = {r["case"]: r["error"] for r in res["rows"] if r["check"] == "order"}
    assert orders["smooth, per RK4 stage"] > 3.5
    assert 0.8 < orders["smooth, held per step"] < 1.3


def test_stick_slip_integrator_sticks_and_matches_plain_ode():
    """Huge Coulomb friction: nothing moves. No friction: the plain ODE, exactly the same."""
    from umsnn_mj.plants import manipulator

    p = ManipulatorParams(c1=0.0, c2=0.0, a1=0.0, a2=0.0)
    y0 = np.array([0.09, -0.09, 0.0, 0.0])
    grid = np.linspace(0.0, 1.0, 6)
    held, _ = cc.integrate_stick_slip(
        manipulator, p, [100.0, 100.0], lambda t: 2 * np.sin(t), y0, grid, with_disturbance=False
    )
    assert np.array_equal(held, np.tile(y0, (len(grid), 1)))
    free, n_events = cc.integrate_stick_slip(
        manipulator, p, [0.0, 0.0], lambda t: 2 * np.sin(t), y0, grid, with_disturbance=False
    )
    assert n_events == 0
    from scipy.integrate import solve_ivp

    def f(t, y):
        return np.concatenate(
            [
                y[2:],
                manipulator.forward_dynamics(
                    y[:2], y[2:], 2 * np.sin(t), t, p, with_friction=False, with_disturbance=False
                ),
            ]
        )

    sol = solve_ivp(f, (0, 1), y0, method="DOP853", rtol=1e-12, atol=1e-13, t_eval=grid)
    np.testing.assert_allclose(free, sol.y.T, atol=1e-10)  # both integrate to ~1e-12


@pytest.mark.slow
def test_cart_friction_pass():
    settings = cc.CART_SETTINGS[:1] + cc.CART_SETTINGS[-1:]  # the two checked ones
    res = cc.check_cart_friction(duration=3.0, settings=settings)
    assert not _failed(res), cc.format_table([res])
    models = res["details"]["models"]
    default = models["contact as shipped (default)"]
    # below the limit the cart must not creep; above it it must travel forward
    assert abs(default["sub-threshold"]["drift"]) < cc.TOL_DRIFT
    assert default["supra-threshold"]["x_end"] > 1e-3
    assert models["analytic stick-slip, N contact"]["supra-threshold"]["slips"] > 0
    motions = res["details"]["motions"]
    assert motions["sub-threshold"]["max_drive_over_limit"] < 1.0
    assert motions["supra-threshold"]["max_drive_over_limit"] > 1.5
    # one cycle of the default theta_d: the cart and the stick-slip model (x_d's) agree to 3 %
    cyc = default["default cycle"]
    assert 0.0595 < cyc["analytic_x_end"] < 0.0805  # m; measured 6.99 cm
    assert abs(cyc["rel_diff_vs_analytic"]) < cc.TOL_CYCLE_REL  # measured +1.48 % (box, RK4: +1.69 %)
    assert cyc["slips"] == 2  # the breakaway and the reversal


def test_cross_check_and_x_d_use_one_integrator():
    """The cross-check's analytic cart is x_d's integrator on the same grid: the same bits."""
    from umsnn_mj.plants.vibro_cart import VibroCartParams
    from umsnn_mj.sim.reference import CartReferenceConfig, cart_reference

    p = VibroCartParams(a2=0.0)
    r = cc.analytic_stick_slip_cart(cc.ReferenceMotion(), p, 6.6, normal="contact")
    x_d = cart_reference(r["t"], (np.pi / 3, 0.0), CartReferenceConfig(), p).q_d[:, 1]
    np.testing.assert_array_equal(r["x"], x_d)


def test_analytic_stick_slip_cart_sticks_below_limit():
    from umsnn_mj.plants.vibro_cart import VibroCartParams

    p = VibroCartParams()
    for normal in ("contact", "constant"):
        r = cc.analytic_stick_slip_cart(cc.cart_motions(p)["sub-threshold"], p, 2.0, normal=normal)
        assert r["x_end"] == 0.0 and r["slips"] == 0


def test_prescribed_motion_derivatives():
    """theta_dot and theta_ddot of PendulumMotion are the derivatives of theta (central FD)."""
    mo = cc.PendulumMotion(Q=2.0, beta=0.5)
    h = 1e-5
    for t in (0.1, 0.5, 0.99, 1.7, 3.2):
        th_p, thd_p, _ = mo(t + h)
        th_m, thd_m, _ = mo(t - h)
        _, thd, thdd = mo(t)
        assert (th_p - th_m) / (2 * h) == pytest.approx(thd, abs=1e-8)  # FD error h^2 ~ 1e-10
        assert (thd_p - thd_m) / (2 * h) == pytest.approx(thdd, abs=1e-7)
    assert mo(0.0) == (0.0, 0.0, 0.0)


def test_write_json_is_valid_and_leaves_no_temp(tmp_path):
    out = tmp_path / "sub" / "x.json"
    cc.write_json(out, {"a": float("nan"), "b": np.float64(1.5), "c": np.arange(3), "d": float("inf")})
    assert json.loads(out.read_text()) == {"a": None, "b": 1.5, "c": [0, 1, 2], "d": None}
    assert [p.name for p in out.parent.iterdir()] == ["x.json"]


def test_n_states_below_100_rejected():
    with pytest.raises(ConfigError, match=">= 100"):
        cc.crosscheck_cli(plants=["manipulator"], n_states=99)


def test_tolerance_exceeded_raises_one_line(monkeypatch, capsys):
    # the tolerance is read in the module of its check: round-off alone now exceeds it
    monkeypatch.setattr(cc.states, "TOL_TERMS", 0.0)
    monkeypatch.setattr(
        cc,
        "check_trajectories",
        lambda *a, **k: {"plant": "manipulator", "check": "trajectories", "rows": [], "details": {}},
    )
    with pytest.raises(ToleranceError) as exc:
        cc.crosscheck_cli(plants=["manipulator"], n_states=100)
    assert "exceeded" in str(exc.value) and "\n" not in str(exc.value)
    assert "FAIL" in capsys.readouterr().out
    # and through the command line: exit 1, one line on stderr
    assert main(["crosscheck", "manipulator", "--states", "100"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "exceeded" in err


# --- the command line --------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_crosscheck_manipulator_writes_json(tmp_path, capsys):
    out = tmp_path / "out.json"
    assert main(["crosscheck", "manipulator", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mass matrix" in text and "pass" in text and "FAIL" not in text
    data = json.loads(out.read_text())
    assert data["passed"] is True and data["plants"] == ["manipulator"]
    assert {r["check"] for r in data["results"]} == {"random_states", "trajectories"}
    rows = [row for r in data["results"] for row in r["rows"]]
    assert rows and all(row["passed"] for row in rows)


def test_cli_unknown_plant(capsys):
    assert main(["crosscheck", "pendubot"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "manipulator" in err and "vibro-cart" in err


def test_cli_too_few_states(capsys):
    assert main(["crosscheck", "manipulator", "--states", "10"]) != 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "100" in err


def test_unknown_plant_in_api():
    with pytest.raises(ConfigError, match="allowed manipulator, vibro-cart"):
        cc.run_checks(plants=["pendubot"])


@pytest.mark.parametrize("plant", list(PLANTS))
def test_malformed_mjcf(tmp_path, plant):
    bad = tmp_path / "broken.xml"
    bad.write_text("<mujoco><worldbody><body name='a'>\n<geom type='sphere'\n</mujoco>")
    with pytest.raises(ModelError) as exc:
        get_plant(plant).load_model(path=bad)
    assert "\n" not in str(exc.value) and "broken.xml" in str(exc.value)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_mjcf_without_the_plants_elements(tmp_path, plant):
    """Valid XML without the plant's named bodies: a one-line ModelError naming what is missing."""
    other = tmp_path / "other.xml"
    other.write_text(
        "<mujoco><worldbody><body name='x'><joint name='j'/><geom type='sphere' size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ModelError) as exc:
        get_plant(plant).load_model(path=other)
    assert "\n" not in str(exc.value) and "no body named" in str(exc.value)


@pytest.mark.parametrize("plant", list(PLANTS))
def test_missing_mjcf(tmp_path, plant):
    with pytest.raises(ModelError) as exc:
        get_plant(plant).load_model(path=tmp_path / "nope.xml")
    assert "not found" in str(exc.value) and "\n" not in str(exc.value)
