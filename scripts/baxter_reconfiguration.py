"""The least departure found so far for Baxter's circles: one scheduled reconfiguration between two
branches of the continuation search, followed by the paper's QP with a self-motion preference.

    python scripts/baxter_reconfiguration.py [--samples 4] [--gain 20] [--until 16] [--seed 2]

1. Branch A: configurations sampled at t = 0 (paper reading: the left hand tracks x_1d), each searched
   forward (scripts/baxter_continuation.py); the path that gets furthest is kept.
2. Branch B: configurations sampled at t = 3 pi, searched back and forward; the path reaching back
   earliest is kept. A ends before B's end, B starts after A's start: the overlap is the switch window.
3. The exact-QP planner (eq. 11, D and the paper's limits hard, tracking relaxed by its penalised slack)
   with the secondary objective -(gain (q_path(t) - q))^T qdot: the path is A's until B begins, then B's.
   Tracking is exact wherever the followed path is; during the switch it gives way (reported per second).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from baxter_continuation import Search

from planners import QPPlanner, SecondaryObjective


def best_path(search: Search, t: float, samples: int, until: float, earliest: bool):
    """One path [(t, q), ...] per sample at t; the one reaching back earliest (or forward furthest)."""
    best = None
    for _ in range(samples):
        q = search.sample(t)
        _, _, back = search.reach(q, t, -1, 0.0) if t > 0 else (t, None, [(t, q)])
        _, _, forward = search.reach(q, t, +1, until)
        path = back[::-1] + forward[1:]
        score = path[0][0] if earliest else -path[-1][0]
        print(f"  sample at t = {t:.2f}: covers [{path[0][0]:.2f}, {path[-1][0]:.2f}] s", flush=True)
        if best is None or score < best[0]:
            best = (score, np.array([np.r_[s, z] for s, z in path]))
    return best[1]


def follow(robot, target, paths, switch: float, gain: float, until: float, dt: float = 1e-3):
    """Run the QP planner along the targets, preferring path A before ``switch`` and path B after."""
    clock = [0.0]

    def toward_path(state):
        P = paths[0] if clock[0] < switch else paths[1]
        t = min(max(clock[0], P[0, 0]), P[-1, 0])
        q_path = np.array([np.interp(t, P[:, 0], P[:, 1 + j]) for j in range(robot.n)])
        return gain * (q_path - state.q)

    planner = QPPlanner(robot, "qp", extra=[SecondaryObjective(toward_path, 1.0)])
    lo, hi, _ = robot.limits
    q, errors, distances, excess = paths[0][0, 1:].copy(), [], [], 0.0
    for i in range(round(until / dt)):
        t = clock[0] = i * dt
        x, x_next = target(t), target(t + dt)
        q = q + planner.plan(q, x, (x_next - x) / dt, dt).qdot * dt
        state = robot.kinematics.state(q)
        errors.append(np.linalg.norm(state.ee - x_next, axis=1))
        distances.append(state.pair_distances().min())
        excess = max(excess, np.max(q - hi), np.max(lo - q))
    return np.array(errors), np.array(distances), excess


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=4, help="configurations sampled per branch")
    p.add_argument("--gain", type=float, default=20.0, help="1/s: pull toward the followed path")
    p.add_argument("--until", type=float, default=16.0, help="run length (s)")
    p.add_argument("--seed", type=int, default=2)
    a = p.parse_args(argv)
    if a.samples < 1 or a.gain <= 0 or a.until <= 0:
        p.error("--samples, --gain and --until must be positive")
    search = Search("paper", step=0.1, branches=6, tries=3, seed=a.seed)
    print("branch A (from t = 0):")
    A = best_path(search, 0.0, a.samples, a.until, earliest=False)
    print("branch B (from t = 3 pi):")
    B = best_path(search, 3 * np.pi, a.samples, a.until, earliest=True)
    switch = B[0, 0]
    print(f"A covers [0, {A[-1, 0]:.2f}] s, B [{B[0, 0]:.2f}, {B[-1, 0]:.2f}] s; switch at {switch:.2f} s")
    errors, distances, excess = follow(search.robot, search.target, (A, B), switch, a.gain, a.until)
    t = np.arange(1, len(errors) + 1) * 1e-3
    per_second = " ".join(f"{errors[(t > s - 1) & (t <= s)].max():.3f}" for s in range(1, int(a.until) + 1))
    print(f"max hand error per second (m): {per_second}")
    print(f"max error before the switch {errors[t < switch].max():.2e} m; "
          f"min key-point distance {distances.min():.4f} m (D = {search.D}); limit excess {excess:.1e} rad")


if __name__ == "__main__":
    main()
