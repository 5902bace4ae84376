"""The cart's numerics: contact geometries and solver options of load_model, the study's judge and
outputs on a tiny grid, and that the shipped default stays within tolerance of the reference."""

import json

import mujoco
import numpy as np
import pytest

from umsnn_mj.errors import ConfigError
from umsnn_mj.plants import vibro_cart
from umsnn_mj.plants.vibro_cart import VibroCartParams
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.studies import cart_numerics as cn


@pytest.mark.parametrize("contact,ncon", [("box", 4), ("spheres", 2), ("capsule", 2), ("sphere", 1)])
def test_contact_geometries_touch_the_floor_with_mu(contact, ncon):
    p = VibroCartParams(mu=0.02)
    model = vibro_cart.load_model(p, contact=contact, timestep=2e-4, integrator="euler")
    data = mujoco.MjData(model)
    for _ in range(200):  # settled on the floor (at t = 0 a sphere's distance rounds to +1e-17)
        mujoco.mj_step(model, data)
    assert data.ncon == ncon
    names = vibro_cart.cart_contact_geoms(model)
    assert (names == ["cart"]) == (contact == "box")
    for name in names:
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert model.geom_friction[g][0] == pytest.approx(p.mu, abs=1e-12)
    # the cart's mass is the parameter's whatever collides (the added geoms carry no mass)
    cart = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cart")
    assert model.body_mass[cart] == pytest.approx(p.M, abs=1e-12)


def test_contact_geometry_rests_at_the_same_height_to_the_soft_contact_sinkage():
    """The cart (slide z) settles within 0.5 mm of z = 0 whatever touches the floor: the geometries
    put their lowest point at the box's bottom face; the rest is the soft contact's sinkage
    (measured 8e-5 m box, 3e-4 m one sphere)."""
    for contact in vibro_cart.CONTACTS:
        model = vibro_cart.load_model(None, contact=contact, timestep=2e-4, integrator="euler")
        data = mujoco.MjData(model)
        for _ in range(2500):
            mujoco.mj_step(model, data)
        z = data.qpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "cart_z")]
        assert -5e-4 < z <= 0.0, (contact, z)


def test_numerics_options_and_their_errors():
    model = vibro_cart.load_model(None, iterations=7, tolerance=1e-6, contact="sphere")
    assert model.opt.iterations == 7 and model.opt.tolerance == 1e-6
    with pytest.raises(ConfigError, match="allowed box"):
        vibro_cart.load_model(None, contact="wheel")
    with pytest.raises(ConfigError, match="integer >= 1"):
        vibro_cart.load_model(None, iterations=0)
    with pytest.raises(ConfigError, match="tolerance"):
        vibro_cart.load_model(None, tolerance=float("nan"))
    with pytest.raises(ConfigError, match="no floor contact"):
        vibro_cart.load_model(VibroCartParams(friction_model="coulomb"), contact="box")


def test_shipped_default_is_the_study_default():
    """The MJCF's numerics and the preset's integrator are the study's DEFAULT."""
    assert cn.mjcf_setting() == cn.DEFAULT
    assert get_preset("vibro-cart").sim.integrator == cn.DEFAULT.integrator
    assert cn.DEFAULT in cn.GRID and cn.REFERENCE in cn.GRID


def _row(**kw):
    row = {
        "travel_cm": 7.11,
        "theta_err_max": 6.7e-5,
        "tau_min": -0.655,
        "tau_max": 0.347,
        "creep_drift_m": 1e-10,
        "creep_excursion_m": 2.5e-6,
        "supra_travel_err": 1e-6,
        "supra_travel_tol": 1e-4,
        "cycle_travel_rel": 0.017,
        "diverged": False,
    }
    row.update(kw)
    return row


def test_judge_applies_each_tolerance():
    reference = _row()
    assert cn.judge(_row(), reference) == []
    assert cn.judge(_row(travel_cm=7.11 * 1.009), reference) == []
    assert cn.judge(_row(travel_cm=7.11 * 1.011), reference) == ["travel_cm"]
    assert cn.judge(_row(theta_err_max=6.7e-5 * 1.3), reference) == ["theta_err_max"]
    assert cn.judge(_row(tau_max=0.347 + 0.011), reference) == ["tau_max"]  # 1 % of the 1.0 N m range
    assert cn.judge(_row(creep_drift_m=2e-8), reference) == ["creep_drift_m"]
    assert cn.judge(_row(supra_travel_err=2e-4), reference) == ["supra_travel_err"]
    assert cn.judge(_row(diverged=True), reference) == ["diverged"]
    assert cn.judge(_row(travel_cm=None), reference) == []  # not measured (short runs): not judged


@pytest.mark.slow
def test_study_on_a_tiny_grid_writes_its_table(tmp_path, capsys):
    study = cn.run_study(
        grid=cn.QUICK_GRID,
        duration=0.05,
        creep_duration=3.0,
        supra_duration=0.0,
        cycle=False,
        repeats=1,
        bare_steps=200,
        progress=None,
    )
    rows = study["rows"]
    assert [r["setting"] for r in rows] == [s.label for s in cn.QUICK_GRID]
    for r in rows:
        assert r["contacts"] == 4 and r["bare_us"] > 0 and r["cpu_per_sim_s"] > 0
        assert r["creep_drift_m"] < 1e-8  # below the friction limit nothing creeps
        assert r["within"]
    assert study["cheapest_within"] in {s.label for s in cn.QUICK_GRID}
    out = tmp_path / "study"
    paths = cn.write_outputs(study, out)
    assert [p.name for p in paths] == list(cn.OUTPUTS)
    assert json.loads((out / "cart_numerics.json").read_text())["rows"][0]["setting"] == cn.REFERENCE.label
    md = (out / "cart_numerics.md").read_text()
    assert md.startswith("| setting |") and cn.REFERENCE.label in md
    assert (out / "cart_numerics.csv").read_text().count("\n") == len(rows) + 1
    cn.write_outputs(study, out)  # its own folder: rewritten
    (out / "mine.txt").write_text("a user's file")
    with pytest.raises(ConfigError, match="did not write"):
        cn.write_outputs(study, out)
    assert (out / "mine.txt").read_text() == "a user's file"


@pytest.mark.slow
def test_default_numerics_stay_within_tolerance_of_the_reference():
    """One 6.6 s cycle of the default preset with the reference numerics (RK4, box, elliptic,
    noslip 20) and with the shipped default: travel within 1 %, theta error within 25 %, torque
    range within 1 % (the study's TOLERANCES)."""
    reference = cn.closed_loop(cn.REFERENCE, duration=6.6)
    new = cn.closed_loop(cn.DEFAULT, duration=6.6)
    assert cn.judge(new, reference) == []
    assert reference["travel_cm"] == pytest.approx(7.11, abs=0.005)  # cm; measured 7.1087
    assert abs(new["travel_cm"] / reference["travel_cm"] - 1) < 0.01  # measured -0.007 %
    assert np.isfinite(new["theta_err_max"]) and new["theta_err_max"] < 1e-4  # rad; measured 5.9e-5


@pytest.mark.slow
def test_bench_prints_wall_time_per_simulated_second(capsys):
    from umsnn_mj.bench import bench_cli

    assert bench_cli(steps=2000, processes=False) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if "loop+log 1 kHz" in ln and "(step " in ln]
    assert [ln.split()[0] for ln in lines] == ["manipulator", "vibro-cart"]
    cart = lines[1].split()
    assert float(cart[cart.index("loop") + 1]) > 0 and "(step 2e-05 s)" in lines[1]


def test_cli_refuses_a_folder_it_did_not_write_before_running(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    from umsnn_mj.cli import main

    assert main(["study", "cart-numerics", "--quick", "--out", str(tmp_path)]) == 2  # one line, at once
    assert (tmp_path / "notes.txt").read_text() == "mine" and len(list(tmp_path.iterdir())) == 1
