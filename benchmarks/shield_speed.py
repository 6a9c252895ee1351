"""What the safety shield costs inside RL rollouts, per backend and robot.

For each robot, random-action rollouts at the default rates (kinematic mode, 20 physics steps per RL
step) with ``shield=None``, ``"rnn"`` and ``"qp"``. The shield's ``filter`` runs once per physics step;
each call is timed in place (``rows``: kinematics + safety rows; the rest: the RNN or daqp projection
and, for the RNN, any exact fallback), with the RNN's iterations, its fallback rate (outputs that missed
a row by more than 1e-9 and were replaced by the exact projection) and how often the shield changed the
action. RL steps per second are reported for each setting, with the slowdown against no shield.

    python benchmarks/shield_speed.py [--steps N] [--json PATH]    (~1 min)
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
from _util import cell, quiet, stats

with quiet():  # pybullet's import banner
    import dualarm_env

SHIELDS = (None, "rnn", "qp")


def instrument(shield, log):
    """Time every ``filter`` call (and the ``rows`` part of it) of a Shield instance into ``log``."""
    filter_, rows_ = shield.filter, shield.rows

    def rows(q):
        start = time.perf_counter()
        out = rows_(q)
        log["rows"].append(time.perf_counter() - start)
        log["collision_rows"].append(out.G.shape[0])
        return out

    def filter(env, qdot):
        start = time.perf_counter()
        qdot_safe, info = filter_(env, qdot)
        log["call"].append(time.perf_counter() - start)
        for key in ("iterations", "fallback", "active", "feasible"):
            log[key].append(info[key])
        return qdot_safe, info

    shield.rows, shield.filter = rows, filter


def rollout(env_id, shield, steps):
    with quiet():
        env = gym.make(env_id, shield=shield)
    log = {k: [] for k in ("call", "rows", "collision_rows", "iterations", "fallback", "active", "feasible")}
    if shield is not None:
        instrument(env.unwrapped.shield, log)
    env.reset(seed=0)
    env.action_space.seed(0)
    env.step(env.action_space.sample())  # warm-up (numba)
    for v in log.values():
        v.clear()
    violations = 0
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        violations += terminated
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    out = {"steps_per_s": rate, "violations": int(violations)}
    if shield is not None:
        fallback, with_rows = np.array(log["fallback"]), np.array(log["collision_rows"]) > 0
        out.update(call=stats(log["call"]), rows=stats(log["rows"]),
                   solve=stats(np.subtract(log["call"], log["rows"])), calls=len(log["call"]),
                   collision_rows_mean=float(np.mean(log["collision_rows"])),
                   iterations_mean=float(np.mean(log["iterations"])),
                   iterations_p95=float(np.percentile(log["iterations"], 95)),
                   fallback_rate=float(np.mean(fallback)), with_rows_rate=float(np.mean(with_rows)),
                   fallback_rate_with_rows=float(np.mean(fallback[with_rows])) if with_rows.any() else 0.0,
                   active_rate=float(np.mean(log["active"])),
                   infeasible=int(np.size(log["feasible"]) - np.sum(log["feasible"])))
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="RL steps per rollout (default 1000)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args()

    results = {}
    for env_id in dualarm_env.ENV_IDS:
        for shield in SHIELDS:
            results[f"{env_id} {shield}"] = r = rollout(env_id, shield, args.steps)
            r["x_none"] = r["steps_per_s"] / results[f"{env_id} None"]["steps_per_s"]

    print(f"Shield cost per physics step in random-action rollouts ({args.steps} RL steps, kinematic mode; "
          "us, median / p95)\n")
    header = (f"{'env':<20}{'shield':<7}{'call':>14}{'rows':>13}{'solve':>14}{'crows':>7}{'iters':>7}"
              f"{'it p95':>7}{'w/ rows':>9}{'fallback':>10}{'fb|rows':>9}{'active':>8}")
    print(header + "\n" + "-" * len(header))
    for key, r in results.items():
        env_id, shield = key.split()
        if shield == "None":
            continue
        parts = "".join(cell(r[k], w, 1) for k, w in (("call", 14), ("rows", 13), ("solve", 14)))
        print(f"{env_id:<20}{shield:<7}{parts}"
              f"{r['collision_rows_mean']:>7.1f}{r['iterations_mean']:>7.1f}{r['iterations_p95']:>7.0f}"
              f"{r['with_rows_rate']:>9.1%}{r['fallback_rate']:>10.2%}{r['fallback_rate_with_rows']:>9.1%}"
              f"{r['active_rate']:>8.1%}")
    print("\n(rows: kinematics + safety rows; solve: the rest of the call; crows: mean collision rows kept;"
          "\n iters: RNN iterations per call, mean and p95; w/ rows: calls with >= 1 collision row; fallback:"
          "\n RNN outputs replaced by the exact projection, over all calls and over calls w/ rows;"
          "\n active: calls that changed the action)")

    print("\nRL steps per second (random actions, 20 physics steps each)\n")
    header = f"{'env':<20}{'shield':<7}{'steps/s':>9}{'x none':>8}{'violations':>12}"
    print(header + "\n" + "-" * len(header))
    for key, r in results.items():
        env_id, shield = key.split()
        print(f"{env_id:<20}{shield:<7}{r['steps_per_s']:>9.0f}{r['x_none']:>8.2f}{r['violations']:>12}")
    print("\n(violations: episodes terminated by a collision or a joint limit)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"steps": args.steps, "results": results}, fh, indent=2)


if __name__ == "__main__":
    main()
