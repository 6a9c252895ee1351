"""Exact reference: the same QP (eq. 11, with the tracking slack) solved each tick through qpsolvers."""

from __future__ import annotations

import numpy as np
from qpsolvers import Problem, solve_problem

from planners.base import Planner, PlanResult, kkt_residual
from planners.problem import QPProblem

SOLVERS = ("daqp", "quadprog")
COLLISION_PENALTY = 1e4  # per m/s of collision-row violation, far above the tracking penalty
SLACK_REGULARISATION = 1e-6  # daqp needs a strictly convex objective (1e-9 made it fail)


class QPPlanner(Planner):
    """What a user would pick instead of the RNN: an active-set solve (daqp default) every tick.

    If even the limits and collision rows cannot all hold (the arms already closer than D and too fast
    to separate at once), the collision rows get a much heavier slack too and the result is flagged
    ``feasible=False``; it never raises mid-run.
    """

    name = "qp"

    def __init__(self, robot, settings=None, solver: str = "daqp"):
        super().__init__(robot, settings)
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        self.solver = solver
        self.name = "qp" if solver == "daqp" else f"qp-{solver}"

    def solve(self, problem: QPProblem, dt: float) -> PlanResult:
        sol, feasible = self._solve(problem, collision_slack=False), True
        if sol is None:
            sol, feasible = self._solve(problem, collision_slack=True), False
        n, me, p = problem.n, problem.J.shape[0], problem.G.shape[0]
        if sol is None:  # the solver failed on an always-feasible QP: hold still inside the bounds
            return PlanResult(np.clip(np.zeros(n), problem.lb, problem.ub), np.zeros(me),
                              np.zeros(problem.distances.size), np.zeros(me), np.inf, feasible=False)
        qdot = np.clip(sol.x[:n], problem.lb, problem.ub)
        lambda1 = -sol.y[:me]
        lambda2_rows = sol.z[:p] if p else np.zeros(0)
        slack = sol.x[n : n + me] - sol.x[n + me : n + 2 * me]
        return PlanResult(
            qdot=qdot,
            lambda1=lambda1 / problem.eq_scale,
            lambda2=self._pair_duals(problem, lambda2_rows),
            slack=slack * problem.eq_scale,
            residual=kkt_residual(problem, qdot, lambda1, lambda2_rows),
            feasible=feasible,
        )

    def _solve(self, problem: QPProblem, collision_slack: bool):
        """Variables [qdot; s+; s-] (J qdot + s+ - s- = b, s+- >= 0, cost L (s+ + s-)), and with
        ``collision_slack`` also t >= 0 relaxing G qdot - t <= h at cost COLLISION_PENALTY t."""
        n, me, p = problem.n, problem.J.shape[0], problem.G.shape[0]
        extra = p if collision_slack else 0
        size = n + 2 * me + extra
        L = problem.tracking_penalty
        P = np.diag(np.concatenate([np.ones(n), np.full(size - n, SLACK_REGULARISATION)]))
        c = np.concatenate([np.zeros(n), np.full(2 * me, L), np.full(extra, COLLISION_PENALTY)])
        A = np.hstack([problem.J, np.eye(me), -np.eye(me), np.zeros((me, extra))])
        G = np.hstack([problem.G, np.zeros((p, 2 * me)), -np.eye(p)[:, :extra]])
        lb = np.concatenate([problem.lb, np.zeros(size - n)])
        ub = np.concatenate([problem.ub, np.full(size - n, np.inf)])
        sol = solve_problem(Problem(P, c, G, problem.h, A, problem.b, lb, ub), solver=self.solver)
        return sol if sol.found else None
