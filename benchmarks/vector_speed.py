"""How fast the batched vector env runs (dualarm_env/vector.py), against one DualArmEnv, shielded and not.

For each robot, mode and engine (``--physics``: PyBullet and MuJoCo) at the default rates (20 physics substeps of 2 ms per step), random actions
(seeded), episodes reset as they end: steps per second of one DualArmEnv (``gym.make``) and of
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` for each N, unshielded and with
the RNN shield; the process's resident memory (RSS) after the run and the PyBullet clients the sub-envs
made (kinematic mode: one per sub-env whose covering spheres overlapped; dynamic mode: one per sub-env, so
dynamic rows stop at N = 64). Each configuration runs in its own process
(numba's threads on every core; RSS unshared). ``x single``: the vector env's steps/s over one DualArmEnv's
with the same shield; ``x unshielded``: shielded over unshielded at the same N; RSS per sub-env: the RSS
growth from N = 1, per added sub-env.

    python benchmarks/vector_speed.py [--num-envs N ...] [--seconds S] [--warmup STEPS]      (~8 min)
                                      [--modes kinematic dynamic] [--physics pybullet mujoco]
                                      [--json [PATH] [--note TEXT] [--readme [README.md]]]  (docs/results/speed.json)
                                      [--import MODULE] [--envs ID ...]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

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

NUM_ENVS = (1, 8, 64, 256)
ENGINES = ("pybullet", "mujoco")
SHIELDS = ("none", "rnn")
WARMUP_STEPS = 100  # vector steps before timing: numba's cached kernels loaded, most PyBullet clients made
MAX_DYNAMIC_ENVS = 64  # dynamic mode: a PyBullet client per sub-env (7-28 MB each)


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def measure_one(env_id: str, shield: str, num_envs: int, seconds: float, imports, warmup: int = WARMUP_STEPS,
                mode: str = "kinematic", physics: str = "pybullet") -> dict:
    """Steps per second of one configuration (``num_envs`` 0: one DualArmEnv), in this process."""
    import gymnasium as gym
    import numpy as np

    from dualarm_env.plugins import import_robot_modules

    with quiet():
        import dualarm_env  # noqa: F401
    import_robot_modules(imports)
    kwargs = {"shield": None if shield == "none" else shield, "mode": mode, "physics": physics}
    rng = np.random.default_rng(0)
    if num_envs == 0:
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)
        n = env.action_space.shape[0]

        def step():
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, n))
            if terminated or truncated:
                env.reset()
            return 1
    else:
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
        env.reset(seed=0)
        n = env.single_action_space.shape[0]

        def step():
            env.step(rng.uniform(-1, 1, (num_envs, n)))
            return num_envs
    start = time.perf_counter()
    step()
    first = time.perf_counter() - start
    for _ in range(warmup if num_envs else 20 * warmup):
        step()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        steps += step()
    rate = steps / (time.perf_counter() - start)
    clients = sum(sim is not None for sim in getattr(getattr(env, "engine", None), "sims", ())) if num_envs else int(
        physics == "pybullet")
    out = {"steps_per_s": rate, "first_step_s": first, "rss_mb": _rss_mb(), "pybullet_clients": clients,
           "compiled": bool(getattr(env, "compiled", False))}
    env.close()
    return out


def _key(env_id, mode, shield, n, physics) -> str:
    """A row's name: env, mode, shield and sub-envs, then the engine where it is not PyBullet (the rows hold
    the same as fields)."""
    return f"{env_id} {mode} {shield} {n}" + ("" if physics == "pybullet" else f" {physics}")


def _in_subprocess(env_id, shield, num_envs, seconds, imports, warmup, mode, physics) -> dict:
    command = [sys.executable, str(Path(__file__).resolve()), "--one", env_id, shield, str(num_envs), str(seconds),
               str(warmup), mode, physics, *(f"--import={module}" for module in imports)]
    result = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "--one":  # one configuration, in a process of its own
        env_id, shield, num_envs, seconds, warmup = argv[1], argv[2], int(argv[3]), float(argv[4]), int(argv[5])
        imports = [a.split("=", 1)[1] for a in argv[8:] if a.startswith("--import=")]
        print(json.dumps(measure_one(env_id, shield, num_envs, seconds, imports, warmup, argv[6], argv[7])))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=list(NUM_ENVS), metavar="N",
                        help=f"sub-env counts (default {' '.join(map(str, NUM_ENVS))})")
    parser.add_argument("--seconds", type=float, default=4.0, help="timed seconds per configuration (default 4)")
    parser.add_argument("--warmup", type=int, default=WARMUP_STEPS,
                        help=f"vector steps before timing (one DualArmEnv: 20x as many; default {WARMUP_STEPS})")
    parser.add_argument("--modes", nargs="+", default=["kinematic", "dynamic"], choices=["kinematic", "dynamic"],
                        help="simulation modes (default both)")
    parser.add_argument("--physics", nargs="+", default=list(ENGINES), choices=ENGINES,
                        help="the engines (default both; MuJoCo needs the mujoco extra)")
    add_record_arguments(parser)
    add_robot_arguments(parser, "--envs", "env ids", "the first id of every registered robot")
    args = parser.parse_args(argv)
    if "mujoco" in args.physics and importlib.util.find_spec("mujoco") is None:
        parser.error("--physics mujoco needs MuJoCo: pip install -e \".[mujoco]\" (or leave it out)")
    if any(n < 1 for n in args.num_envs):
        parser.error(f"--num-envs must be positive, got {args.num_envs}")
    if args.warmup < 0:
        parser.error(f"--warmup must be >= 0, got {args.warmup}")
    if not args.seconds > 0:
        parser.error(f"--seconds must be positive, got {args.seconds}")
    machine = checked_record_arguments(parser, args)
    with quiet():
        import dualarm_env
    env_ids = chosen(parser, args, "--envs", dualarm_env.env_ids, one_id_per_robot)
    counts = sorted(set(args.num_envs) | {1})
    rows = {}
    for mode in args.modes:
        for env_id in env_ids:
            for physics in args.physics:
                for shield in SHIELDS:
                    fields = {"env": env_id, "mode": mode, "physics": physics, "shield": shield}
                    single = _in_subprocess(env_id, shield, 0, args.seconds, args.imports, args.warmup, mode, physics)
                    rows[_key(env_id, mode, shield, "single", physics)] = {**fields, "sub_envs": "single",
                                                                           "num_envs": 1, **single}
                    for n in counts:
                        if mode == "dynamic" and n > MAX_DYNAMIC_ENVS:
                            continue
                        one = _in_subprocess(env_id, shield, n, args.seconds, args.imports, args.warmup, mode, physics)
                        rows[_key(env_id, mode, shield, n, physics)] = {**fields, "sub_envs": n, "num_envs": n, **one}
    for row in rows.values():
        env_id, mode, shield, n, physics = (row[k] for k in ("env", "mode", "shield", "sub_envs", "physics"))
        if n == "single":
            continue
        row["x_single"] = row["steps_per_s"] / rows[_key(env_id, mode, shield, "single", physics)]["steps_per_s"]
        row["x_unshielded"] = row["steps_per_s"] / rows[_key(env_id, mode, "none", n, physics)]["steps_per_s"]
        base = rows[_key(env_id, mode, shield, 1, physics)]["rss_mb"]
        row["rss_mb_per_sub_env"] = (row["rss_mb"] - base) / (row["num_envs"] - 1) if row["num_envs"] > 1 else None

    settings = {"num_envs": counts, "seconds": args.seconds, "warmup_steps": args.warmup, "imports": args.imports,
                "modes": args.modes, "physics": args.physics, "max_dynamic_envs": MAX_DYNAMIC_ENVS}
    result = {"settings": settings, "rows": rows}
    print_tables("vector", result, machine)
    if args.json is not None:
        data = record(args.json, "vector", result, machine)
        if args.readme is not None:
            write_readme(args.readme, data)


if __name__ == "__main__":
    main()
