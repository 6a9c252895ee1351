"""Per-tick cost of every planner along the paper's scenarios, at 1 kHz, side by side.

Each planner (RNN, QP with daqp, QP with quadprog, JMPI) drives the env through each paper scenario
(modular: regulation, tracking; baxter: circles) as ``evaluate/scenarios.py`` does (kinematic mode,
control_dt = physics_dt = 1 ms), and every tick ``Planner.plan`` is timed in its three parts:
kinematics ``kinematics.state(q)``, problem building ``build_problem`` and the solver ``planner.solve``.
Times are microseconds, median and p95 over the run; "x daqp" is the median tick over daqp's.

Then the daqp QPs of the run are solved again three ways to show where the QP time goes:
``QPPlanner.solve`` (QP assembly + qpsolvers + KKT residual), ``qpsolvers.solve_problem`` alone, and
the raw ``daqp.solve`` call on the same stacked arrays (what qpsolvers calls underneath).

The target: the RNN tick (kinematics + problem + solver) below 1 ms for Baxter.

    python benchmarks/planner_speed.py [--duration S] [--json PATH]    (~1.5 min at the paper's durations)
"""

from __future__ import annotations

import argparse
import json
import time
from ctypes import c_int
from unittest import mock

import daqp
import numpy as np
from _util import cell, quiet, stats
from qpsolvers import solve_problem

with quiet():  # pybullet's import banner
    import planners.qp
    from dualarm_env import DualArmEnv, get_robot
    from evaluate.paper import BAXTER_DURATION
    from planners import build_problem, make_planner
    from planners.qp import QPPlanner

DT = 1e-3
SCENARIOS = (("modular", "regulation"), ("modular", "tracking"), ("baxter", "circles"))
PLANNERS = ("rnn", "qp-daqp", "qp-quadprog", "jmpi")
TARGET_US = 1000.0


def make(name, spec):
    return QPPlanner(spec, solver=name[3:]) if name.startswith("qp-") else make_planner(name, spec)


def run(robot, scenario, name, duration):
    """Drive one scenario; returns per-tick times (ticks, 3) in s, the problems, rows and iterations."""
    spec = get_robot(robot)
    with quiet():
        env = DualArmEnv(robot=robot, task=scenario, mode="kinematic", control_dt=DT, physics_dt=DT,
                         terminate_on_violation=False)
    planner = make(name, spec)
    env.reset(seed=0)
    planner.plan(env.q, *env.reference(0.0), DT)  # warm-up (numba, imports), then start clean
    planner.reset()
    qdot_max = spec.limits[2]
    steps = round(duration / DT)
    times, problems, rows, iterations = np.empty((steps, 3)), [], np.empty(steps), np.empty(steps)
    for i in range(steps):
        x_d, xdot_d = env.reference(env.sim_time)
        t0 = time.perf_counter()
        state = spec.kinematics.state(env.q)
        t1 = time.perf_counter()
        problem = build_problem(spec, state, x_d, xdot_d, planner.settings)
        t2 = time.perf_counter()
        result = planner.solve(problem, DT)
        t3 = time.perf_counter()
        times[i] = (t1 - t0, t2 - t1, t3 - t2)
        problems.append(problem)
        rows[i], iterations[i] = problem.G.shape[0], result.iterations
        env.step(np.clip(result.qdot / qdot_max, -1.0, 1.0))
    env.close()
    return times, problems, rows, iterations


def daqp_overhead(spec, problems, count=2000):
    """Median/p95 of QPPlanner.solve, qpsolvers.solve_problem and raw daqp.solve on the same QPs."""
    planner = QPPlanner(spec, solver="daqp")
    real, captured, pairs = planners.qp.solve_problem, [], []
    with mock.patch.object(planners.qp, "solve_problem",
                           lambda prob, solver: (captured.append(prob), real(prob, solver=solver))[1]):
        for problem in problems[:: max(1, len(problems) // count)]:
            first = len(captured)
            planner.solve(problem, DT)
            pairs.append((problem, captured[first]))  # the first (hard-collision) QP of this tick
    full, wrapped, raw = [], [], []
    for problem, prob in pairs:
        H, f, G, h, A, b, lb, ub = prob.unpack_as_dense()  # stacked as qpsolvers' daqp interface does
        ms = lb.size
        Atot = np.vstack([G, A])
        bupper = np.concatenate([ub, h, b])
        blower = np.concatenate([lb, np.full(G.shape[0] + A.shape[0], -1e30)])
        sense = np.zeros(bupper.size, dtype=c_int)
        sense[ms + G.shape[0]:] = 5
        t0 = time.perf_counter()
        planner.solve(problem, DT)
        t1 = time.perf_counter()
        solve_problem(prob, solver="daqp")
        t2 = time.perf_counter()
        daqp.solve(H, f, Atot, bupper, blower, sense)
        t3 = time.perf_counter()
        full.append(t1 - t0)
        wrapped.append(t2 - t1)
        raw.append(t3 - t2)
    return {"QPPlanner.solve": stats(full), "qpsolvers.solve_problem": stats(wrapped), "daqp.solve": stats(raw)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, help="seconds of each scenario (default: the paper's, "
                        "10 s modular, 4 pi s Baxter)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args()

    results, overhead = [], {}
    for robot, scenario in SCENARIOS:
        for name in PLANNERS:
            duration = args.duration or (BAXTER_DURATION if robot == "baxter" else 10.0)
            times, problems, rows, iterations = run(robot, scenario, name, duration)
            results.append({"robot": robot, "scenario": scenario, "planner": name, "tick": stats(times.sum(1)),
                            "kinematics": stats(times[:, 0]), "problem": stats(times[:, 1]),
                            "solver": stats(times[:, 2]), "collision_rows_mean": float(rows.mean()),
                            "iterations_mean": float(iterations.mean()),
                            "over_target": float(np.mean(times.sum(1) > TARGET_US * 1e-6))})
            if name == "qp-daqp":
                overhead[f"{robot}/{scenario}"] = daqp_overhead(get_robot(robot), problems)
        base = results[-len(PLANNERS) + PLANNERS.index("qp-daqp")]["tick"]["median"]
        for r in results[-len(PLANNERS):]:
            r["x_daqp"] = r["tick"]["median"] / base

    span = f"{args.duration:g} s of" if args.duration else "the paper's duration of"
    print(f"Planner tick at 1 kHz over {span} each scenario (us; median / p95)\n")
    header = (f"{'robot/scenario':<20}{'planner':<13}{'tick':>14}{'kinematics':>13}{'problem':>13}{'solver':>15}"
              f"{'x daqp':>8}{'rows':>6}{'iters':>7}")
    print(header + "\n" + "-" * len(header))
    for r in results:
        parts = "".join(cell(r[k], w) for k, w in (("tick", 14), ("kinematics", 13), ("problem", 13), ("solver", 15)))
        print(f"{r['robot'] + '/' + r['scenario']:<20}{r['planner']:<13}{parts}{r['x_daqp']:>8.2f}"
              f"{r['collision_rows_mean']:>6.1f}{r['iterations_mean']:>7.0f}")
    print("\n(rows: mean collision rows kept after screening; iters: RNN substeps per tick)")

    print("\nWhere the daqp QP time goes (same QPs, us; median / p95)\n")
    names = ("QPPlanner.solve", "qpsolvers.solve_problem", "daqp.solve")
    header = f"{'robot/scenario':<20}" + "".join(f"{n:>26}" for n in names) + f"{'qpsolvers/raw':>15}"
    print(header + "\n" + "-" * len(header))
    for key, o in overhead.items():
        cells = "".join(f"{o[n]['median']:>18.1f} /{o[n]['p95']:>6.1f}" for n in names)
        ratio = o["qpsolvers.solve_problem"]["median"] / o["daqp.solve"]["median"]
        print(f"{key:<20}{cells}{ratio:>15.1f}")

    rnn = next(r for r in results if r["robot"] == "baxter" and r["planner"] == "rnn")
    tick, verdict = rnn["tick"], "PASS" if rnn["tick"]["p95"] < TARGET_US else "FAIL"
    print(f"\nTarget: Baxter RNN tick < {TARGET_US:.0f} us at 1 kHz: median {tick['median']:.0f} us, p95 "
          f"{tick['p95']:.0f} us, {rnn['over_target']:.2%} of ticks over -> {verdict} (p95 under target)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"duration_s": args.duration, "ticks": results, "daqp_overhead": overhead,
                       "target_us": TARGET_US, "baxter_rnn": rnn}, fh, indent=2)


if __name__ == "__main__":
    main()
