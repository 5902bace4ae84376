"""A random policy beside the paper's adaptive NN law, on the same dm_control environment.

    python examples/random_vs_adaptive.py                          # the arm, 5 s simulated
    python examples/random_vs_adaptive.py --plant vibro-cart       # the cart, 0.3 s (2e-5 s steps)

Both policies see only the observations (q, qdot, the reference, the time) of
``umsnn_mj.envs.load(plant)``; the random one draws torques uniformly within the action spec
(the motor's ctrlrange). Prints each one's return (the sum of the rewards, at most one per
step) and its tracking errors, from the observations.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from umsnn_mj import envs
from umsnn_mj.plants import get_plant

SECONDS = {"manipulator": 5.0, "vibro-cart": 0.3}  # s simulated: a few s of wall time each


def episode(env, policy):
    """Run one episode; return (return, errors (N, 2) of [q_c, q_n] against the reference)."""
    ts, total, errors = env.reset(), 0.0, []
    while True:
        errors.append(ts.observation["q"] - ts.observation["q_d"])
        if ts.last():
            break
        ts = env.step(policy(ts))
        total += ts.reward
    return total, np.array(errors)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="manipulator", choices=["manipulator", "vibro-cart"])
    ap.add_argument(
        "--seconds",
        type=float,
        default=None,
        help="simulated time (default: " + ", ".join(f"{k} {v:g} s" for k, v in SECONDS.items()) + ")",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the random policy")
    args = ap.parse_args(argv)
    seconds = args.seconds if args.seconds is not None else SECONDS[args.plant]

    env = envs.load(args.plant, environment_kwargs={"time_limit": seconds})
    spec = env.action_spec()
    rng = np.random.default_rng(args.seed)

    def random_policy(ts):
        return rng.uniform(spec.minimum, spec.maximum)

    policies = {"random": random_policy, "adaptive NN": envs.ControllerPolicy(env.task.cfg)}
    plant = get_plant(args.plant)
    (c, n), (uc, un) = plant.labels, plant.units
    dt = env.control_timestep()
    print(
        f"{args.plant}, {seconds:g} s = {round(seconds / dt)} steps of {dt:g} s; "
        f"action in [{spec.minimum[0]:g}, {spec.maximum[0]:g}] N m; reward per step in [0, 1]"
    )
    print(
        f"{'policy':12s} {'return':>9s} {'rms ' + c:>12s} {'max ' + c:>12s} {'rms ' + n:>12s} "
        f"{'max ' + n:>12s} {'wall':>6s}"
    )
    for name, policy in policies.items():
        t0 = time.perf_counter()
        ret, e = episode(env, policy)
        wall = time.perf_counter() - t0
        rms, mx = np.sqrt(np.mean(e**2, axis=0)), np.abs(e).max(axis=0)
        print(
            f"{name:12s} {ret:9.1f} {rms[0]:8.2e} {uc:3s} {mx[0]:8.2e} {uc:3s} "
            f"{rms[1]:8.2e} {un:3s} {mx[1]:8.2e} {un:3s} {wall:5.1f}s"
        )


if __name__ == "__main__":
    main()
