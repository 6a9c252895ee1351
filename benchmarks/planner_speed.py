"""Per-tick cost of every planner along the paper's scenarios, at 1 kHz, side by side, for both robots.

Each planner of the registry (RNN, daqp called directly, quadprog through qpsolvers, JMPI; "qp" is the
same solver as "daqp" and is skipped) drives the env through each robot's paper scenarios as
``evaluate/scenarios.py`` does (kinematic mode, control_dt = physics_dt = 1 ms). Every tick is timed in
three parts: kinematics (a fresh evaluation, not the env's memo), building the composed QP, and the
solver. Then the RNN's own QPs of the run are solved once more by a bare ``daqp.solve`` call on the
arrays ``DaqpSolver`` stacks (what any daqp-based planner must at least spend), and the ratios are
printed: the aim is a Baxter RNN tick <= 2x that bare solve and <= 0.5x the daqp planner's tick.

Times are microseconds, median and p95 over the run.

    python benchmarks/planner_speed.py [--duration S]    (~1 min at the default 4 s)
                                       [--json [PATH] [--note TEXT] [--readme [README.md]]]  (docs/results/speed.json)
                                       [--import MODULE] [--robots NAME ...]   (a robot of your own, only some)
"""

from __future__ import annotations

import argparse
import time

import daqp
import numpy as np
from _util import (
    add_record_arguments,
    add_robot_arguments,
    checked_record_arguments,
    chosen,
    print_tables,
    quiet,
    record,
    stats,
    write_readme,
)

with quiet():  # pybullet's import banner
    from dualarm_env import ROBOTS, DualArmEnv, get_robot
    from evaluate.scenarios import PAPER_SCENARIOS
    from planners import DaqpSolver, make_planner, planner_names

DT = 1e-3


def measured_planners() -> tuple[str, ...]:
    """Every planner registered now (after --import), "qp" under the name "daqp" that the records keep."""
    return tuple("daqp" if name == "qp" else name for name in planner_names())


def run(robot, scenario, name, duration, keep_every=5):
    """Drive one scenario; per-tick times (ticks, 3) in s, a sample of the problems, rows and iterations."""
    spec = get_robot(robot)
    with quiet():
        env = DualArmEnv(robot=robot, task=scenario, mode="kinematic", control_dt=DT, physics_dt=DT,
                         terminate_on_violation=False)
    planner = make_planner(name, spec)
    env.reset(seed=0)
    planner.plan(env.q, *env.reference(0.0), DT)  # warm-up (numba, imports), then start clean
    planner.reset()
    qdot_max = spec.limits[2]
    steps = round(duration / DT)
    times, problems, rows, iterations = np.empty((steps, 3)), [], np.empty(steps), np.empty(steps)
    for i in range(steps):
        x_d, xdot_d = env.reference(env.sim_time)
        spec.kinematics._last = None  # time a fresh evaluation, as a control loop without the env has
        t0 = time.perf_counter()
        state = spec.kinematics.state(env.q)
        t1 = time.perf_counter()
        planner.tracking.set_target(x_d, xdot_d)
        problem = planner.builder.build(state, DT)
        t2 = time.perf_counter()
        result = planner.solve(problem)
        t3 = time.perf_counter()
        times[i] = (t1 - t0, t2 - t1, t3 - t2)
        if i % keep_every == 0:
            problems.append(problem.copy())
        rows[i], iterations[i] = problem.G.shape[0], result.iterations
        env.step(np.clip(result.qdot / qdot_max, -1.0, 1.0))
    env.close()
    return times, problems, rows, iterations


def bare_daqp(problems):
    """Median/p95 of the raw daqp.solve call on the stacked arrays of each problem."""
    out = []
    for problem in problems:
        args = DaqpSolver.daqp_arrays(*DaqpSolver.stacked(problem))
        t0 = time.perf_counter()
        daqp.solve(*args)
        out.append(time.perf_counter() - t0)
    return stats(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="seconds of each scenario (default 4)")
    add_record_arguments(parser)
    add_robot_arguments(parser, "--robots", "robots")
    args = parser.parse_args(argv)
    if not (np.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be a positive number of seconds")
    machine = checked_record_arguments(parser, args)
    robots = chosen(parser, args, "--robots", lambda: ROBOTS)

    results, bare = [], {}
    for robot in robots:
        for scenario in PAPER_SCENARIOS[robot]:
            key = f"{robot}/{scenario}"
            group = []
            for name in measured_planners():
                times, problems, rows, iterations = run(robot, scenario, name, args.duration)
                group.append({"robot": robot, "scenario": scenario, "planner": name, "tick": stats(times.sum(1)),
                              "kinematics": stats(times[:, 0]), "problem": stats(times[:, 1]),
                              "solver": stats(times[:, 2]), "collision_rows_mean": float(rows.mean()),
                              "iterations_mean": float(iterations.mean())})
                if name == "rnn":
                    bare[key] = bare_daqp(problems)
            daqp_tick = next(r for r in group if r["planner"] == "daqp")["tick"]["median"]
            for r in group:
                r["x_daqp_planner"] = r["tick"]["median"] / daqp_tick
                r["x_bare_daqp"] = r["tick"]["median"] / bare[key]["median"]
            results += group

    settings = {"duration_s": args.duration, "imports": args.imports}
    result = {"settings": settings, "ticks": results, "bare_daqp": bare}
    print_tables("planner", result, machine)

    rnn = next((r for r in results if r["robot"] == "baxter" and r["planner"] == "rnn"), None)
    if rnn is not None:  # Baxter measured
        ok = rnn["x_bare_daqp"] <= 2.0 and rnn["x_daqp_planner"] <= 0.5
        print(f"\nAim: Baxter RNN tick <= 2x the bare daqp solve of its QP and <= 0.5x the daqp planner tick: "
              f"{rnn['x_bare_daqp']:.2f}x and {rnn['x_daqp_planner']:.2f}x -> {'met' if ok else 'NOT met'}")
    if args.json is not None:
        data = record(args.json, "planner", result, machine)
        if args.readme is not None:
            write_readme(args.readme, data)


if __name__ == "__main__":
    main()
