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
    return plant.load_model(cfg.true_params(), path=cfg.mjcf or None, timestep=cfg.sim.timestep,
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


def _state_reason(n_badqacc, qpos, qvel, qadr, vadr, sim, t, dt_c) -> str:
    """Why the state after the physics of the step at time t stops the run."""
    if n_badqacc > 0:
        return f"MuJoCo reported a bad acceleration (qacc) at t = {t:.4f} s"
    if not (np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
        return f"non-finite state at t = {t + dt_c:.4f} s"
    return f"state beyond sim.state_max = {sim.state_max:g} at t = {t + dt_c:.4f} s"


def _torque_reason(tau: float, sim, t: float) -> str:
    if not np.isfinite(tau):
        return f"non-finite torque at t = {t:.4f} s"
    return f"|tau| = {abs(tau):.3g} N m exceeded sim.tau_max = {sim.tau_max:g} at t = {t:.4f} s"


def _state_bad(data, qadr, vadr, sim, bad_qacc) -> bool:
    return bool(data.warning[bad_qacc].number > 0
                or not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
                or max(np.abs(data.qpos[qadr]).max(), np.abs(data.qvel[vadr]).max()) > sim.state_max)


class _Loop:
    """What both loops share: MjData, the reference, the record buffer, progress and sink."""

    def __init__(self, cfg, model, data, qadr, vadr, act, ref, ctrl, buf, rec, bar, sink):
        self.cfg, self.sim, self.model, self.data = cfg, cfg.sim, model, data
        self.qadr, self.vadr, self.act = qadr, vadr, act
        self.ref, self.ctrl, self.buf, self.rec, self.bar, self.sink = ref, ctrl, buf, rec, bar, sink
        self.dt_c = cfg.sim.control_period
        self.bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)

    def emit(self, k0: int, k1: int) -> None:
        if self.sink is not None and k1 > k0:
            self.sink(_slice(self.rec, k0, k1))
        if self.bar is not None:
            self.bar.update(k1 - k0)

    def finish_state(self, n: int):
        """The state left by the last step's physics."""
        if _state_bad(self.data, self.qadr, self.vadr, self.sim, self.bad_qacc):
            t = (n - 1) * self.dt_c
            return n, _state_reason(self.data.warning[self.bad_qacc].number, self.data.qpos,
                                    self.data.qvel, self.qadr, self.vadr, self.sim, t, self.dt_c), t + self.dt_c
        return n, "", None


def _run_fast(L: _Loop, n: int):
    """The compiled loop (control law, records and mj_step in numba), in chunks.
    Returns (steps recorded, reason or "", t_diverged)."""
    from umsnn_mj.control import fast as fk

    cfg, sim, data, dt_c = L.cfg, L.sim, L.data, L.dt_c
    gains = fk.pack_gains(cfg.controller, dt=dt_c, plant=cfg.plant, tau_max=sim.tau_max,
                          disturbance=sim.disturbance, state_max=sim.state_max)
    fstate = fk.pack_state(L.ctrl)
    ptrue = fk.pack_plant(cfg.plant, cfg.true_params())
    refarr = np.ascontiguousarray(np.column_stack((L.ref.q_d, L.ref.qdot_d, L.ref.qddot_d)))
    qadr, vadr = L.qadr.astype(np.int64), L.vadr.astype(np.int64)
    warnings = data.warning.number
    k = 0
    while k < n:
        k1 = min(n, k + CHUNK)
        k_new, code = fk.run_chunk(k, k1, dt_c, sim.control_every, fk.MJ_STEP, L.model._address,
                                   data._address, warnings, L.bad_qacc, data.qpos, data.qvel, qadr,
                                   vadr, data.ctrl, L.act, data.qfrc_applied, refarr, gains,
                                   L.ctrl.centres, fstate, ptrue, L.buf)
        L.emit(k, k_new)
        if code != fk.OK:
            t = (k_new - 1) * dt_c  # the last recorded step
            if code in (fk.NONFINITE_TAU, fk.TAU_BOUND):
                return k_new, _torque_reason(L.buf[k_new - 1, 17], sim, t), t
            return k_new, _state_reason(int(code == fk.BAD_QACC), data.qpos, data.qvel, qadr, vadr,
                                        sim, t, dt_c), t + dt_c
        k = k_new
    return L.finish_state(n)


def _run_plain(L: _Loop, n: int):
    """The readable loop: the controller object, one Python step at a time."""
    cfg, sim, data, dt_c, rec = L.cfg, L.sim, L.data, L.dt_c, L.rec
    plant = get_plant(cfg.plant)
    true = cfg.true_params()
    chi_fn, dist_fn = plant.module.chi, plant.module.disturbance
    S, R, E, C, A, NN, DI = (rec[k] for k in ("/state", "/reference", "/errors", "/control",
                                               "/adaptation", "/nn", "/disturbance"))
    ctrl, ref, qadr, vadr = L.ctrl, L.ref, L.qadr, L.vadr
    flushed = 0
    for k in range(n):
        t = k * dt_c
        q = data.qpos[qadr].copy()
        qd = data.qvel[vadr].copy()
        q_d, qdot_d, qddot_d = ref.q_d[k], ref.qdot_d[k], ref.qddot_d[k]
        out = ctrl.step(t, q, qd, q_d, qdot_d, qddot_d)
        tau_d = dist_fn(t, true) if sim.disturbance else np.zeros(2)
        st = ctrl.state
        S["t"][k] = t  # every topic's t is this one column
        S["q"][k], S["qdot"][k] = q, qd
        R["q_d"][k], R["qdot_d"][k], R["qddot_d"][k] = q_d, qdot_d, qddot_d
        E["q_tilde"][k], E["qdot_tilde"][k], E["delta"][k] = out.q_tilde, out.qdot_tilde, out.delta
        C["tau"][k], C["tau_c"][k], C["tau_n"][k], C["xi"][k] = out.tau, out.tau_c, out.tau_n, out.xi
        A["alpha_hat"][k], A["w_hat_norm"][k] = st.alpha_hat, np.sqrt(st.W_hat @ st.W_hat)
        A["eta"][k], A["kappa"][k] = st.eta, st.kappa
        NN["chi"][k] = chi_fn(q, qd, out.rho, out.rho_dot, true)[0]
        NN["chi_hat"][k] = out.chi_hat
        DI["matched"][k], DI["mismatched"][k] = tau_d
        if not np.isfinite(out.tau) or abs(out.tau) > sim.tau_max:
            L.emit(flushed, k + 1)
            return k + 1, _torque_reason(out.tau, sim, t), t
        data.ctrl[L.act] = out.tau
        data.qfrc_applied[vadr] = -tau_d
        for _ in range(sim.control_every):
            mujoco.mj_step(L.model, data)
        if _state_bad(data, qadr, vadr, sim, L.bad_qacc):
            L.emit(flushed, k + 1)
            return k + 1, _state_reason(data.warning[L.bad_qacc].number, data.qpos, data.qvel, qadr,
                                        vadr, sim, t, dt_c), t + dt_c
        if k + 1 - flushed >= CHUNK:
            L.emit(flushed, k + 1)
            flushed = k + 1
    L.emit(flushed, n)
    return n, "", None


def simulate(cfg: RunConfig, *, progress: bool = False, sink=None, model=None,
             fast: bool | None = None) -> Rollout:
    """Run the closed loop for ``cfg``. ``sink(chunk)`` receives recorded steps in chunks
    (dict topic -> field -> array), e.g. a log writer; ``model`` overrides the compiled model.

    ``fast`` (default: on for the adaptive NN law) runs the compiled loop of
    :mod:`umsnn_mj.control.fast`; ``fast=False`` the readable AdaptiveNNController.
    Both give the same trajectory (tests/test_fast.py)."""
    plant = get_plant(cfg.plant)
    if fast is None:
        fast = cfg.law == "adaptive-nn"
    if fast and cfg.law != "adaptive-nn":
        raise ConfigError(f"the fast path implements the adaptive NN law only, not law={cfg.law!r}")
    if fast:
        from umsnn_mj.control import fast as fk

        if fk.MJ_STEP is None:  # no C mj_step to call from the compiled loop
            fast = False
    model = model if model is not None else build_model(cfg)
    data = mujoco.MjData(model)
    qadr, vadr = plant.addresses(model)
    act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, plant.actuator)
    data.qpos[qadr] = cfg.q0
    data.qvel[vadr] = cfg.qd0
    mujoco.mj_forward(model, data)

    dt_c = cfg.sim.control_period
    n = int(round(cfg.sim.duration / dt_c))
    ref = build_reference(cfg, np.arange(n + 1) * dt_c)
    ctrl = build_controller(cfg)
    buf, rec = _alloc(n, ctrl.n_alpha)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="step", desc=f"{cfg.plant}/{cfg.preset}", mininterval=0.5,
                   dynamic_ncols=True)
    L = _Loop(cfg, model, data, qadr, vadr, act, ref, ctrl, buf, rec, bar, sink)
    t_loop = time.perf_counter()
    try:
        n_done, reason, t_div = (_run_fast if fast else _run_plain)(L, n)
    finally:
        if bar is not None:
            bar.close()
    loop_seconds = time.perf_counter() - t_loop  # wall time of the loop (bench only; not logged)
    return Rollout(config=cfg, topics=_slice(rec, 0, n_done), n_steps=n_done, diverged=bool(reason),
                   reason=reason, t_diverged=t_div,
                   extra={"loop_seconds": loop_seconds, "fast": bool(fast)})
