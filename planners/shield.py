"""The safety shield: the nearest joint velocity to a proposed one that keeps the paper's constraints.

    min 1/2 ||qdot - a||^2   s.t.   qdot_r^- <= qdot <= qdot_r^+ (eq. 10),   J_ob qdot <= K D_dis (eq. 7)

It runs at every physics step inside an RL step, so its guarantee holds in discrete time: with step dt,
the sampled d_{k+1} - D ~ (1 - K dt)(d_k - D) and q_{k+1} - q^+ <= (1 - alpha dt)(q_k - q^+), which
stay safe when K dt <= 1 and alpha dt <= 1. K is therefore capped at 1/dt (DESIGN.md).

The collision rows span the paper's key points plus ``RobotSpec.coverage_key_points`` (links the paper
leaves uncovered, such as Baxter's upper arms), so every link that can touch the other arm is enveloped.

Backends: ``"rnn"`` runs eq. (14) on this projection (warm-started from the previous physics step) until
its KKT residual is below ``tol`` or ``max_steps``; ``"qp"`` solves it exactly with daqp. Whatever the
backend, what leaves ``filter`` satisfies every bound and collision row it was given (to 1e-9): an RNN
output that does not is replaced by the exact projection (counted in ``fallbacks``). If no velocity
satisfies all rows (the arms already inside D and unable to separate at the required rate), the
minimal-violation velocity is returned with ``feasible=False``.
"""

from __future__ import annotations

import numpy as np
from qpsolvers import Problem, solve_problem

from dualarm_env.robots import RobotSpec
from planners.problem import ProblemSettings, SafetyRows, safety_rows
from planners.qp import COLLISION_PENALTY
from planners.rnn import _integrate

BACKENDS = ("rnn", "qp")
FEASIBILITY_TOL = 1e-9


class Shield:
    """Filter joint velocities through the paper's safety constraints (see module docstring)."""

    def __init__(self, robot: RobotSpec, backend: str = "rnn", settings: ProblemSettings | None = None,
                 dt: float | None = None, tol: float = 1e-6, max_steps: int = 3000, r_scale: float = 1.5):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.robot, self.backend = robot.shield_robot, backend  # the paper's key points + coverage
        self.settings = settings or ProblemSettings(robot.planner)
        self.dt, self.tol, self.max_steps, self.r_scale = dt, tol, max_steps, r_scale
        self.fallbacks = 0
        self.infeasible = 0
        self.calls = 0
        self._l2 = np.zeros(len(self.robot.key_points[0]) * len(self.robot.key_points[1]))
        self._qdot = np.zeros(robot.n)

    def reset(self, env=None):
        """Forget the warm start; ``env`` (a DualArmEnv) fixes the physics step if not given."""
        if env is not None and self.dt is None:
            self.dt = env.physics_dt
        self._l2[:] = 0.0
        self._qdot[:] = 0.0

    @property
    def K(self) -> float:
        K = self.settings.params.K
        return K if self.dt is None else min(K, 1.0 / self.dt)

    def rows(self, q) -> SafetyRows:
        return safety_rows(self.robot, self.robot.kinematics.state(q), self.settings, K=self.K)

    def filter(self, env, qdot_nominal):
        """Safe velocity for the env's current state; returns (qdot_safe, info) (called by DualArmEnv)."""
        if self.dt is None:
            self.dt = env.physics_dt
        return self.project(env.q, qdot_nominal, env.qdot_max)

    def project(self, q, a, qdot_max=None):
        """The constrained nearest velocity to ``a`` at configuration ``q``."""
        self.calls += 1
        a = np.asarray(a, dtype=float)
        rows = self.rows(q)
        fallback, feasible = False, True
        if rows.G.shape[0] == 0:  # no collision row can bind: the projection is a clip to the box
            qdot, iterations = np.clip(a, rows.lb, rows.ub), 0
        elif self.backend == "rnn":
            qdot, iterations = self._rnn(rows, a)
            if not _satisfies(rows, qdot):
                fallback = True
                self.fallbacks += 1
                qdot, feasible = _exact(rows, a)
        else:
            qdot, feasible = _exact(rows, a)
            iterations = 0
        if not feasible:
            self.infeasible += 1
        scale = np.ones_like(a) if qdot_max is None else qdot_max
        correction = float(np.linalg.norm((qdot - a) / scale))
        return qdot, {
            "qdot_safe": qdot,
            "correction": correction,
            "active": correction > 1e-6,
            "feasible": feasible,
            "fallback": fallback,
            "iterations": iterations,
        }

    def _rnn(self, rows: SafetyRows, a):
        flat = rows.pair_index
        l2 = self._l2[flat] * rows.scale
        p = rows.G.shape[0]
        r = self.r_scale / max(p, 1)
        # aim 2 tol inside the rows: a residual of tol then still meets the true rows
        qdot, _, l2, done = _integrate(np.clip(self._qdot, rows.lb, rows.ub), np.zeros(0), l2, a,
                                       np.zeros((0, a.size)), np.zeros(0), rows.G, rows.h - 2 * self.tol, rows.lb, rows.ub,
                                       r, 1.0, self.max_steps, self.tol, 10, np.zeros((0, a.size)))
        qdot = np.clip(qdot, rows.lb, rows.ub)
        self._l2[:] = 0.0
        self._l2[flat] = l2 / rows.scale
        self._qdot = qdot
        return qdot, done


def _satisfies(rows: SafetyRows, qdot) -> bool:
    inside = np.all(qdot >= rows.lb - FEASIBILITY_TOL) and np.all(qdot <= rows.ub + FEASIBILITY_TOL)
    return bool(inside and np.all(rows.G @ qdot <= rows.h + FEASIBILITY_TOL))


def _exact(rows: SafetyRows, a):
    """Exact projection with daqp; if infeasible, the least-violating velocity (heavy collision slack)."""
    n, p = a.size, rows.G.shape[0]
    if p == 0:
        return np.clip(a, rows.lb, rows.ub), True
    sol = solve_problem(Problem(np.eye(n), -a, rows.G, rows.h, None, None, rows.lb, rows.ub), solver="daqp")
    if sol.found:
        qdot = np.clip(sol.x, rows.lb, rows.ub)
        if _satisfies(rows, qdot):
            return qdot, True
    P = np.diag(np.concatenate([np.ones(n), np.full(p, 1e-6)]))
    c = np.concatenate([-a, np.full(p, COLLISION_PENALTY)])
    G = np.hstack([rows.G, -np.eye(p)])
    lb = np.concatenate([rows.lb, np.zeros(p)])
    ub = np.concatenate([rows.ub, np.full(p, np.inf)])
    sol = solve_problem(Problem(P, c, G, rows.h, None, None, lb, ub), solver="daqp")
    if not sol.found:  # should not happen (always feasible); stop inside the bounds
        return np.clip(np.zeros(n), rows.lb, rows.ub), False
    return np.clip(sol.x[:n], rows.lb, rows.ub), False
