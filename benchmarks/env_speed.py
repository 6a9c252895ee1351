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

    print(f"Env speed: random actions, {args.steps} steps each, default rates (20 physics substeps per step)\n")
    header = f"{'env':<40}{'steps/s':>10}{'x Panda':>9}{'episodes':>10}{'reset ms':>10}{'load ms':>10}"
    print(header + "\n" + "-" * len(header))
    for name, r in rows.items():
        ratio = f"{r['x_panda']:>9.2f}" if panda is not None else f"{'-':>9}"
        print(f"{name:<40}{r['steps_per_s']:>10.0f}{ratio}{r['episodes']:>10}{r['reset_ms']:>10.2f}{r['load_ms']:>10.1f}")
    if panda is None:
        print(f"{PANDA_ID + ' (panda-gym)':<40}  not installed: pip install panda-gym")
    else:
        p = panda
        print(f"{PANDA_ID + ' (panda-gym)':<40}{p['steps_per_s']:>10.0f}{1.0:>9.2f}{p['episodes']:>10}"
              f"{p['reset_ms']:>10.2f}{p['load_ms']:>10.1f}")
    print(f"\n(reset: median of {args.resets}; load: gym.make + first reset, median of {args.loads}; "
          "x Panda: our steps/s over PandaReach-v3's)")
    if args.json is not None:
        settings = {"steps": args.steps, "resets": args.resets, "loads": args.loads, "imports": args.imports,
                    "physics": args.physics}
        data = record(args.json, "env", {"settings": settings, "ours": rows, "panda_reach": panda}, machine)
        if args.readme is not None:
            write_readme(args.readme, data)


if __name__ == "__main__":
    main()
