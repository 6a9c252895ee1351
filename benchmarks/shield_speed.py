"""What the safety shield costs inside RL rollouts, per backend, robot and simulation mode.

For each robot and mode, random-action rollouts at the default rates (20 physics steps per RL step)
with no shield and with the ``rnn`` and ``qp`` backends. RL steps per second come from an uninstrumented
rollout and are reported with the ratio shielded / unshielded (the aim: >= 0.7 on both robots). A second,
instrumented rollout times each ``filter`` call, the shield asked in Python as a robot's control loop
would ask it (the uninstrumented rollouts run it inside the env's compiled substeps;
the no-row case is one numba call, the rest composes the projection QP for the RNN or daqp, and, for
the RNN, any exact fallback), with the RNN's iterations, its fallback rate (outputs that missed a row by more than 1e-9
and were replaced by the exact projection) and how often the shield changed the action. Then the RNN
shield under every attack of ``planners/attacks.py`` (what broke), and each backend's per-call latency
under every attack with the shielded / unshielded speed on the same actions, of one env and of the
batched vector env (8 sub-envs, the attack chosen per sub-env).

    python benchmarks/shield_speed.py [--steps N] [--modes kinematic dynamic]    (~6 min)
                                      [--json [PATH] [--note TEXT] [--readme [README.md]]]  (docs/results/speed.json)
                                      [--import MODULE] [--envs ID ...]  (a robot of your own, only some envs)
"""

from __future__ import annotations

import argparse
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
    stats,
    write_readme,
)

with quiet():  # pybullet's import banner
    import dualarm_env
    from planners.attacks import ATTACKS, attack_rollout, vector_attack

SHIELDS = (None, "rnn", "qp")  # no shield, the paper's network, the exact projection
VECTOR_ENVS = 8  # sub-envs of the batched vector env in the latency section's speed ratio


class Timed:
    """A Shield's every ``filter`` call timed into ``log`` (wall-clock and the thread's CPU time), with what
    it reports. It offers no compiled batch, so the env asks it in Python at each substep, as a robot's
    control loop would call the shield."""

    def __init__(self, shield, log):
        self.shield, self.log = shield, log

    def __getattr__(self, name):  # the shield's own attributes (kinematics, counters) for the attacks
        return getattr(self.__dict__["shield"], name)

    def reset(self, state):
        self.shield.reset(state)

    def filter(self, state, qdot):
        log = self.log
        start = time.perf_counter()
        cpu = time.thread_time()  # the call's own work, without time pre-empted by the OS: inside the wall-clock
        qdot_safe, info = self.shield.filter(state, qdot)
        cpu = time.thread_time() - cpu
        log["call"].append(time.perf_counter() - start)
        log["cpu"].append(cpu)
        log["collision_rows"].append(info["rows"])
        for key in ("iterations", "fallback", "active", "feasible"):
            log[key].append(info[key])
        return qdot_safe, info


def instrument(env, log):
    """Time the env's shield per call (``Timed``) from now on."""
    env.unwrapped.shield = Timed(env.unwrapped.shield, log)


def _rollout(env, steps):
    env.reset(seed=0)
    env.action_space.seed(0)
    violations = 0
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        violations += terminated
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start), violations


def rollout(env_id, shield, steps, mode):
    with quiet():
        env = gym.make(env_id, shield=shield, mode=mode)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # warm-up (numba)
    rate, violations = _rollout(env, steps)
    out = {"steps_per_s": rate, "violations": int(violations)}
    if shield is not None:
        log = {k: [] for k in ("call", "cpu", "collision_rows", "iterations", "fallback", "active", "feasible")}
        instrument(env, log)
        _rollout(env, max(100, steps // 4))
        fallback, with_rows = np.array(log["fallback"]), np.array(log["collision_rows"]) > 0
        out.update(call=stats(log["call"]), calls=len(log["call"]),
                   collision_rows_mean=float(np.mean(log["collision_rows"])),
                   iterations_mean=float(np.mean(log["iterations"])),
                   iterations_p95=float(np.percentile(log["iterations"], 95)),
                   fallback_rate=float(np.mean(fallback)), with_rows_rate=float(np.mean(with_rows)),
                   fallback_rate_with_rows=float(np.mean(fallback[with_rows])) if with_rows.any() else 0.0,
                   active_rate=float(np.mean(log["active"])),
                   infeasible=int(np.size(log["feasible"]) - np.sum(log["feasible"])))
    env.close()
    return out


def _paired_steps(shielded, plain, attack, steps, seed=44009):
    """The shielded env driven by ``attack`` (a name of planners/attacks.py) and the unshielded env given the
    same actions, a step of each in turn, so that a slow spell of the machine weighs on both alike: the
    seconds spent inside each env's ``step`` and the shielded env's steps costed."""
    inside, violations = {shielded: 0.0, plain: 0.0}, 0
    for env in inside:
        env.reset(seed=seed)
    shielded.action_space.seed(seed)  # the random attack's draws
    for _ in range(steps):
        action = ATTACKS[attack](shielded)
        for env in inside:
            start = time.perf_counter()
            _, _, _, truncated, info = env.step(action)
            inside[env] += time.perf_counter() - start
            violations += env is shielded and info["cost"] > 0
            if truncated:
                env.reset()
    return inside[shielded], inside[plain], violations


def latency(env_id, backend, mode, attack, steps) -> dict:
    """Per-call latency of ``filter`` (ms: p50, p99, p99.9, max, after the first 200 calls; the calls longer
    than the physics period, the deadline a real controller would miss; the largest call's CPU time, its own
    work without what the OS pre-empted) and the RNN's
    fallback rate, with ``attack`` (planners/attacks.py) choosing the actions; and the shielded env's speed
    against the unshielded env's on the same actions (time inside ``env.step`` only)."""
    with quiet():
        env = gym.make(env_id, shield=backend, mode=mode, terminate_on_violation=False)
        plain = gym.make(env_id, mode=mode, terminate_on_violation=False)
    log = {k: [] for k in ("call", "cpu", "collision_rows", "iterations", "fallback", "active", "feasible")}
    instrument(env, log)
    shielded, unshielded, violations = _paired_steps(env, plain, attack, steps)
    physics = {name: e.unwrapped.sim.physics_seconds / max(e.unwrapped.sim.physics_steps, 1)
               for name, e in (("shielded", env), ("unshielded", plain))}
    period_ms = env.unwrapped.physics_dt * 1e3
    env.close()
    plain.close()
    ms = np.array(log["call"][200:]) * 1e3
    out = {"p50_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
           "p999_ms": float(np.percentile(ms, 99.9)), "max_ms": float(ms.max()), "calls": int(ms.size),
           "over_period_calls": int(np.sum(ms > period_ms)), "period_ms": period_ms,
           "max_cpu_ms": float(np.max(log["cpu"][200:]) * 1e3),
           "fallback_rate": float(np.mean(log["fallback"][200:])), "violating_steps": int(violations),
           "x_unshielded": unshielded / shielded}
    if mode == "dynamic":  # PyBullet's physics step alone (its cost depends on what the motors do)
        out.update({f"physics_us_{name}": seconds * 1e6 for name, seconds in physics.items()})
    return out


def vector_ratio(env_id, backend, mode, attack, steps, num_envs=VECTOR_ENVS) -> dict:
    """The batched vector env's shielded / unshielded speed on the same actions: ``attack`` chosen for every
    sub-env of the shielded env (planners.attacks.vector_attack) and given to the unshielded one too, a step
    of each in turn (time inside ``step`` only; autoreset at the id's time limit, no termination)."""
    with quiet():
        envs = {shield: gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                                     shield=shield, mode=mode, terminate_on_violation=False)
                for shield in (backend, None)}
    inside = dict.fromkeys(envs, 0.0)
    envs[backend].single_action_space.seed(44009)  # the random attack's draws
    for env in envs.values():
        env.reset(seed=44009)
        env.step(np.zeros(env.action_space.shape))  # warm-up (numba)
    for _ in range(steps):
        actions = vector_attack(envs[backend], attack)
        for shield, env in envs.items():
            start = time.perf_counter()
            env.step(actions)
            inside[shield] += time.perf_counter() - start
    for env in envs.values():
        env.close()
    return {"vector_shielded_s": inside[backend], "vector_unshielded_s": inside[None],
            "x_unshielded_vector": inside[None] / inside[backend]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="RL steps per rollout (default 1000)")
    parser.add_argument("--modes", nargs="+", default=["kinematic", "dynamic"], choices=["kinematic", "dynamic"])
    add_record_arguments(parser)
    add_robot_arguments(parser, "--envs", "env ids", "the first id of every registered robot")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be positive")
    machine = checked_record_arguments(parser, args)
    env_ids = chosen(parser, args, "--envs", dualarm_env.env_ids, one_id_per_robot)

    results = {}
    for mode in args.modes:
        for env_id in env_ids:
            for shield in SHIELDS:
                results[f"{env_id} {mode} {shield}"] = r = {"env": env_id, "mode": mode, "shield": str(shield),
                                                            **rollout(env_id, shield, args.steps, mode)}
                r["x_none"] = r["steps_per_s"] / results[f"{env_id} {mode} None"]["steps_per_s"]

    worst = min(r["x_none"] for r in results.values() if r["shield"] != "None")
    aim = (f"Aim: shielded / unshielded steps per second >= 0.7 everywhere: worst {worst:.2f} -> "
           f"{'met' if worst >= 0.7 else 'NOT met'}")

    attacks = {}
    for mode in args.modes:
        for env_id in env_ids:
            for name in ATTACKS:
                with quiet():
                    env = gym.make(env_id, shield="rnn", mode=mode, terminate_on_violation=False)
                attacks[f"{env_id} {mode} {name}"] = {"env": env_id, "mode": mode, "attack": name,
                                                      **attack_rollout(env, name, max(100, args.steps // 4), seed=0)}
                env.close()
    latencies, vector_steps = {}, min(100, max(10, args.steps // 10))
    for mode in args.modes:
        for env_id in env_ids:
            for backend in SHIELDS[1:]:
                for name in ATTACKS:
                    row = latencies[f"{env_id} {mode} {backend} {name}"] = {
                        "env": env_id, "mode": mode, "shield": backend, "attack": name,
                        **latency(env_id, backend, mode, name, 250)}
                    row.update(vector_ratio(env_id, backend, mode, name, vector_steps))
    settings = {"steps": args.steps, "modes": args.modes, "imports": args.imports, "vector_envs": VECTOR_ENVS,
                "vector_steps": vector_steps}
    result = {"settings": settings, "results": results, "attacks": attacks, "latency": latencies}
    print_tables("shield", result, machine)
    print(f"\n{aim}")
    worst = max(latencies.values(), key=lambda r: r["max_ms"])
    print(f"\nworst: p99 {max(r['p99_ms'] for r in latencies.values()):.3f} ms, max {worst['max_ms']:.2f} ms "
          f"(CPU time: {max(r['max_cpu_ms'] for r in latencies.values()):.2f} ms), "
          f"{sum(r['over_period_calls'] for r in latencies.values())} of "
          f"{sum(r['calls'] for r in latencies.values()):,} calls longer than the physics period; "
          f"shielded / unshielded speed on the same actions >= {min(r['x_unshielded'] for r in latencies.values()):.2f} "
          f"(one env), >= {min(r['x_unshielded_vector'] for r in latencies.values()):.2f} (vector env)")
    if args.json is not None:
        data = record(args.json, "shield", result, machine)
        if args.readme is not None:
            write_readme(args.readme, data)


if __name__ == "__main__":
    main()
