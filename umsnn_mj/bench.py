"""``umsnn-mj bench``: the closed loop with logging divided by bare ``mj_step``, per plant.

Both are timed in this process over the same number of physics steps on the same
model, after a warm-up (numba's compiled step loads from its cache). "loop" is the
stepping loop alone (controller, recording, physics); "loop+log" adds handing the
records to the MCAP writer; "setup" is building the model, the reference and the
controller. The target of issue 3 is loop+log <= 1.5x bare mj_step.
"""

from __future__ import annotations

import os
import tempfile
import time

import mujoco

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


def bench_plant(plant: str, *, steps: int = 20_000, repeats: int = 3, fast: bool = True) -> dict:
    cfg = get_preset(plant)
    cfg = apply_overrides(cfg, [f"sim.duration={steps * cfg.sim.control_period}"])
    model, xml = build_model(cfg, return_xml=True)
    simulate(apply_overrides(cfg, ["sim.duration=0.01"]), model=model, fast=fast)  # warm-up
    bare = loop = logged = total = float("inf")
    for _ in range(repeats):  # best of: the machine may be shared
        bare = min(bare, _bare(model, steps))
        r = simulate(cfg, model=model, fast=fast)
        loop = min(loop, r.extra["loop_seconds"])
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            r = simulate_logged(cfg, os.path.join(tmp, "log.mcap"), model=model, xml=xml)
            total = min(total, time.perf_counter() - t0)
            logged = min(logged, r.extra["loop_seconds"])
    us = 1e6 / steps
    return {"plant": plant, "steps": steps, "fast": fast, "bare_us": bare * us, "loop_us": loop * us,
            "loop_logged_us": logged * us, "total_us": total * us,
            "ratio_loop": loop / bare, "ratio_logged": logged / bare, "ratio_total": total / bare}


def bench_cli(*, steps: int = 20_000, plain: bool = False) -> int:
    rows = [bench_plant(p, steps=steps) for p in ("manipulator", "vibro-cart")]
    if plain:
        rows += [bench_plant(p, steps=steps, fast=False, repeats=1) for p in ("manipulator", "vibro-cart")]
    print(f"{'plant':<12} {'path':<6} {'steps':>6} {'mj_step':>9} {'loop':>9} {'loop+log':>9} "
          f"{'run total':>10}   ratios loop / loop+log / total")
    for r in rows:
        print(f"{r['plant']:<12} {'numba' if r['fast'] else 'plain':<6} {r['steps']:>6} "
              f"{r['bare_us']:>6.2f} us {r['loop_us']:>6.2f} us {r['loop_logged_us']:>6.2f} us "
              f"{r['total_us']:>7.2f} us   {r['ratio_loop']:.2f}x / {r['ratio_logged']:.2f}x / "
              f"{r['ratio_total']:.2f}x")
    print("per physics step; target (issue 3): loop+log <= 1.5x bare mj_step; "
          "'run total' adds setup (model, reference) and closing the log")
    return 0
