"""The pseudo-inverse baseline of the paper's comparison (Section III-A-3, Fig. 6).

    qdot = J^+ xdot_r + (I - J^+ J) gamma,     xdot_r = xdot_d + k |e|^rho sgn(e)

with collision avoidance in the null space: gamma = gain * sum over key-point pairs closer than
``influence`` (default D + 0.1 m) of (influence - d_kl) / (influence - D) * grad_q d_kl, pushing close pairs
apart. No joint angle or velocity limit is handled: that is the point of the comparison. It reads the
same composed problem as the QP planners (unscreened, so row i is key-point pair i).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planners.base import Planner, PlanResult
from planners.problem import ProblemSettings, QPProblem


class JMPIPlanner(Planner):
    name = "jmpi"
    keeps_limits = False  # the comparison's point: no joint limit is handled

    def __init__(self, robot, settings: ProblemSettings | None = None, gain: float = 5.0, influence: float | None = None):
        settings = replace(settings or ProblemSettings.of(robot), screen=False)
        super().__init__(robot, settings)
        if not (np.isfinite(gain) and gain >= 0):
            raise ValueError(f"gain must be >= 0, got {gain!r}")
        self.gain = gain
        self.influence = influence if influence is not None else robot.safety_distance + 0.1
        if not self.influence > robot.safety_distance:
            raise ValueError(f"influence must exceed the safety distance {robot.safety_distance}, got {self.influence!r}")

    def solve(self, problem: QPProblem) -> PlanResult:
        J = problem.J * problem.eq_scale[:, None]
        rhs = problem.b * problem.eq_scale
        J_pinv = np.linalg.pinv(J)
        d = problem.distances.ravel()
        close = d < self.influence
        # unit rows of J_ob are -grad d (up to their scale): gradient ascent on the distances of close pairs
        weights = (self.influence - d[close]) / (self.influence - self.robot.safety_distance)
        gamma = -self.gain * (weights @ problem.G[close]) if close.any() else np.zeros(problem.n)
        qdot = J_pinv @ rhs + (np.eye(problem.n) - J_pinv @ J) @ gamma
        return PlanResult(qdot=qdot, lambda1=np.zeros(J.shape[0]), lambda2=np.zeros(d.size),
                          slack=rhs - J @ qdot, residual=0.0)
