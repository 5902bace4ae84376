"""The closed loop: the runner alone owns MjData and steps it.

Each control step: read q, qdot from qpos/qvel; the controller computes tau from
them, the time and the reference; tau goes to the single actuator's ctrl; the
disturbance tau_d(t) goes to qfrc_applied (as -tau_d, since the paper puts it on
the left of eq 50/52: matched on the driven joint, mismatched on the passive one);
then ``control_every`` physics steps. Divergence (non-finite or out-of-bounds
state or torque, or MuJoCo's bad-qacc reset) stops the run cleanly; what was
recorded up to then stays valid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import time

import mujoco
import numpy as np

from umsnn_mj.control.adaptive import AdaptiveNNController
from umsnn_mj.control.baselines import ComputedTorqueController, PDController
from umsnn_mj.errors import ConfigError
from umsnn_mj.log.schema import TOPICS
from umsnn_mj.plants import get_plant
from umsnn_mj.sim.config import RunConfig
from umsnn_mj.sim.reference import cart_reference, manipulator_reference

CHUNK = 10_000  # control steps handed to the log sink at a time


@dataclass
class Rollout:
    """What a run recorded: arrays per topic/field (as in the log), and how it ended."""

    config: RunConfig
    topics: dict[str, dict[str, np.ndarray]]
    n_steps: int
    diverged: bool = False
    reason: str = ""
    t_diverged: float | None = None
    extra: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.topics["/state"]["t"]


def build_reference(cfg: RunConfig, t: np.ndarray):
    if cfg.plant == "manipulator":
        return manipulator_reference(t, cfg.q0, cfg.reference, cfg.params)
    return cart_reference(t, cfg.q0, cfg.reference, cfg.params)


def build_model(cfg: RunConfig, *, return_xml: bool = False):
    plant = get_plant(cfg.plant)
    return plant.load_model(cfg.true_params(), timestep=cfg.sim.timestep,
                            integrator=cfg.sim.integrator, return_xml=return_xml)


def build_controller(cfg: RunConfig):
    """The control law of ``cfg.law``; it gets the nominal model only, never the true one."""
    plant = get_plant(cfg.plant)
    n_alpha = len(cfg.params.alpha())
    if cfg.law == "pd":
        return PDController(cfg.baseline, Lambda=cfg.controller.Lambda, n_alpha=n_alpha)
    if cfg.law == "computed-torque":
        return ComputedTorqueController(cfg.baseline, Lambda=cfg.controller.Lambda, n_alpha=n_alpha,
                                        module=plant.module, nominal=cfg.params)
    return AdaptiveNNController(cfg.controller, regressor=plant.module.regressor_c,
                                n_alpha=len(cfg.params.alpha()), dt=cfg.sim.control_period,
                                alpha_nominal=cfg.params.alpha())


def layout(n_alpha: int) -> dict[tuple[str, str], slice]:
    """Columns of the record buffer: t, then every topic's fields in TOPICS order."""
    cols, c = {}, 1
    for topic, fields in TOPICS.items():
        for name, size in fields.items():
            k = n_alpha if size == "alpha" else size
            cols[(topic, name)] = slice(c, c + k) if k > 1 else slice(c, c + 1)
            c += k
    return cols


def _alloc(n: int, n_alpha: int):
    """One (n, columns) buffer and the per-topic dict of views into it."""
    cols = layout(n_alpha)
    width = max(s.stop for s in cols.values())
    buf = np.zeros((n, width))
    out = {}
    for topic, fields in TOPICS.items():
        d = {"t": buf[:, 0]}
        for name, size in fields.items():
            sl = cols[(topic, name)]
            d[name] = buf[:, sl] if sl.stop - sl.start > 1 else buf[:, sl.start]
        out[topic] = d
    return buf, out


def _slice(topics, a: int, b: int):
    return {tp: {k: v[a:b] for k, v in d.items()} for tp, d in topics.items()}


def _state_reason(n_badqacc, qpos, qvel, qadr, vadr, sim, t, dt_c) -> tuple[bool, str]:
    if n_badqacc > 0:
        return True, f"MuJoCo reported a bad acceleration (qacc) at t = {t:.4f} s"
    if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
        return True, f"non-finite state at t = {t + dt_c:.4f} s"
    return True, f"state beyond sim.state_max = {sim.state_max:g} at t = {t + dt_c:.4f} s"


def simulate(cfg: RunConfig, *, progress: bool = False, sink=None, model=None,
             fast: bool | None = None) -> Rollout:
    """Run the closed loop for ``cfg``. ``sink(chunk)`` receives recorded steps in chunks
    (dict topic -> field -> array), e.g. a log writer; ``model`` overrides the compiled model.

    ``fast`` (default: on for the adaptive NN law) runs the numba-compiled step of
    :mod:`umsnn_mj.control.fast`; ``fast=False`` the readable AdaptiveNNController.
    Both give the same trajectory (tests/test_fast.py)."""
    plant = get_plant(cfg.plant)
    true = cfg.true_params()
    model = model if model is not None else build_model(cfg)
    data = mujoco.MjData(model)
    qadr, vadr = plant.addresses(model)
    act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, plant.actuator)
    data.qpos[qadr] = cfg.q0
    data.qvel[vadr] = cfg.qd0
    mujoco.mj_forward(model, data)

    sim = cfg.sim
    dt_c = sim.control_period
    n = int(round(sim.duration / dt_c))
    t_grid = np.arange(n + 1) * dt_c
    ref = build_reference(cfg, t_grid)
    ctrl = build_controller(cfg)
    n_alpha = ctrl.n_alpha
    buf, rec = _alloc(n, n_alpha)
    S, R, E, C, A, NN, DI = (rec[k] for k in ("/state", "/reference", "/errors", "/control",
                                               "/adaptation", "/nn", "/disturbance"))
    chi_fn = plant.module.chi
    dist_fn = plant.module.disturbance
    bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
    if fast is None:
        fast = cfg.law == "adaptive-nn"
    if fast and cfg.law != "adaptive-nn":
        raise ConfigError(f"the fast path implements the adaptive NN law only, not law={cfg.law!r}")
    if fast:
        from umsnn_mj.control import fast as fk

        gains = fk.pack_gains(cfg.controller, dt=dt_c, plant=cfg.plant, tau_max=sim.tau_max,
                              disturbance=sim.disturbance, state_max=sim.state_max)
        fstate = fk.pack_state(ctrl)
        ptrue = fk.pack_plant(cfg.plant, true)
        refarr = np.ascontiguousarray(np.column_stack((ref.q_d, ref.qdot_d, ref.qddot_d)))
        qpos, qvel, dctrl, qfrc = data.qpos, data.qvel, data.ctrl, data.qfrc_applied
        qadr_i, vadr_i = qadr.astype(np.int64), vadr.astype(np.int64)
        centres = ctrl.centres
        warn = data.warning[bad_qacc]
        step_fn = fk.control_step
        n_sub = sim.control_every

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="step", desc=f"{cfg.plant}/{cfg.preset}", mininterval=0.5,
                   dynamic_ncols=True)
    diverged, reason, t_div = False, "", None
    flushed = 0
    k = 0
    t_loop = time.perf_counter()
    try:
        for k in range(n):
            t = k * dt_c
            if fast:
                if warn.number > 0:
                    diverged, reason = _state_reason(1, qpos, qvel, qadr, vadr, sim, t - dt_c, dt_c)
                    t_div = t
                    break
                code = step_fn(k, t, qpos, qvel, qadr_i, vadr_i, dctrl, act, qfrc, refarr, gains,
                               centres, fstate, ptrue, buf)
                if code == fk.NONFINITE_STATE or code == fk.STATE_BOUND:
                    # the state left by step k - 1's physics (recorded up to k - 1)
                    diverged, reason = _state_reason(0, qpos, qvel, qadr, vadr, sim, t - dt_c, dt_c)
                    t_div = t
                    break
                if code:
                    tau = buf[k, 17]
                    reason = (f"non-finite torque at t = {t:.4f} s" if code == fk.NONFINITE_TAU else
                              f"|tau| = {abs(tau):.3g} N m exceeded sim.tau_max = {sim.tau_max:g} "
                              f"at t = {t:.4f} s")
                    diverged, t_div = True, t
                    k += 1
                    break
                for _ in range(n_sub):
                    mujoco.mj_step(model, data)
                if bar is not None and (k + 1) % 2000 == 0:
                    bar.update(2000)
                if sink is not None and k + 1 - flushed >= CHUNK:
                    sink(_slice(rec, flushed, k + 1))
                    flushed = k + 1
                continue
            q = data.qpos[qadr].copy()
            qd = data.qvel[vadr].copy()
            q_d, qdot_d, qddot_d = ref.q_d[k], ref.qdot_d[k], ref.qddot_d[k]
            out = ctrl.step(t, q, qd, q_d, qdot_d, qddot_d)
            tau_d = dist_fn(t, true) if sim.disturbance else np.zeros(2)
            st = ctrl.state
            for d in rec.values():
                d["t"][k] = t
            S["q"][k], S["qdot"][k] = q, qd
            R["q_d"][k], R["qdot_d"][k], R["qddot_d"][k] = q_d, qdot_d, qddot_d
            E["q_tilde"][k], E["qdot_tilde"][k], E["delta"][k] = out.q_tilde, out.qdot_tilde, out.delta
            C["tau"][k], C["tau_c"][k], C["tau_n"][k], C["xi"][k] = out.tau, out.tau_c, out.tau_n, out.xi
            A["alpha_hat"][k], A["w_hat_norm"][k] = st.alpha_hat, np.sqrt(st.W_hat @ st.W_hat)
            A["eta"][k], A["kappa"][k] = st.eta, st.kappa
            NN["chi"][k] = chi_fn(q, qd, out.rho, out.rho_dot, true)[0]
            NN["chi_hat"][k] = out.chi_hat
            DI["matched"][k], DI["mismatched"][k] = tau_d
            if not np.isfinite(out.tau):
                diverged, reason = True, f"non-finite torque at t = {t:.4f} s"
            elif abs(out.tau) > sim.tau_max:
                diverged, reason = True, (f"|tau| = {abs(out.tau):.3g} N m exceeded sim.tau_max = "
                                          f"{sim.tau_max:g} at t = {t:.4f} s")
            if diverged:
                t_div = t
                k += 1
                break
            data.ctrl[act] = out.tau
            data.qfrc_applied[vadr] = -tau_d
            for _ in range(sim.control_every):
                mujoco.mj_step(model, data)
            if data.warning[bad_qacc].number > 0 or not (
                    np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))) or max(
                    np.abs(data.qpos[qadr]).max(), np.abs(data.qvel[vadr]).max()) > sim.state_max:
                diverged, reason = _state_reason(data.warning[bad_qacc].number, data.qpos, data.qvel,
                                                 qadr, vadr, sim, t, dt_c)
            if diverged:
                t_div = t + dt_c
                k += 1
                break
            if bar is not None and (k + 1) % 2000 == 0:
                bar.update(2000)
            if sink is not None and k + 1 - flushed >= CHUNK:
                sink(_slice(rec, flushed, k + 1))
                flushed = k + 1
        else:
            k = n
            if fast and (warn.number > 0 or fk.check_state(qpos, qvel, qadr_i, vadr_i, sim.state_max)):
                diverged, reason = _state_reason(warn.number, qpos, qvel, qadr, vadr, sim,
                                                 (n - 1) * dt_c, dt_c)
                t_div = n * dt_c
    finally:
        if bar is not None:
            bar.update(k - bar.n)
            bar.close()
    n_done = k
    loop_seconds = time.perf_counter() - t_loop  # wall time of the loop (bench only; not logged)
    topics = _slice(rec, 0, n_done)
    if sink is not None and n_done > flushed:
        sink(_slice(rec, flushed, n_done))
    return Rollout(config=cfg, topics=topics, n_steps=n_done, diverged=diverged, reason=reason,
                   t_diverged=t_div, extra={"loop_seconds": loop_seconds, "fast": bool(fast)})
