"""What every planner returns, and the shared tick: kinematics -> problem (eq. 11) -> solve."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dualarm_env.robots import RobotSpec
from planners.problem import ProblemSettings, QPProblem, build_problem


@dataclass
class PlanResult:
    """One control tick's joint-velocity command and what the solver knows about it.

    ``lambda1``/``lambda2`` are the duals of (11b)/(11d) in the paper's row scale (eq. 13);
    ``lambda2`` has one entry per key-point pair (zeros for screened-out pairs). ``slack`` is the
    tracking relaxation (m/s per task row, paper scale): nonzero only when tracking had to give way.
    ``residual`` is the KKT residual of the returned point for this tick's QP (the paper's Fig. 4c).
    """

    qdot: np.ndarray
    lambda1: np.ndarray
    lambda2: np.ndarray
    slack: np.ndarray
    residual: float
    feasible: bool = True
    iterations: int = 0
    info: dict = field(default_factory=dict)


def kkt_residual(problem: QPProblem, qdot, lambda1, lambda2_rows) -> float:
    """Natural residual ||xi - P(xi - F(xi))||_inf of the projection equation (19-22) in unit-row scale.

    lambda1 and lambda2_rows are in unit-row scale too; lambda1 lives in the box |lambda1| <= L of the
    exact tracking penalty (problem.py).
    """
    v = problem.J.T @ lambda1 - problem.G.T @ lambda2_rows
    r_primal = np.abs(qdot - np.clip(v, problem.lb, problem.ub))
    L = problem.tracking_penalty
    r_eq = np.abs(lambda1 - np.clip(lambda1 + problem.b - problem.J @ qdot, -L, L))
    g = problem.G @ qdot - problem.h
    r_ineq = np.abs(lambda2_rows - np.maximum(lambda2_rows + g, 0.0))
    return float(max(r_primal.max(initial=0.0), r_eq.max(initial=0.0), r_ineq.max(initial=0.0)))


class Planner:
    """Base class: ``plan(q, x_d, xdot_d, dt)`` builds this tick's QP and hands it to ``solve``."""

    name = "planner"

    def __init__(self, robot: RobotSpec, settings: ProblemSettings | None = None):
        self.robot = robot
        self.settings = settings or ProblemSettings(robot.planner)
        self.last_problem: QPProblem | None = None

    def reset(self):
        """Forget any warm start (call at the start of an episode)."""

    def plan(self, q, x_d, xdot_d, dt: float) -> PlanResult:
        state = self.robot.kinematics.state(q)
        self.last_problem = build_problem(self.robot, state, x_d, xdot_d, self.settings)
        return self.solve(self.last_problem, dt)

    def solve(self, problem: QPProblem, dt: float) -> PlanResult:
        raise NotImplementedError

    def _pair_duals(self, problem: QPProblem, rows):
        """Scatter unit-row duals of the kept collision rows into the paper's (a*b,) lambda2."""
        out = np.zeros(problem.distances.size)
        out[problem.pair_index] = rows / problem.ineq_scale
        return out
