"""``umsnn-mj bench``: what a step costs, and what a run of any length costs.

Per plant, in this process, over the same number of physics steps on the same model,
after a warm-up (numba's compiled step loads from its cache), best of ``repeats``:

* ``mj_step``: bare ``mujoco.mj_step`` from Python on the model at rest (the baseline
  of the ratios);
* ``replay``: the closed loop's own torques and disturbances replayed open loop in a
  compiled loop: bare physics along the same trajectory (the solver's work depends on
  the state; at rest it does less);
* ``loop``: the closed loop (reference, law, recording, metrics, physics), no log;
* ``loop+log full`` / ``loop+log default``: the same with the MCAP log of every
  control step / at the default ``log.rate_hz``, timed until the log is on disk
  (its writer thread drained and the file closed).

Then, per plant, two real ``umsnn-mj run`` processes, a short and a long one: peak RSS
(the run's own VmHWM, from its timing.json), the time from the command's start to its
first control step (from the same file), and the log's bytes per simulated second at the
default rate.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np

from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.run import simulate_logged
from umsnn_mj.sim.runner import build_model, simulate


def _bare(model, n: int) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return time.perf_counter() - t0


def _replay_kernel():
    import numba

    @numba.njit(nogil=True, cache=True)
    def replay(mj_step, m_ptr, d_ptr, n_sub, ctrl, act, qfrc, v0, v1, tau, dc, dn):
        for k in range(len(tau)):
            ctrl[act] = tau[k]
            qfrc[v0] = -dc[k]
            qfrc[v1] = -dn[k]
            for _ in range(n_sub):
                mj_step(m_ptr, d_ptr)

    return replay


def _replay(cfg, model, r) -> float:
    """Seconds to step ``model`` through rollout ``r``'s torques and disturbances, compiled."""
    from umsnn_mj.control import fast as fk
    from umsnn_mj.plants import get_plant

    plant = get_plant(cfg.plant)
    data = mujoco.MjData(model)
    qadr, vadr = plant.addresses(model)
    act = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, plant.actuator)
    data.qpos[qadr], data.qvel[vadr] = cfg.q0, cfg.qd0
    mujoco.mj_forward(model, data)
    tau = np.ascontiguousarray(r.topics["/control"]["tau_applied"])
    dc = np.ascontiguousarray(r.topics["/disturbance"]["matched"])
    dn = np.ascontiguousarray(r.topics["/disturbance"]["mismatched"])
    kernel = _replay_kernel()
    t0 = time.perf_counter()
    kernel(
        fk.MJ_STEP,
        model._address,
        data._address,
        cfg.sim.control_every,
        data.ctrl,
        act,
        data.qfrc_applied,
        int(vadr[0]),
        int(vadr[1]),
        tau,
        dc,
        dn,
    )
    return time.perf_counter() - t0


def bench_plant(plant: str, *, steps: int = 300_000, repeats: int = 3, fast: bool = True) -> dict:
    cfg = get_preset(plant)
    cfg = apply_overrides(cfg, [f"sim.duration={steps * cfg.sim.timestep}"])
    model, xml = build_model(cfg, return_xml=True)
    simulate(apply_overrides(cfg, ["sim.duration=0.01"]), model=model, fast=fast)  # warm-up
    kept = simulate(cfg, model=model, fast=fast, keep=True)
    if fast:
        _replay(cfg, model, kept)  # warm-up
    t = dict.fromkeys(("bare", "replay", "loop", "full", "default", "total"), float("inf"))
    n_phys = kept.n_steps * cfg.sim.control_every
    full = apply_overrides(cfg, ["log.rate_hz=full"])
    for _ in range(repeats):  # best of: the machine may be shared
        t["bare"] = min(t["bare"], _bare(model, n_phys))
        if fast:
            t["replay"] = min(t["replay"], _replay(cfg, model, kept))
        t["loop"] = min(t["loop"], simulate(cfg, model=model, fast=fast).extra["loop_seconds"])
        with tempfile.TemporaryDirectory() as tmp:
            for key, c in (("full", full), ("default", cfg)):
                path = os.path.join(tmp, f"{key}.mcap")
                t0 = time.perf_counter()
                simulate_logged(c, path, model=model, xml=xml)
                t[key] = min(t[key], time.perf_counter() - t0)
    us = 1e6 / n_phys
    out = {
        "plant": plant,
        "steps": n_phys,
        "fast": fast,
        "timestep": cfg.sim.timestep,
        **{f"{k}_us": v * us for k, v in t.items() if np.isfinite(v)},
    }
    for k in ("replay", "loop", "full", "default"):
        if np.isfinite(t[k]):
            out[f"ratio_{k}"] = t[k] / t["bare"]
    if np.isfinite(t["replay"]):
        out["ratio_loop_replay"] = t["loop"] / t["replay"]
        out["ratio_full_replay"] = t["full"] / t["replay"]
        out["ratio_default_replay"] = t["default"] / t["replay"]
    return out


EXAMPLE_LAW = (
    os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "laws", "sliding_mode.py")
    + ":SlidingMode"
)


def bench_law(plant: str, law: str, *, steps: int = 20_000, repeats: int = 3) -> dict:
    """A law's closed loop (no log) per control step against bare mj_step per control step
    (``control_every`` physics steps), warm, best of ``repeats``: what a law called from Python
    costs beside the physics."""
    from umsnn_mj.sim.runner import Simulation

    cfg = apply_overrides(get_preset(plant), [f"law={law}"])
    cfg = apply_overrides(cfg, [f"sim.duration={steps * cfg.sim.control_period}"])
    model = build_model(cfg)
    Simulation(apply_overrides(cfg, ["sim.duration=0.01"]), model=model).run()  # warm-up
    loop, bare, fast = float("inf"), float("inf"), None
    for _ in range(repeats):
        sim = Simulation(cfg, model=model)
        sim.run()
        loop, fast = min(loop, sim.loop_seconds), sim.fast
        bare = min(bare, _bare(model, sim.k * cfg.sim.control_every))
    return {
        "plant": plant,
        "law": law,
        "fast": fast,
        "steps": steps,
        "loop_us": loop / steps * 1e6,
        "bare_us": bare / steps * 1e6,
        "ratio": loop / bare,
    }


def print_laws(rows: list[dict]) -> None:
    print(
        "\na law's step: closed loop (no log) per control step, and ratio to bare mj_step over "
        "the same physics (best of 3)"
    )
    for r in rows:
        path = "compiled" if r["fast"] else "python"
        name = r["law"] if ":" not in r["law"] else r["law"].rsplit("/", 1)[-1]
        print(
            f"  {r['plant']:<12}{name:<34}{path:<10}{r['loop_us']:>8.2f} us  "
            f"mj_step {r['bare_us']:>7.2f} us  {r['ratio']:.2f}x"
        )


def run_process(plant: str, duration: float, *, extra=(), cwd=None) -> dict:
    """One ``umsnn-mj run`` in a child process: peak RSS, time to first step, log size."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        cmd = [
            sys.executable,
            "-m",
            "umsnn_mj.cli",
            "run",
            plant,
            "--duration",
            str(duration),
            "--no-progress",
            "--out",
            out,
            *extra,
        ]
        t0 = time.time()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=cwd)
        try:
            _, status, usage = os.wait4(p.pid, 0)
        except BaseException:  # a stop signal: the child run goes with the bench
            p.kill()
            p.wait()
            raise
        wall = time.time() - t0
        err = p.stderr.read().decode()
        p.stderr.close()
        p.returncode = os.waitstatus_to_exitcode(status)
        res = {
            "plant": plant,
            "duration": duration,
            "exit": p.returncode,
            "wall_s": wall,
            "peak_rss_mb": usage.ru_maxrss / 1024.0,
            "stderr": err.strip(),
        }
        run_dir = out if os.path.isdir(out) else out + ".incomplete"
        if os.path.isdir(run_dir):
            timing = json.load(open(os.path.join(run_dir, "timing.json")))
            res["first_step_s"] = timing["first_step_after_start_s"]
            if timing.get("peak_rss_mb") is not None:  # the run's own VmHWM (ru_maxrss counts
                res["peak_rss_mb"] = timing["peak_rss_mb"]  # the forking parent's image too)
            res["log_bytes"] = os.path.getsize(os.path.join(run_dir, "log.mcap"))
            res["log_bytes_per_s"] = res["log_bytes"] / duration
            res["diverged"] = json.load(open(os.path.join(run_dir, "metrics.json")))["diverged"]
    return res


DURATIONS = {"manipulator": (10.0, 300.0), "vibro-cart": (1.0, 20.0)}  # s: short, long


def bench_cli(
    *, steps: int = 300_000, plain: bool = False, processes: bool = True, long: dict | None = None, laws=None
) -> int:
    laws = list(laws) if laws else ["pd"] + ([EXAMPLE_LAW] if os.path.isfile(EXAMPLE_LAW.rsplit(":", 1)[0]) else [])
    law_rows = [
        bench_law(p, law, steps=min(20_000, max(steps // 15, 1000)))
        for law in laws
        for p in ("manipulator", "vibro-cart")
    ]
    print_laws(law_rows)
    rows = [bench_plant(p, steps=steps) for p in ("manipulator", "vibro-cart")]
    if plain:
        rows += [bench_plant(p, steps=min(steps, 5000), fast=False, repeats=1) for p in ("manipulator", "vibro-cart")]
    print(
        "cost per physics step (best of 3), and ratio to bare mj_step at rest "
        "[ratio to the replayed physics in brackets]"
    )
    print(
        f"{'plant':<12}{'path':<7}{'mj_step':>10}{'replay':>11}{'loop':>24}{'loop+log full':>24}{'loop+log 1 kHz':>24}"
    )
    for r in rows:

        def cell(k, r=r):
            if f"{k}_us" not in r:
                return "-"
            rep = f" [{r[f'ratio_{k}_replay']:.2f}]" if f"ratio_{k}_replay" in r else ""
            return f"{r[f'{k}_us']:.2f} us {r[f'ratio_{k}']:.2f}x{rep}"

        replay = f"{r['replay_us']:.2f} us" if "replay_us" in r else "-"
        print(
            f"{r['plant']:<12}{'numba' if r['fast'] else 'plain':<7}{r['bare_us']:>7.2f} us"
            f"{replay:>11}{cell('loop'):>24}{cell('full'):>24}{cell('default'):>24}"
        )
    print("targets: arm loop+log full <= 1.3x bare mj_step, <= 1.1x at the default rate")
    print("wall time per simulated second (default preset; < 1 s: faster than real time):")
    for r in rows:
        per = 1e-6 / r["timestep"]  # us per step -> s per simulated s
        print(
            f"  {r['plant']:<12}{'numba' if r['fast'] else 'plain':<7}loop {r['loop_us'] * per:.2f} s, "
            f"loop+log 1 kHz {r['default_us'] * per:.2f} s (step {r['timestep']:g} s)"
        )
    if processes:
        long = long or {}
        print("\nwhole runs (child processes, default preset and log rate):")
        print(f"{'plant':<12}{'duration':>10}{'wall':>9}{'peak RSS':>11}{'first step':>12}{'log':>11}{'log/sim s':>12}")
        for plant, (short, lng) in DURATIONS.items():
            res = [run_process(plant, d) for d in (short, long.get(plant, lng))]
            for r in res:
                if "first_step_s" not in r:
                    print(f"{plant:<12}{r['duration']:>9g}s  failed (exit {r['exit']}): {r['stderr'][-200:]}")
                    continue
                print(
                    f"{plant:<12}{r['duration']:>9g}s{r['wall_s']:>8.1f}s{r['peak_rss_mb']:>8.0f} MB"
                    f"{r['first_step_s']:>11.2f}s{r['log_bytes'] / 1e6:>8.2f} MB"
                    f"{r['log_bytes_per_s'] / 1e3:>9.1f} kB" + ("  (diverged)" if r.get("diverged") else "")
                )
            if all("peak_rss_mb" in r for r in res):
                print(
                    f"{'':<12}peak RSS long / short: {res[1]['peak_rss_mb'] / res[0]['peak_rss_mb']:.3f} "
                    "(target <= 1.15)"
                )
    return 0
