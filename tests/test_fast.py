"""The numba fast path against the readable law: the same trajectory, bit for bit (mujoco's
rollout_test pattern)."""

import numpy as np
import pytest

from umsnn_mj.control.fast import N_GAINS, pack_gains
from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.runner import layout, simulate

CASES = [
    ("manipulator", "default", []),
    ("manipulator", "theorem1", ["controller.sign=sgn"]),
    ("manipulator", "default", ["controller.use_nn=false", "controller.use_xi=false"]),
    (
        "manipulator",
        "default",
        [
            "controller.use_tau_n=false",
            "controller.use_alpha_adapt=false",
            "controller.projection=printed",
            "controller.W_N=1e-4",
            "controller.Upsilon=50",
        ],
    ),
    (
        "manipulator",
        "default",
        [
            "controller.use_eta=false",
            "controller.alpha_hat0=nominal",
            "params.gravity=printed",
            "controller.g_model=9.81",
            "controller.regressor_sign=-1",
            "sim.control_every=2",
            "sim.timestep=5e-4",
        ],
    ),
    (
        "manipulator",
        "default",
        [
            "controller.rbf_layout=random",
            "controller.n_nodes=30",
            "controller.rbf_seed=3",
            "controller.rbf_width=1.5",
            "controller.rbf_offset=0,0,0,0,1.5,-10,0,-1,0,0",
            "controller.rbf_scale=1e-3,0.05,3e-3,6e-3,1.6,11,0.7,1.2,1.1,2.3",
            "controller.Upsilon=20",
            "controller.W_N=100",
        ],
    ),
    # W_hat rides the ball tr(W^T W) = W_N for most of the run: the projection's case test
    # right after a rescale must not hang on the rounding of a sum
    (
        "manipulator",
        "default",
        [
            "sim.duration=3",
            "controller.rbf_layout=random",
            "controller.n_nodes=30",
            "controller.rbf_width=1.5",
            "controller.rbf_offset=0,0,0,0,1.5,-10,0,-1,0,0",
            "controller.rbf_scale=1e-3,0.05,3e-3,6e-3,1.6,11,0.7,1.2,1.1,2.3",
            "controller.Upsilon=50",
            "controller.W_N=1e-3",
        ],
    ),
    ("vibro-cart", "default", []),
    ("manipulator", "default", ["law=pd"]),
    ("manipulator", "default", ["law=computed-torque", "params.gravity=printed", "params.fv2=0.1"]),
    ("vibro-cart", "default", ["law=computed-torque", "params.k=0.1", "params.c=0.01"]),
    ("vibro-cart", "default", ["law=pd", "baseline.kp=5"]),
    # the long-horizon switches, each with a value that acts within 0.4 s (checked below)
    ("manipulator", "default", ["controller.tau_n_max=0.02"]),
    ("manipulator", "default", ["controller.eta_step=exact"]),
    ("manipulator", "default", ["controller.eta_leak=5"]),
    ("manipulator", "default", ["controller.eta_emod=5"]),
    ("manipulator", "default", ["controller.eta_max=0.3"]),
    ("manipulator", "default", ["controller.eta_deadzone=0.5"]),
    (
        "manipulator",
        "theorem1",
        ["controller.tau_n_max=0.02", "controller.eta_step=exact", "controller.eta_leak=1", "controller.eta_max=0.45"],
    ),
    ("vibro-cart", "default", ["controller.tau_n_max=0.5", "controller.eta_step=exact"]),
    ("manipulator", "default", ["controller.wrap_qn=true", "reference.q2d0_offset=3.5", "controller.tau_n_max=1"]),
    ("vibro-cart", "default", ["controller.theorem=1", "params.a2=0.2", "controller.use_zeta=false"]),
]


@pytest.mark.parametrize("plant,preset,extra", CASES)
def test_fast_matches_plain(plant, preset, extra):
    cfg = apply_overrides(get_preset(plant, preset), ["sim.duration=0.4", *extra])  # (or extra's)
    a, b = simulate(cfg, fast=True, keep=True), simulate(cfg, fast=False, keep=True)
    assert a.extra["fast"] and not b.extra["fast"]
    assert a.n_steps == b.n_steps and a.diverged == b.diverged and a.reason == b.reason
    for topic in a.topics:
        for k, v in a.topics[topic].items():
            # each equation is written once (control.equations, the plants' compiled terms, the
            # perturbation channels) and both paths call it: the same bits, not just close
            np.testing.assert_array_equal(v, b.topics[topic][k], err_msg=f"{topic} {k}")


@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_fast_detects_divergence_like_plain(plant):
    cfg = get_preset(plant, "paper-literal")  # the paper's unlimited motor: it diverges
    a, b = (simulate(cfg, fast=f, keep=True) for f in (True, False))
    assert a.diverged and a.n_steps == b.n_steps and a.reason == b.reason and a.t_diverged == b.t_diverged


def test_fast_state_bound_like_plain():
    cfg = apply_overrides(get_preset("manipulator"), ["sim.duration=1", "sim.state_max=0.2"])
    a, b = simulate(cfg, fast=True, keep=True), simulate(cfg, fast=False, keep=True)
    assert a.diverged and "state_max" in a.reason
    assert (a.n_steps, a.reason, a.t_diverged) == (b.n_steps, b.reason, b.t_diverged)


@pytest.mark.parametrize("na", [4, 5])
def test_layout_matches_kernel_columns(na):
    from umsnn_mj.control import fast as fk

    cols = layout(na)
    assert cols[("/state", "q")].start == fk.C_Q and cols[("/reference", "q_d")].start == fk.C_REF
    assert cols[("/errors", "q_tilde")].start == fk.C_ERR
    assert cols[("/control", "tau")].start == fk.C_TAU == 17  # the kernel's r[17]
    assert cols[("/control", "tau_applied")].start == fk.C_TAU_APPLIED
    assert cols[("/adaptation", "alpha_hat")] == slice(fk.C_ALPHA, fk.C_ALPHA + na)
    assert cols[("/disturbance", "matched")].start == fk.C_ALPHA + 5 + na  # run_chunk's C_DIST
    assert cols[("/disturbance", "push")] == slice(fk.C_ALPHA + 7 + na, fk.C_ALPHA + 9 + na)
    assert max(s.stop for s in cols.values()) == fk.C_ALPHA + 9 + na
    cfg = get_preset("manipulator")
    assert pack_gains(cfg.controller).shape == (N_GAINS,)


SWITCHES = [
    ["controller.tau_n_max=0.02"],
    ["controller.eta_step=exact"],
    ["controller.eta_leak=5"],
    ["controller.eta_emod=5"],
    ["controller.eta_max=0.3"],
    ["controller.eta_deadzone=0.5"],
    # the wrap acts only once |q2 - q2d| > pi: start the reference 3.5 rad off
    ["controller.wrap_qn=true", "reference.q2d0_offset=3.5", "controller.tau_n_max=1"],
]


@pytest.mark.parametrize("extra", SWITCHES)
def test_each_switch_acts_in_the_fast_cases(extra):
    """The switch cases above are not vacuous: each changes tau_n or eta within 0.4 s."""
    # from the printed law (the default's long-horizon switches off), with the case's companions
    cfg = apply_overrides(
        get_preset("manipulator"),
        ["sim.duration=0.4", "controller.tau_n_max=0", "controller.wrap_qn=false", *extra[1:]],
    )
    a, b = simulate(cfg, keep=True), simulate(apply_overrides(cfg, extra[:1]), keep=True)
    ch = [
        not np.array_equal(a.topics[tp][k], b.topics[tp][k])
        for tp, k in (("/control", "tau_n"), ("/adaptation", "eta"))
    ]
    assert any(ch)


def test_a_law_without_compiled_step_runs_readable():
    """A law with no compiled step (a user's law, or a subclass of a built-in that changes its
    step) runs on its own step, and gives what the readable path gives."""
    from umsnn_mj.control.laws import PD
    from umsnn_mj.sim.runner import Simulation

    class MyPD(PD):
        def step(self, t, q, qdot, ref):
            return super().step(t, q, qdot, ref)

    cfg = apply_overrides(get_preset("manipulator", "default"), ["law=pd", "sim.duration=0.05"])
    assert Simulation(cfg).fast is True
    assert Simulation(cfg, controller=MyPD(cfg.baseline)).fast is False
    a = simulate(cfg, keep=True, controller=MyPD(cfg.baseline))
    b = simulate(cfg, fast=False, keep=True)
    assert a.n_steps == 50
    np.testing.assert_array_equal(a.topics["/state"]["q"], b.topics["/state"]["q"])
