"""The closed loop, streaming: the runner alone owns MjData and steps it, chunk by chunk.

Each control step: read q, qdot from qpos/qvel; the controller computes tau from
them, the time and the reference; tau goes to the single actuator's ctrl; the
disturbance tau_d(t) goes to qfrc_applied (as -tau_d, since the paper puts it on
the left of eq 50/52: matched on the driven joint, mismatched on the passive one);
then ``control_every`` physics steps. Divergence (non-finite or out-of-bounds
state or torque, or MuJoCo's bad-qacc reset) stops the run cleanly; what was
recorded up to then stays valid.

:class:`Simulation` owns the chunk bookkeeping, the one place that does: per chunk
it takes the next rows of the :class:`~umsnn_mj.sim.reference.ReferenceStream`,
runs the steps (compiled, or the readable law) into one record buffer that is
reused for every chunk, feeds the full-rate rows to :class:`OnlineMetrics`, hands
them to the sinks (the log writer, a live viewer, a recorder) as a :class:`Chunk`,
and asks ``stop()`` whether to go on. Nothing is sized to the run: memory and
start-up cost are those of one chunk, whatever ``sim.duration`` says.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from umsnn_mj.control.adaptive import AdaptiveNNController
from umsnn_mj.control.baselines import ComputedTorqueController, PDController
from umsnn_mj.log.schema import TOPICS
from umsnn_mj.plants import get_plant
from umsnn_mj.sim.config import RunConfig
from umsnn_mj.sim.metrics import OnlineMetrics, cart_cycle
from umsnn_mj.sim.perturb import P_WIDTH, Perturbations, ctrl_clamp
from umsnn_mj.sim.reference import reference_stream

CHUNK_STEPS = 10_000  # control steps per chunk, at most
CHUNK_PHYSICS = 100_000  # physics steps per chunk, at most: a stop request waits < ~1 s


def chunk_steps(control_every: int) -> int:
    """Control steps per chunk for a control period of ``control_every`` physics steps."""
    return max(1, min(CHUNK_STEPS, CHUNK_PHYSICS // control_every))


def n_control_steps(cfg: RunConfig) -> int:
    return int(round(cfg.sim.duration / cfg.sim.control_period))


@dataclass
class Rollout:
    """How a run ended, its metrics (from every control step) and, if kept, its arrays.

    ``stopped_by`` is None when the run reached its end or diverged (its outcome is
    final); otherwise what stopped it early ("SIGINT", "SIGTERM", "SIGHUP", "error", ...).
    ``topics`` holds arrays per topic/field (as in the log) only when the run was asked
    to keep them (``simulate(..., keep=True)``); otherwise it is empty.
    """

    config: RunConfig
    n_steps: int
    metrics: dict
    diverged: bool = False
    reason: str = ""
    t_diverged: float | None = None
    stopped_by: str | None = None
    error: str = ""
    topics: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @property
    def finished(self) -> bool:
        """True when the run's outcome is final: it reached its end, or it diverged."""
        return self.stopped_by is None

    @property
    def t(self) -> np.ndarray:
        if "/state" not in self.topics:
            raise KeyError("this rollout kept no arrays: simulate(..., keep=True) keeps them")
        return self.topics["/state"]["t"]


def build_model(cfg: RunConfig, *, return_xml: bool = False):
    plant = get_plant(cfg.plant)
    return plant.load_model(cfg.true_params(), path=cfg.mjcf or None, timestep=cfg.sim.timestep,
                            integrator=cfg.sim.integrator, return_xml=return_xml,
                            motor_limit=cfg.sim.motor_limit)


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
            cols[(topic, name)] = slice(c, c + k)
            c += k
    return cols


def topic_views(rows: np.ndarray, cols: dict) -> dict[str, dict[str, np.ndarray]]:
    """Per topic, per field, views into ``rows`` (scalars (N,), vectors (N, k)); every
    topic's ``t`` is column 0."""
    out = {}
    for topic, fields in TOPICS.items():
        d = {"t": rows[:, 0]}
        for name in fields:
            sl = cols[(topic, name)]
            d[name] = rows[:, sl] if sl.stop - sl.start > 1 else rows[:, sl.start]
        out[topic] = d
    return out


class Chunk:
    """Control steps ``k0 .. k1-1`` of a run, as recorded at full rate (row j is step
    k0 + j, columns of :func:`layout`). A view into the runner's reused buffer: valid
    only during the sink call; copy what you keep."""

    def __init__(self, k0: int, rows: np.ndarray, cols: dict, dt: float):
        self.k0, self.rows, self.cols, self.dt = k0, rows, cols, dt

    @property
    def k1(self) -> int:
        return self.k0 + len(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def t(self) -> np.ndarray:
        return self.rows[:, 0]

    def col(self, topic: str, name: str) -> np.ndarray:
        if name == "t":
            return self.rows[:, 0]
        sl = self.cols[(topic, name)]
        return self.rows[:, sl] if sl.stop - sl.start > 1 else self.rows[:, sl.start]

    def sampled(self, stride: int = 1) -> np.ndarray:
        """The rows of the steps k with k % stride == 0 (a view)."""
        return self.rows[(-self.k0) % stride::stride]

    def topics(self, stride: int = 1) -> dict[str, dict[str, np.ndarray]]:
        """Views per topic/field of the steps k with k % stride == 0."""
        return topic_views(self.sampled(stride), self.cols)


class Recorder:
    """A sink that keeps every ``stride``-th step (copies) for :attr:`Rollout.topics`."""

    def __init__(self, stride: int = 1):
        self.stride = int(stride)
        self.parts: list[np.ndarray] = []
        self.cols: dict | None = None

    def __call__(self, chunk: Chunk) -> None:
        self.cols = chunk.cols
        self.parts.append(chunk.sampled(self.stride).copy())

    def topics(self, width: int, cols: dict) -> dict[str, dict[str, np.ndarray]]:
        rows = np.concatenate(self.parts) if self.parts else np.zeros((0, width))
        return topic_views(rows, cols)


def _state_reason(n_badqacc, qpos, qvel, sim, t, dt_c) -> str:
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


class Simulation:
    """One closed-loop run of ``cfg``, stepped chunk by chunk (see the module docstring).

    ``fast`` (default: on) runs the compiled loop of :mod:`umsnn_mj.control.fast` (the
    paper's law and the baselines); ``fast=False`` the readable controller objects, which
    is also what a law without a compiled step (not in ``fast.LAW_CODE``) runs on.
    Both give the same trajectory (tests/test_fast.py). ``model`` overrides the
    compiled model. :meth:`run` steps to the end; after an exception raised inside it,
    :meth:`result` still describes the steps done (metrics up to the last whole chunk).
    """

    def __init__(self, cfg: RunConfig, *, model=None, fast: bool | None = None):
        plant = get_plant(cfg.plant)
        if fast is None:
            fast = True
        if fast:
            from umsnn_mj.control import fast as fk

            if fk.MJ_STEP is None:  # no C mj_step to call from the compiled loop
                fast = False
            elif cfg.law not in fk.LAW_CODE:  # a law with no compiled step: its readable object
                fast = False
        self.cfg, self.sim, self.fast, self.plant = cfg, cfg.sim, bool(fast), plant
        self.model = model if model is not None else build_model(cfg)
        self.data = mujoco.MjData(self.model)
        self.qadr, self.vadr = plant.addresses(self.model)
        self.act = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, plant.actuator)
        self.data.qpos[self.qadr] = cfg.q0
        self.data.qvel[self.vadr] = cfg.qd0
        mujoco.mj_forward(self.model, self.data)
        self.dt_c = cfg.sim.control_period
        self.n = n_control_steps(cfg)
        self.ref = reference_stream(cfg)
        self.ctrl = build_controller(cfg)
        self.cols = layout(self.ctrl.n_alpha)
        self.width = max(s.stop for s in self.cols.values())
        self.chunk = chunk_steps(cfg.sim.control_every)
        self.buf = np.zeros((min(self.chunk, max(self.n, 1)), self.width))
        self.metrics = OnlineMetrics(plant=cfg.plant, dt=self.dt_c, settle_time=cfg.sim.settle_time,
                                     band=cfg.sim.band, tau_alarm=cfg.sim.tau_alarm,
                                     cycle=cart_cycle(cfg.reference) if cfg.plant == "vibro-cart" else None)
        self.k = 0  # control steps done
        self.reason, self.t_diverged = "", None
        self.bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self.perturb = Perturbations(cfg, self.dt_c, clamp=ctrl_clamp(self.model, self.act))
        self.pbuf = np.zeros((len(self.buf), P_WIDTH))  # the chunk's noise and pushes
        self.loop_seconds = 0.0
        self.first_step_wall: float | None = None  # time.time() when the first chunk began
        self._recorder: Recorder | None = None
        self._kernel = self._fast_chunk if self.fast else self._plain_chunk
        if self.fast:
            self._prepare_fast()

    # --- the loop ---------------------------------------------------------------------------
    def run(self, *, sinks=(), keep: bool | int = False, progress: bool = False, stop=None) -> Rollout:
        """Step to the end (or divergence, or until ``stop()`` returns a reason string).

        ``sinks``: callables receiving each :class:`Chunk` (full rate; views valid during the
        call). ``keep``: True keeps every step's arrays in the Rollout, an int n every n-th
        step (memory then grows with the run); False keeps none."""
        sinks = list(sinks)
        if keep:
            self._recorder = Recorder(1 if keep is True else int(keep))
            sinks.append(self._recorder)
        bar = None
        if progress:
            from umsnn_mj.progress import bar as tqdm

            bar = tqdm(total=self.n, unit="step", desc=f"{self.cfg.plant}/{self.cfg.preset}",
                       mininterval=0.5, dynamic_ncols=True, unit_scale=True)
        stopped_by = None
        t_loop = time.perf_counter()
        self.first_step_wall = time.time()
        try:
            while self.k < self.n and not self.reason:
                stopped_by = stop() if stop is not None else None
                if stopped_by:
                    break
                k0 = self.k
                k1 = min(self.n, k0 + self.chunk)
                ref = self.ref.next(k1 - k0)
                rows = self.buf[:k1 - k0]
                pert = self.perturb.rows(k0, k1 - k0, self.pbuf)
                k_done, self.reason, self.t_diverged = self._kernel(k0, k1, ref, rows, pert)
                chunk = Chunk(k0, rows[:k_done - k0], self.cols, self.dt_c)
                self._account(chunk)
                self.k = k_done
                for sink in sinks:
                    sink(chunk)
                if bar is not None:
                    bar.update(k_done - k0)
        finally:
            self.loop_seconds = time.perf_counter() - t_loop  # wall time (bench only; not logged)
            if bar is not None:
                bar.close()
        return self.result(stopped_by=stopped_by)

    def _account(self, chunk: Chunk) -> None:
        c = chunk.col
        q = c("/state", "q")
        # the plant's own error q - q_d: the law's q_tilde differs when its measurements are
        # perturbed or its passive error wrapped (controller.wrap_qn); otherwise it is the same
        self.metrics.update(chunk.k0, chunk.t, q, q - c("/reference", "q_d"), c("/control", "tau"),
                            c("/nn", "chi"), c("/nn", "chi_hat"))

    def result(self, *, stopped_by: str | None = None, error: str = "") -> Rollout:
        """The Rollout of the steps done so far."""
        if error and stopped_by is None:
            stopped_by = "error"
        diverged = bool(self.reason)
        metrics = self.metrics.result(diverged=diverged, t_diverged=self.t_diverged)
        metrics["reason"] = self.reason
        topics = self._recorder.topics(self.width, self.cols) if self._recorder is not None else {}
        return Rollout(config=self.cfg, n_steps=self.k, metrics=metrics, diverged=diverged,
                       reason=self.reason, t_diverged=self.t_diverged, stopped_by=stopped_by,
                       error=error, topics=topics,
                       extra={"loop_seconds": self.loop_seconds, "fast": self.fast,
                              "first_step_wall": self.first_step_wall})

    @property
    def t(self) -> float:
        """Simulated time reached: the start of the next control step."""
        return self.k * self.dt_c

    # --- the compiled kernel -----------------------------------------------------------------
    def _prepare_fast(self) -> None:
        from umsnn_mj.control import fast as fk

        cfg, sim = self.cfg, self.sim
        self._fk = fk
        self._gains = fk.pack_gains(cfg.controller, dt=self.dt_c, plant=cfg.plant, tau_max=sim.tau_max,
                                    disturbance=sim.disturbance, state_max=sim.state_max)
        self._fstate = fk.pack_state(self.ctrl)
        self._ptrue = fk.pack_plant(cfg.plant, cfg.true_params())
        self._work = np.zeros(fk.work_size(self.ctrl.n_alpha, cfg.controller.n_nodes))
        self._qadr64, self._vadr64 = self.qadr.astype(np.int64), self.vadr.astype(np.int64)
        self._pgains = self.perturb.gains()
        self._bgains = fk.pack_baseline(cfg.law, cfg.baseline)
        self._pnom = fk.pack_plant(cfg.plant, cfg.params)  # the nominal model (computed torque)
        if cfg.law != "adaptive-nn":  # a baseline has no adaptive state: zeros of the right size
            self._fstate = np.zeros(2 + 2 * self.ctrl.n_alpha + cfg.controller.n_nodes)
            self._centres = np.zeros((cfg.controller.n_nodes, 10))
            self._zmap = np.vstack((np.zeros(10), np.ones(10)))
        else:
            self._centres = self.ctrl.centres
            self._zmap = np.vstack((self.ctrl.z_offset, self.ctrl.z_scale))

    def _fast_chunk(self, k0, k1, ref, rows, pert):
        """Returns (steps done, reason or "", t_diverged)."""
        fk, sim, data, dt_c, pt = self._fk, self.sim, self.data, self.dt_c, self.perturb
        k_new, code = fk.run_chunk(k0, k1, dt_c, sim.control_every, fk.MJ_STEP, self.model._address,
                                   data._address, data.warning.number, self.bad_qacc, data.qpos,
                                   data.qvel, self._qadr64, self._vadr64, data.ctrl, self.act,
                                   data.qfrc_applied, ref, self._gains, self._centres, self._zmap, self._fstate,
                                   self._ptrue, rows, self._work, pert, self._pgains, pt.mbuf, pt.tbuf,
                                   pt.lag, self._bgains, self._pnom)
        if code == fk.OK:
            if k_new == self.n:
                return self._final_state(k_new)
            return k_new, "", None
        t = (k_new - 1) * dt_c  # the last recorded step
        if code in (fk.NONFINITE_TAU, fk.TAU_BOUND):
            return k_new, _torque_reason(rows[k_new - 1 - k0, 17], sim, t), t
        return k_new, _state_reason(int(code == fk.BAD_QACC), data.qpos, data.qvel, sim, t,
                                    dt_c), t + dt_c

    def _final_state(self, n: int):
        """The state left by the last step's physics."""
        if _state_bad(self.data, self.qadr, self.vadr, self.sim, self.bad_qacc):
            t = (n - 1) * self.dt_c
            return n, _state_reason(self.data.warning[self.bad_qacc].number, self.data.qpos,
                                    self.data.qvel, self.sim, t, self.dt_c), t + self.dt_c
        return n, "", None

    # --- the readable kernel -----------------------------------------------------------------
    def _plain_chunk(self, k0, k1, ref, rows, pert):
        """The readable loop: the controller object, one Python step at a time."""
        cfg, sim, data, dt_c, pt = self.cfg, self.sim, self.data, self.dt_c, self.perturb
        pushes = pt.pushes
        true = cfg.true_params()
        chi_fn, dist_fn = self.plant.module.chi, self.plant.module.disturbance
        views = topic_views(rows, self.cols)
        S, R, E, C, A, NN, DI = (views[k] for k in ("/state", "/reference", "/errors", "/control",
                                                    "/adaptation", "/nn", "/disturbance"))
        ctrl, qadr, vadr = self.ctrl, self.qadr, self.vadr
        for k in range(k0, k1):
            j = k - k0
            t = k * dt_c
            q_true = data.qpos[qadr].copy()
            qd_true = data.qvel[vadr].copy()
            q, qd = pt.measure(k, q_true, qd_true, pert[j])  # what the law sees
            q_d, qdot_d, qddot_d = ref[j, 0:2], ref[j, 2:4], ref[j, 4:6]
            out = ctrl.step(t, q, qd, q_d, qdot_d, qddot_d)
            tau_d = dist_fn(t, true) if sim.disturbance else np.zeros(2)
            st = ctrl.state
            S["t"][j] = t  # every topic's t is this one column
            S["q"][j], S["qdot"][j] = q_true, qd_true
            R["q_d"][j], R["qdot_d"][j], R["qddot_d"][j] = q_d, qdot_d, qddot_d
            E["q_tilde"][j], E["qdot_tilde"][j], E["delta"][j] = out.q_tilde, out.qdot_tilde, out.delta
            C["tau"][j], C["tau_c"][j], C["tau_n"][j], C["xi"][j] = out.tau, out.tau_c, out.tau_n, out.xi
            A["alpha_hat"][j], A["w_hat_norm"][j] = st.alpha_hat, np.sqrt(st.W_hat @ st.W_hat)
            A["eta"][j], A["kappa"][j] = st.eta, st.kappa
            NN["chi"][j] = chi_fn(q, qd, out.rho, out.rho_dot, true)[0]
            NN["chi_hat"][j] = out.chi_hat
            DI["matched"][j], DI["mismatched"][j] = tau_d
            DI["push"][j] = pert[j, 5:7]
            if not np.isfinite(out.tau) or abs(out.tau) > sim.tau_max:
                C["tau_applied"][j] = np.nan  # nothing applied: the run stops here
                return k + 1, _torque_reason(out.tau, sim, t), t
            tau = pt.actuate(k, out.tau, pert[j])
            C["tau_applied"][j] = tau
            data.ctrl[self.act] = tau
            data.qfrc_applied[vadr] = -tau_d + pert[j, 5:7] if pushes else -tau_d
            for _ in range(sim.control_every):
                mujoco.mj_step(self.model, data)
            if _state_bad(data, qadr, vadr, sim, self.bad_qacc):
                return k + 1, _state_reason(data.warning[self.bad_qacc].number, data.qpos, data.qvel,
                                            sim, t, dt_c), t + dt_c
        return k1, "", None


def simulate(cfg: RunConfig, *, sinks=(), keep: bool | int = False, progress: bool = False,
             model=None, fast: bool | None = None, stop=None) -> Rollout:
    """Run the closed loop for ``cfg`` (see :class:`Simulation` and :meth:`Simulation.run`)."""
    return Simulation(cfg, model=model, fast=fast).run(sinks=sinks, keep=keep, progress=progress,
                                                       stop=stop)
