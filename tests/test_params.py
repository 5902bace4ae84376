"""The MJCF files and the parameter dataclasses are one truth.

The shipped XML is compiled as it is (``mujoco.MjModel.from_xml_path``, not
through ``load_model``) and its masses, COM positions, inertias, damping,
stiffness, frictionloss and friction coefficients are compared with the
dataclass defaults; then ``load_model`` with non-default parameters must give
a compiled model that follows them.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import umsnn_mj
from umsnn_mj.models import models_dir
from umsnn_mj.plants import manipulator, vibro_cart
from umsnn_mj.plants.manipulator import ManipulatorParams
from umsnn_mj.plants.vibro_cart import VibroCartParams

# MJCF stores decimals that are the dataclass values; float32-free compile: 1e-12 is round-off.
TOL = 1e-12


def _id(model, kind, name):
    i = mujoco.mj_name2id(model, kind, name)
    assert i >= 0, f"no {kind} named {name!r}"
    return i


def _body(model, name):
    return _id(model, mujoco.mjtObj.mjOBJ_BODY, name)


def _joint(model, name):
    return _id(model, mujoco.mjtObj.mjOBJ_JOINT, name)


def _geom(model, name):
    return _id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def _dof(model, name):
    return model.jnt_dofadr[_joint(model, name)]


def _raw(filename):
    return mujoco.MjModel.from_xml_path(str(models_dir() / filename))


# --- manipulator -------------------------------------------------------------------------------


def _check_manipulator(model, p: ManipulatorParams):
    for link, m, lc, inertia in (("link1", p.m1, p.lc1, p.I1), ("link2", p.m2, p.lc2, p.I2)):
        b = _body(model, link)
        assert model.body_mass[b] == pytest.approx(m, abs=TOL)
        np.testing.assert_allclose(model.body_ipos[b], [lc, 0.0, 0.0], atol=TOL)
        # the hinge axis is z and the inertia frame is the body frame: izz is the paper's I
        np.testing.assert_allclose(model.body_iquat[b], [1.0, 0.0, 0.0, 0.0], atol=TOL)
        assert model.body_inertia[b][2] == pytest.approx(inertia, abs=TOL)
    np.testing.assert_allclose(model.body_pos[_body(model, "link2")], [p.l1, 0.0, 0.0], atol=TOL)
    for joint, fv, c in (("shoulder", p.fv1, p.c1), ("elbow", p.fv2, p.c2)):
        j = _joint(model, joint)
        np.testing.assert_allclose(model.jnt_axis[j], [0.0, 0.0, 1.0], atol=TOL)
        assert model.dof_damping[_dof(model, joint)] == pytest.approx(fv, abs=TOL)
        assert model.dof_frictionloss[_dof(model, joint)] == pytest.approx(c, abs=TOL)
        assert model.jnt_stiffness[j] == 0.0  # eq (50) has no spring
    assert model.nu == 1
    act = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, manipulator.ACTUATOR)
    assert model.actuator_trnid[act][0] == _joint(model, "shoulder")
    assert model.actuator_gear[act][0] == 1.0
    # geoms carry no mass: the explicit <inertial> is the whole truth
    assert model.body_subtreemass[0] == pytest.approx(p.m1 + p.m2, abs=TOL)


def test_manipulator_mjcf_matches_defaults():
    model = _raw(manipulator.MJCF_FILE)
    p = ManipulatorParams()
    _check_manipulator(model, p)
    # default gravity "horizontal": along -z, normal to the arm's plane
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -p.g], atol=TOL)
    assert model.site_pos[_id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")][0] == pytest.approx(p.l2)
    assert model.ncam >= 1


def test_manipulator_load_model_follows_params():
    p = ManipulatorParams.rod_inertia(
        gravity="printed", fv1=0.1, fv2=0.05, c1=0.03, c2=0.01, m2=2.5, l1=1.2, lc1=0.6, lc2=0.7
    )
    assert p.I1 == pytest.approx(2.0 * 1.2**2 / 12)
    model = manipulator.load_model(p)
    _check_manipulator(model, p)
    # "printed" gravity lies in the arm's plane, along -y
    np.testing.assert_allclose(model.opt.gravity, [0.0, -p.g, 0.0], atol=TOL)


def test_manipulator_rod_inertia_is_0375():
    model = manipulator.load_model(ManipulatorParams.rod_inertia())
    for link in ("link1", "link2"):
        assert model.body_inertia[_body(model, link)][2] == pytest.approx(0.375, abs=TOL)


def test_manipulator_load_model_timestep_integrator():
    model = manipulator.load_model(None, timestep=5e-4, integrator="euler")
    assert model.opt.timestep == 5e-4
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER


# --- vibro-cart --------------------------------------------------------------------------------


def _check_cart(model, p: VibroCartParams, *, contact: bool):
    cart, pend = _body(model, "cart"), _body(model, "pendulum")
    assert model.body_mass[cart] == pytest.approx(p.M, abs=TOL)
    assert model.body_mass[pend] == pytest.approx(p.m, abs=TOL)
    np.testing.assert_allclose(model.body_ipos[pend], [0.0, 0.0, p.l], atol=TOL)
    # a point mass: MuJoCo needs a positive inertia; 1e-12 is 8e-11 of m l^2
    assert 0.0 < model.body_inertia[pend][1] <= 1e-12
    hinge = _joint(model, "pendulum")
    np.testing.assert_allclose(model.jnt_axis[hinge], [0.0, -1.0, 0.0], atol=TOL)
    assert model.jnt_stiffness[hinge] == pytest.approx(p.k, abs=TOL)
    assert model.dof_damping[_dof(model, "pendulum")] == pytest.approx(p.c, abs=TOL)
    assert model.dof_damping[_dof(model, "cart_x")] == pytest.approx(p.fv_cart, abs=TOL)
    np.testing.assert_allclose(model.geom_pos[_geom(model, "bob")], [0.0, 0.0, p.l], atol=TOL)
    assert model.body_subtreemass[0] == pytest.approx(p.M + p.m, abs=TOL)
    act = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, vibro_cart.ACTUATOR)
    assert model.actuator_trnid[act][0] == hinge
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -p.g], atol=TOL)
    if contact:
        # Coulomb friction through floor contact; MuJoCo takes the larger of the two geoms
        for g in ("cart", "floor", *vibro_cart.cart_contact_geoms(model)):
            assert model.geom_friction[_geom(model, g)][0] == pytest.approx(p.mu, abs=TOL)
        assert model.dof_frictionloss[_dof(model, "cart_x")] == 0.0
        assert _joint(model, "cart_z") >= 0
    else:
        assert model.dof_frictionloss[_dof(model, "cart_x")] == pytest.approx(p.coulomb_force, abs=TOL)
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "cart_z") == -1
        for g in ("cart", "floor"):
            gid = _geom(model, g)
            assert model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0


def test_vibro_cart_mjcf_matches_defaults():
    model = _raw(vibro_cart.MJCF_FILES["contact"])
    _check_cart(model, VibroCartParams(), contact=True)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    # no noslip: with the elliptic cone the cart numerics study measures the same travel and creep
    assert model.opt.noslip_iterations == 0
    assert vibro_cart.cart_contact_geoms(model) == ["cart_contact0", "cart_contact1"]  # two spheres
    assert model.ncam >= 1


def test_vibro_cart_reference_mjcf_matches_defaults():
    """The reference numerics (RK4, box corners, noslip 20) as an MJCF: the same plant."""
    from umsnn_mj.studies.cart_numerics import REFERENCE_MJCF

    model = _raw(REFERENCE_MJCF)
    _check_cart(model, VibroCartParams(), contact=True)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.noslip_iterations == 20
    assert vibro_cart.cart_contact_geoms(model) == ["cart"]


def test_vibro_cart_coulomb_mjcf_matches_defaults():
    model = _raw(vibro_cart.MJCF_FILES["coulomb"])
    _check_cart(model, VibroCartParams(friction_model="coulomb"), contact=False)


@pytest.mark.parametrize("friction_model", ["contact", "coulomb"])
def test_vibro_cart_load_model_follows_params(friction_model):
    p = VibroCartParams(
        M=0.7, m=0.2, l=0.25, mu=0.02, k=0.1, c=0.05, fv_cart=0.03, g=9.7, friction_model=friction_model
    )
    model = vibro_cart.load_model(p)
    _check_cart(model, p, contact=friction_model == "contact")


def test_vibro_cart_cone_and_noslip_arguments():
    model = vibro_cart.load_model(None, cone="pyramidal", noslip_iterations=0)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert model.opt.noslip_iterations == 0


def test_cart_rests_on_floor():
    """The contact model's cart touches the floor at rest, so the normal force can act."""
    model = vibro_cart.load_model()
    data = mujoco.MjData(model)
    for _ in range(2000):
        mujoco.mj_step(model, data)
    assert data.ncon >= 1
    # normal force ~ (M + m) g at rest (soft contact settles within 0.4 s; 1 % covers the tail)
    f = np.zeros(6)
    total = 0.0
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, f)
        total += f[0]
    assert total == pytest.approx(VibroCartParams().coulomb_force / 0.01, rel=1e-2)


# --- the motors' torque range ------------------------------------------------------------------

# N m: the ctrlrange of each shipped motor (MuJoCo clamps ctrl to it; dm_control's action_spec
# reports it). Above every default preset's peak |tau| (arm 8.13 N m in 60 s; cart 0.86 N m in
# 6.6 s, both friction models), so the default runs are the same with and without it.
MOTOR_RANGE = {"manipulator.xml": 100.0, "vibro_cart.xml": 2.0, "vibro_cart_coulomb.xml": 2.0}


@pytest.mark.parametrize("filename", sorted(MOTOR_RANGE))
def test_motor_range_is_limited(filename):
    r = MOTOR_RANGE[filename]
    module = manipulator if filename == manipulator.MJCF_FILE else vibro_cart
    friction = {"vibro_cart.xml": "contact", "vibro_cart_coulomb.xml": "coulomb"}.get(filename)
    loaded = module.load_model() if friction is None else module.load_model(VibroCartParams(friction_model=friction))
    for model in (_raw(filename), loaded):
        act = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, module.ACTUATOR)
        assert model.actuator_ctrllimited[act] == 1
        np.testing.assert_array_equal(model.actuator_ctrlrange[act], [-r, r])
        assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL  # clamped
    # MuJoCo applies clip(ctrl): a command beyond the range gives the range's torque
    data = mujoco.MjData(loaded)
    data.ctrl[0] = 10 * r
    mujoco.mj_forward(loaded, data)
    assert data.actuator_force[0] == r


# --- found from anywhere -----------------------------------------------------------------------


def test_models_found_from_another_working_directory(tmp_path):
    """The MJCF files are found from the package, not the working directory."""
    root = Path(umsnn_mj.__file__).resolve().parents[1]
    code = (
        "from umsnn_mj.plants import get_plant\n"
        "for n in ('manipulator', 'vibro-cart'):\n"
        "    print(n, get_plant(n).load_model().nbody)\n"
        "from umsnn_mj.plants.vibro_cart import VibroCartParams, load_model\n"
        "print('coulomb', load_model(VibroCartParams(friction_model='coulomb')).nbody)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(root))
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["manipulator", "3", "vibro-cart", "3", "coulomb", "3"]


def test_installed_package_ships_its_models(tmp_path):
    """The installed package (no source tree on the path) finds the MJCF files it ships."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = (
        "import umsnn_mj, umsnn_mj.models as m, mujoco\n"
        "print(umsnn_mj.__file__)\nprint(m.models_dir())\n"
        "print(mujoco.MjModel.from_xml_path(str(m.model_path('vibro_cart.xml'))).nbody)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60
    )
    if out.returncode != 0 and "No module named 'umsnn_mj'" in out.stderr:
        pytest.skip("umsnn_mj is not installed in this interpreter (source checkout only)")
    assert out.returncode == 0, out.stderr
    pkg, models, nbody = out.stdout.split()
    assert nbody == "3"
    if "site-packages" in pkg:  # a wheel install: the models live inside the package
        assert models.startswith(os.path.dirname(pkg))


@pytest.mark.parametrize(
    "plant,key",
    [("manipulator", "params.m2=-1"), ("vibro-cart", "params.M=0"), ("vibro-cart", "params.friction_model=ice")],
)
def test_a_bad_parameter_error_names_the_key_the_user_typed(plant, key):
    from umsnn_mj.errors import ConfigError
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset

    with pytest.raises(ConfigError, match="^" + re.escape(key.split("=")[0] + " = ")):
        apply_overrides(get_preset(plant), [key])
