"""How fast the Gymnasium envs run, against panda-gym's PandaReach-v3 as a peer PyBullet env.

For each robot in kinematic and dynamic mode, on each engine (``--physics``: PyBullet and MuJoCo), at the default rates (control_dt = 40 ms, physics_dt =
2 ms: 20 physics substeps per step, as PandaReach's 20 x 2 ms), it measures:
- steps per second over random actions, resetting on termination or truncation;
- reset time, median over repeated ``reset()`` calls;
- load time, ``gym.make`` + first ``reset``, median of a few.
and the same for ``PandaReach-v3``, with the ratio of our steps per second to Panda's. panda-gym is a
benchmark-only dependency (``pip install panda-gym``, the ``bench`` extra); without it that row is skipped.

    python benchmarks/env_speed.py [--steps N] [--resets N] [--loads N]    (~1 min)
                                   [--json [PATH] [--note TEXT] [--readme [README.md]]]  (docs/results/speed.json)
                                   [--import MODULE] [--envs ID ...]     (a robot of your own, only some envs)
"""

from __future__ import annotations

import argparse
import importlib.util
import time

import gymnasium as gym
import numpy as np
from _util import (
    add_record_arguments,
    add_robot_arguments,
    checked_record_arguments,
    chosen,
    one_id_per_robot,
    print_tables,
    quiet,
    record,
    write_readme,
)

with quiet():  # pybullet's import banner
    import dualarm_env

MODES = ("kinematic", "dynamic")
ENGINES = ("pybullet", "mujoco")
PANDA_ID = "PandaReach-v3"


def measure(env_id, kwargs, steps, resets, loads):
    """Steps per second, median reset time (ms) and median load time (ms) of one env."""
    load_times = []
    for _ in range(loads):
        start = time.perf_counter()
        with quiet():
            env = gym.make(env_id, **kwargs)
            env.reset(seed=0)
        load_times.append(time.perf_counter() - start)
        env.close()
    with quiet():
        env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    episodes = 0
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
            episodes += 1
    rate = steps / (time.perf_counter() - start)
    reset_times = []
    for seed in range(resets):
        start = time.perf_counter()
        env.reset(seed=seed)
        reset_times.append(time.perf_counter() - start)
    env.close()
    return {"steps_per_s": rate, "episodes": episodes, "reset_ms": 1e3 * float(np.median(reset_times)),
            "load_ms": 1e3 * float(np.median(load_times))}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement (default 3000)")
    parser.add_argument("--resets", type=int, default=50, help="resets timed (default 50)")
    parser.add_argument("--loads", type=int, default=3, help="loads timed (default 3)")
    parser.add_argument("--physics", nargs="+", default=list(ENGINES), choices=ENGINES,
                        help="the engines (default both; MuJoCo needs the mujoco extra)")
    add_record_arguments(parser)
    add_robot_arguments(parser, "--envs", "env ids", "the first id of every registered robot")
    args = parser.parse_args(argv)
    if "mujoco" in args.physics and importlib.util.find_spec("mujoco") is None:
        parser.error("--physics mujoco needs MuJoCo: pip install -e \".[mujoco]\" (or leave it out)")
    machine = checked_record_arguments(parser, args)
    ours = [(env_id, mode, physics) for env_id in chosen(parser, args, "--envs", dualarm_env.env_ids, one_id_per_robot)
            for mode in MODES for physics in args.physics]

    try:
        with quiet():
            import panda_gym  # noqa: F401  (registers PandaReach-v3)
        panda = measure(PANDA_ID, {}, args.steps, args.resets, args.loads)
    except ImportError:
        panda = None
    rows = {}
    for env_id, mode, physics in ours:
        name = f"{env_id} {mode}" + ("" if physics == "pybullet" else f" {physics}")
        rows[name] = {"env": env_id, "mode": mode, "physics": physics,
                      **measure(env_id, {"mode": mode, "physics": physics}, args.steps, args.resets, args.loads)}
        if panda is not None:
            rows[name]["x_panda"] = rows[name]["steps_per_s"] / panda["steps_per_s"]

    settings = {"steps": args.steps, "resets": args.resets, "loads": args.loads, "imports": args.imports,
                "physics": args.physics}
    result = {"settings": settings, "ours": rows, "panda_reach": panda}
    print_tables("env", result, machine)
    if panda is None:
        print(f"\n({PANDA_ID} not measured: pip install panda-gym)")
    if args.json is not None:
        data = record(args.json, "env", result, machine)
        if args.readme is not None:
            write_readme(args.readme, data)


if __name__ == "__main__":
    main()
