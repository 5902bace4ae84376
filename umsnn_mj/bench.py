"""``umsnn-mj bench``: the closed loop with logging divided by bare ``mj_step``, per plant.

Both are timed in this process over the same number of physics steps on the same
model. Prints the figures; the target of issue 3 is <= 1.5x.
"""

from __future__ import annotations

import os
import tempfile
import time

import mujoco
import numpy as np

from umsnn_mj.sim.config import apply_overrides
from umsnn_mj.sim.presets import get_preset
from umsnn_mj.sim.run import log_sink
from umsnn_mj.sim.runner import build_model, simulate


def _bare(model, n: int) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return time.perf_counter() - t0


def bench_plant(plant: str, *, steps: int = 20_000) -> dict:
    from umsnn_mj.log import LogWriter

    cfg = get_preset(plant)
    cfg = apply_overrides(cfg, [f"sim.duration={steps * cfg.sim.control_period}"])
    model = build_model(cfg)
    bare = min(_bare(model, steps) for _ in range(3))
    t0 = time.perf_counter()
    simulate(cfg, model=model)
    loop = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "log.mcap")
        t0 = time.perf_counter()
        with LogWriter(path, n_alpha=len(cfg.params.alpha()), config=cfg.to_dict()) as w:
            r = simulate(cfg, model=model, sink=log_sink(w))
            w.finish({"n_steps": r.n_steps})
        logged = time.perf_counter() - t0
    us = 1e6 / steps
    return {"plant": plant, "steps": steps, "bare_us": bare * us, "loop_us": loop * us,
            "loop_logged_us": logged * us, "ratio_loop": loop / bare, "ratio_logged": logged / bare}


def bench_cli(*, steps: int = 20_000) -> int:
    rows = [bench_plant(p, steps=steps) for p in ("manipulator", "vibro-cart")]
    print(f"{'plant':<12} {'steps':>7} {'bare mj_step':>13} {'loop':>10} {'loop+log':>10} "
          f"{'ratio loop':>11} {'ratio loop+log':>15}")
    for r in rows:
        print(f"{r['plant']:<12} {r['steps']:>7} {r['bare_us']:>10.2f} us {r['loop_us']:>7.2f} us "
              f"{r['loop_logged_us']:>7.2f} us {r['ratio_loop']:>10.1f}x {r['ratio_logged']:>14.1f}x")
    print("target (issue 3): loop+log <= 1.5x bare mj_step")
    return 0
