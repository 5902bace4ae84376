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

from umsnn_mj.control.base import Controller, Reference
from umsnn_mj.control.registry import resolve_law
from umsnn_mj.log.schema import TOPICS
from umsnn_mj.plants import get_plant
from umsnn_mj.sim.config import RunConfig
from umsnn_mj.sim.metrics import OnlineMetrics, cart_cycle
from umsnn_mj.sim.perturb import P_PUSH, P_WIDTH, Perturbations, ctrl_clamp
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
    """The MuJoCo model of ``cfg``: the shipped MJCF with the true parameters applied, or the
    user's ``cfg.mjcf`` as written (only the run's sim options: timestep, integrator, motor
    limit; the parameters then set the law's nominal model alone), or with ``mjcf_params`` the
    user's MJCF with the parameters applied, one warning line naming every value they replace."""
    from umsnn_mj.models import check_plant_model, check_user_model, load_user_model, overwritten_values

    plant = get_plant(cfg.plant)
    kw = dict(timestep=cfg.sim.timestep, integrator=cfg.sim.integrator, motor_limit=cfg.sim.motor_limit)
    if cfg.mjcf and not cfg.mjcf_params:
        out = load_user_model(cfg.mjcf, return_xml=return_xml, **kw)
    else:
        out = plant.load_model(cfg.true_params(), path=cfg.mjcf or None, return_xml=return_xml, **kw)
        if cfg.mjcf:
            as_written = load_user_model(cfg.mjcf, **kw)
            changed = overwritten_values(as_written, out[0] if return_xml else out)
            if changed:
                _warn_once(f"umsnn-mj: warning: params replace in {cfg.mjcf}: " + "; ".join(changed))
    model = out[0] if return_xml else out
    if cfg.mjcf:
        check_user_model(model, plant, cfg.mjcf, cfg.sim.timestep)
    else:
        check_plant_model(model, plant, "the shipped model")
    return out


_WARNED: set[str] = set()


def _warn_once(line: str) -> None:
    """One warning line on stderr, once per process (a sweep builds the model many times)."""
    if line not in _WARNED:
        import sys

        _WARNED.add(line)
        print(line, file=sys.stderr)


def build_controller(cfg: RunConfig) -> Controller:
    """A new instance of the law of ``cfg.law`` with its parameters from ``cfg`` (not reset:
    the runner resets it with the nominal model, never the true one)."""
    return resolve_law(cfg.law).make(cfg)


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
        return self.rows[(-self.k0) % stride :: stride]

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


class Simulation:
    """One closed-loop run of ``cfg``, stepped chunk by chunk (see the module docstring).

    ``controller``: the law, a :class:`~umsnn_mj.control.base.Controller` instance (default: a
    new instance of ``cfg.law`` with its parameters from ``cfg``); it is reset here with the
    plant's nominal model. ``fast`` (default: on) runs the compiled loop of
    :mod:`umsnn_mj.control.fast` when the law offers a compiled step (the built-in laws do);
    otherwise, and with ``fast=False``, the loop calls the law's ``step`` once per control
    period. Both give the same trajectory (tests/test_fast.py). ``model`` overrides the
    compiled model. :meth:`run` steps to the end; after an exception raised inside it,
    :meth:`result` still describes the steps done (metrics up to the last whole chunk).
    """

    def __init__(self, cfg: RunConfig, *, model=None, fast: bool | None = None, controller: Controller | None = None):
        plant = get_plant(cfg.plant)
        self.cfg, self.sim, self.plant = cfg, cfg.sim, plant
        self.model = model if model is not None else build_model(cfg)
        self.data = mujoco.MjData(self.model)
        # the per-step plumbing the environment steps through too: addresses, actuator, channels
        self.io = io = PlantIO(cfg, self.model)
        self.qadr, self.vadr, self.act = io.qadr, io.vadr, io.act
        self._qadr64, self._vadr64 = io.qadr64, io.vadr64
        self.perturb, self._pgains = io.perturb, io.pg
        self.data.qpos[self.qadr] = cfg.q0
        self.data.qvel[self.vadr] = cfg.qd0
        mujoco.mj_forward(self.model, self.data)
        self.dt_c = cfg.sim.control_period
        self.n = n_control_steps(cfg)
        self.ref = reference_stream(cfg)
        self.ctrl = controller if controller is not None else build_controller(cfg)
        self.nominal = plant.nominal(cfg)
        self.ctrl.reset(self.nominal, cfg)
        from umsnn_mj.control import fast as fk

        self._fk = fk
        compiled = self.ctrl.compiled() if (fast is not False and fk.MJ_STEP is not None) else None
        self.fast = compiled is not None
        self.cols = layout(plant.n_alpha)
        self.width = max(s.stop for s in self.cols.values())
        self.chunk = chunk_steps(cfg.sim.control_every)
        self.buf = np.zeros((min(self.chunk, max(self.n, 1)), self.width))
        self.metrics = OnlineMetrics(
            plant=cfg.plant,
            dt=self.dt_c,
            settle_time=cfg.sim.settle_time,
            band=cfg.sim.band,
            tau_alarm=cfg.sim.tau_alarm,
            cycle=cart_cycle(cfg.reference) if plant.cyclic else None,
        )
        self.k = 0  # control steps done
        self.reason, self.t_diverged = "", None
        self.bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self.pbuf = np.zeros((len(self.buf), P_WIDTH))  # the chunk's noise and pushes
        self._ptrue = fk.pack_plant(plant.code, cfg.true_params())
        self.loop_seconds = 0.0
        self.first_step_wall: float | None = None  # time.time() when the first chunk began
        self._recorder: Recorder | None = None
        self._kernel = self._fast_chunk if self.fast else self._plain_chunk
        if self.fast:
            self._prepare_fast(compiled)
        else:
            self._prepare_plain()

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

            bar = tqdm(
                total=self.n,
                unit="step",
                desc=f"{self.cfg.plant}/{self.cfg.preset}",
                mininterval=0.5,
                dynamic_ncols=True,
                unit_scale=True,
            )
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
                rows = self.buf[: k1 - k0]
                pert = self.perturb.rows(k0, k1 - k0, self.pbuf)
                k_done, self.reason, self.t_diverged = self._kernel(k0, k1, ref, rows, pert)
                chunk = Chunk(k0, rows[: k_done - k0], self.cols, self.dt_c)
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
        self.metrics.update(
            chunk.k0, chunk.t, q, q - c("/reference", "q_d"), c("/control", "tau"), c("/nn", "chi"), c("/nn", "chi_hat")
        )

    def result(self, *, stopped_by: str | None = None, error: str = "") -> Rollout:
        """The Rollout of the steps done so far."""
        if error and stopped_by is None:
            stopped_by = "error"
        diverged = bool(self.reason)
        metrics = self.metrics.result(diverged=diverged, t_diverged=self.t_diverged)
        metrics["reason"] = self.reason
        topics = self._recorder.topics(self.width, self.cols) if self._recorder is not None else {}
        return Rollout(
            config=self.cfg,
            n_steps=self.k,
            metrics=metrics,
            diverged=diverged,
            reason=self.reason,
            t_diverged=self.t_diverged,
            stopped_by=stopped_by,
            error=error,
            topics=topics,
            extra={"loop_seconds": self.loop_seconds, "fast": self.fast, "first_step_wall": self.first_step_wall},
        )

    @property
    def t(self) -> float:
        """Simulated time reached: the start of the next control step."""
        return self.k * self.dt_c

    # --- the compiled kernel -----------------------------------------------------------------
    def _prepare_fast(self, law) -> None:
        fk, cfg, sim = self._fk, self.cfg, self.sim
        self._gains = fk.pack_loop(
            law.gains,
            dt=self.dt_c,
            plant_code=self.plant.code,
            tau_max=sim.tau_max,
            disturbance=sim.disturbance,
            state_max=sim.state_max,
        )
        self._fstate, self._centres, self._zmap, self._bgains = law.state, law.centres, law.zmap, law.bgains
        n_nodes = len(law.centres)
        self._work = np.zeros(fk.work_size(self.plant.n_alpha, n_nodes))
        self._pnom = fk.pack_plant(self.plant.code, cfg.params)  # the nominal model (computed torque)

    def _fast_chunk(self, k0, k1, ref, rows, pert):
        """Returns (steps done, reason or "", t_diverged)."""
        fk, sim, data, dt_c, pt = self._fk, self.sim, self.data, self.dt_c, self.perturb
        k_new, code = fk.run_chunk(
            k0,
            k1,
            dt_c,
            sim.control_every,
            fk.MJ_STEP,
            self.model._address,
            data._address,
            data.warning.number,
            self.bad_qacc,
            data.qpos,
            data.qvel,
            self._qadr64,
            self._vadr64,
            data.ctrl,
            self.act,
            data.qfrc_applied,
            ref,
            self._gains,
            self._centres,
            self._zmap,
            self._fstate,
            self._ptrue,
            rows,
            self._work,
            pert,
            self._pgains,
            pt.mbuf,
            pt.tbuf,
            pt.lag,
            self._bgains,
            self._pnom,
        )
        if code == fk.OK:
            if k_new == self.n:
                return self._final_state(k_new)
            return k_new, "", None
        t = (k_new - 1) * dt_c  # the last recorded step
        if code in (fk.NONFINITE_TAU, fk.TAU_BOUND):
            return k_new, _torque_reason(rows[k_new - 1 - k0, fk.C_TAU], sim, t), t
        return k_new, _state_reason(int(code == fk.BAD_QACC), data.qpos, data.qvel, sim, t, dt_c), t + dt_c

    def _final_state(self, n: int):
        """The state left by the last step's physics (the compiled loop's own check)."""
        d, fk = self.data, self._fk
        bad = d.warning[self.bad_qacc].number > 0 or (
            fk.check_state(d.qpos, d.qvel, self._qadr64, self._vadr64, self.sim.state_max) != fk.OK
        )
        if bad:
            t = (n - 1) * self.dt_c
            return (
                n,
                _state_reason(
                    self.data.warning[self.bad_qacc].number, self.data.qpos, self.data.qvel, self.sim, t, self.dt_c
                ),
                t + self.dt_c,
            )
        return n, "", None

    # --- the law's own step, called from Python ------------------------------------------------
    def _prepare_plain(self) -> None:
        """Where the law's diagnostics go in a record row, and which fields keep the defaults
        (:mod:`umsnn_mj.control.base`)."""
        keys = set(type(self.ctrl).diagnostics_keys)
        self._diag = [
            (key, self.cols[tuple(key.rsplit("/", 1))])
            for key in type(self.ctrl).diagnostics_keys
            if key.startswith("/")
        ]
        self._chi = "rho" in keys and "rho_dot" in keys  # the law's rho: /nn chi is evaluated
        self._defaults = {
            f"{tp}/{f}"
            for tp in ("/errors", "/control", "/adaptation", "/nn")
            for f in TOPICS[tp]
            if (tp, f) not in (("/control", "tau"), ("/control", "tau_applied"))
        } - keys
        self._y, self._ytrue = np.zeros(4), np.zeros(4)

    def _plain_chunk(self, k0, k1, ref, rows, pert):
        """The loop with the law's ``step`` called once per control period; the perturbation
        channels and the state check are the compiled loop's own functions."""
        n, reason, t_div = self._plain_steps(k0, k1, ref, rows, pert)
        self._fill_defaults(rows[: n - k0])
        return n, reason, t_div

    def _plain_steps(self, k0, k1, ref, rows, pert):
        fk, cfg, sim, data, model, dt_c, pt = (
            self._fk,
            self.cfg,
            self.sim,
            self.data,
            self.model,
            self.dt_c,
            self.perturb,
        )
        n = k1 - k0
        rows[:n] = 0.0
        cols, diag, chi_on = self.cols, self._diag, self._chi
        c_q, c_qt = cols[("/state", "q")].start, cols[("/errors", "q_tilde")].start
        c_tau, c_app = cols[("/control", "tau")].start, cols[("/control", "tau_applied")].start
        c_chi, c_dist = cols[("/nn", "chi")].start, cols[("/disturbance", "matched")].start
        # what depends on t alone, for the whole chunk: time, reference, disturbance, pushes
        t_all = np.arange(k0, k1) * dt_c
        rows[:n, 0] = t_all
        rows[:n, cols[("/reference", "q_d")].start : cols[("/reference", "qddot_d")].stop] = ref[:n]
        true = cfg.true_params()
        if sim.disturbance:
            rows[:n, c_dist : c_dist + 2] = self.plant.module.disturbance(t_all, true).T
        rows[:n, cols[("/disturbance", "push")]] = pert[:n, P_PUSH : P_PUSH + 2]
        chi_fn, ptrue = self.plant.module.chi_packed, self._ptrue
        step, diagnostics, ctrl = self.ctrl.step, self.ctrl.diagnostics, self.ctrl
        qpos, qvel, ctrl_arr, qfrc = data.qpos, data.qvel, data.ctrl, data.qfrc_applied
        qadr64, vadr64, act, n_sub, tau_max = self._qadr64, self._vadr64, self.act, sim.control_every, sim.tau_max
        pg, mbuf, tbuf, lag = self._pgains, pt.mbuf, pt.tbuf, pt.lag
        measure, apply, OK = fk.checked_measure, fk.apply_command, fk.OK
        warn, bad, state_max, mj_step = data.warning.number, self.bad_qacc, sim.state_max, mujoco.mj_step
        for k in range(k0, k1):
            j = k - k0
            r = rows[j]
            prow = pert[j]
            # the plant's state into /state, what the law sees into /errors (the reference is
            # subtracted per chunk, unless the law fills /errors itself)
            y = r[c_qt : c_qt + 4]
            if measure(k, qpos, qvel, qadr64, vadr64, prow, pg, mbuf, r[c_q : c_q + 4], y, state_max) != OK:
                t = (k - 1) * dt_c  # the state the previous step's physics left
                return k, _state_reason(0, qpos, qvel, sim, t, dt_c), t + dt_c
            q, qd = y[0:2].copy(), y[2:4].copy()
            tau = step(k * dt_c, q, qd, Reference(ref[j]))  # a view: valid during the call
            if type(tau) is not float:
                tau = _torque(tau, ctrl)
            r[c_tau] = tau
            if diag:
                d = diagnostics()
                for key, sl in diag:
                    if key in d:
                        r[sl] = d[key]
                if chi_on:
                    r[c_chi] = chi_fn(q, qd, d["rho"], d["rho_dot"], ptrue)
            if not abs(tau) <= tau_max:  # also NaN
                r[c_app] = np.nan  # nothing applied: the run stops here
                return k + 1, _torque_reason(tau, sim, k * dt_c), k * dt_c
            r[c_app] = apply(k, tau, prow, pg, tbuf, lag, ctrl_arr, act, qfrc, vadr64, r[c_dist], r[c_dist + 1])
            for _ in range(n_sub):
                mj_step(model, data)
            if warn[bad] > 0:
                t = k * dt_c
                return k + 1, _state_reason(warn[bad], qpos, qvel, sim, t, dt_c), t + dt_c
        if k1 == self.n:
            return self._final_state(k1)
        return k1, "", None

    def _fill_defaults(self, rows) -> None:
        """The fields the law does not fill (the module docstring of control.base), per chunk."""
        if not len(rows):
            return
        c, d = self.cols, self._defaults
        col = lambda tp, f: rows[:, c[(tp, f)]]  # noqa: E731
        if "/errors/q_tilde" in d:
            rows[:, c[("/errors", "q_tilde")]] -= col("/reference", "q_d")
            rows[:, c[("/errors", "qdot_tilde")]] -= col("/reference", "qdot_d")
        if "/errors/delta" in d:
            rows[:, c[("/errors", "delta")]] = np.nan
        if "/control/tau_c" in d:
            rows[:, c[("/control", "tau_c")]] = col("/control", "tau")
        if not self._chi:
            rows[:, c[("/nn", "chi")]] = np.nan
        if "/nn/chi_hat" in d:
            rows[:, c[("/nn", "chi_hat")]] = np.nan


def _torque(tau, ctrl) -> float:
    """A law's torque as a float; a one-line error when a law returns something else."""
    try:
        return float(tau)
    except (TypeError, ValueError):
        from umsnn_mj.errors import ConfigError

        raise ConfigError(
            f"law {type(ctrl).__name__}: step returned {tau!r}; it must return the torque as one float"
        ) from None


class PlantIO:
    """One control step's plumbing between a law and MjData, outside the compiled loop: what
    the law measures (the perturbation channels on the true q, qdot) and what its command
    becomes (delay, lag, limit, noise, ctrlrange; the disturbance -tau_d and the pushes through
    qfrc_applied). The compiled loop does the same in ``run_chunk`` with the same functions
    (:func:`umsnn_mj.control.fast.measure`, ``actuate``); the dm_control environment steps
    through this object, so its observations and actions see every ``perturb.*`` channel."""

    def __init__(self, cfg: RunConfig, model, *, chunk: int = CHUNK_STEPS):
        from umsnn_mj.control import fast as fk

        self.fk, self.cfg, self.plant = fk, cfg, get_plant(cfg.plant)
        self.qadr, self.vadr = self.plant.addresses(model)
        self.qadr64, self.vadr64 = self.qadr.astype(np.int64), self.vadr.astype(np.int64)
        self.act = self.plant.actuator_id(model)
        self.dt = cfg.sim.control_period
        self.perturb = Perturbations(cfg, self.dt, clamp=ctrl_clamp(model, self.act))
        self.pg = self.perturb.gains()
        self._true = cfg.true_params()
        self._rows = np.zeros((chunk, P_WIDTH))
        self._k0 = -chunk  # first step of the rows in _rows
        self.y, self.ytrue = np.zeros(4), np.zeros(4)

    def prow(self, k: int) -> np.ndarray:
        """Step k's noise and pushes (drawn chunk by chunk, in order)."""
        n = len(self._rows)
        if not (self._k0 <= k < self._k0 + n):
            self._k0 = self._k0 + n if k == self._k0 + n else k
            self.perturb.rows(self._k0, n, self._rows)
        return self._rows[k - self._k0]

    def measure(self, k: int, data) -> np.ndarray:
        """[q, qdot] as the law sees it at step k (``self.ytrue``: the plant's)."""
        self.fk.measure(
            k,
            data.qpos,
            data.qvel,
            self.qadr64,
            self.vadr64,
            self.prow(k),
            self.pg,
            self.perturb.mbuf,
            self.ytrue,
            self.y,
        )
        return self.y

    def actuate(self, k: int, u: float, data) -> float:
        """Apply the command u at step k: the actuator's torque into ctrl, -tau_d and the pushes
        into qfrc_applied. Returns the torque applied."""
        prow = self.prow(k)
        tau = self.fk.actuate(k, float(u), prow, self.pg, self.perturb.tbuf, self.perturb.lag)
        data.ctrl[self.act] = tau
        td = self.plant.module.disturbance(k * self.dt, self._true) if self.cfg.sim.disturbance else np.zeros(2)
        if self.perturb.pushes:
            data.qfrc_applied[self.vadr] = -td + prow[P_PUSH : P_PUSH + 2]
        else:
            data.qfrc_applied[self.vadr] = -td
        return tau


def simulate(
    cfg: RunConfig,
    *,
    sinks=(),
    keep: bool | int = False,
    progress: bool = False,
    model=None,
    fast: bool | None = None,
    stop=None,
    controller: Controller | None = None,
) -> Rollout:
    """Run the closed loop for ``cfg`` (see :class:`Simulation` and :meth:`Simulation.run`)."""
    return Simulation(cfg, model=model, fast=fast, controller=controller).run(
        sinks=sinks, keep=keep, progress=progress, stop=stop
    )
