"""What every planner returns, and the planner of eq. (11): kinematics -> composed QP -> a solver."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dualarm_env.robots import RobotSpec
from planners.contributors import EscapeVelocityLimit, TrackingTask
from planners.problem import ProblemSettings, QPProblem
from planners.recipes import planner_builder
from planners.solver_registry import make_solver
from planners.solvers import Solution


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

    @classmethod
    def of(cls, problem: QPProblem, solution: Solution) -> PlanResult:
        return cls(solution.qdot, solution.eq_dual_paper, solution.ineq_dual_by_id, solution.slack * problem.eq_scale,
                   solution.residual, solution.feasible, solution.iterations)


class Planner:
    """Base class: ``plan(q, x_d, xdot_d, dt)`` builds this tick's QP and hands it to ``solve``.

    A planner that ``keeps_limits`` returns a command inside eq. (10)'s box exactly, whatever its solver's
    tolerance: the solver's answer is clipped to the box, then the rows are checked at the clipped command
    (``info["row_violation"]``, unit rows, m/s; ``info["box"]`` is the box as (lb, ub)). With
    ``q_resolution`` (rad, one value or one per joint: how far the given q may be from the true one, e.g. a
    float32 observation's rounding) the box is the one that holds for every q within it, so that the true
    joint angles keep their limits too (eq. 10 evaluated at q - resolution for the lower bound and at
    q + resolution for the upper one: both bounds fall as q rises).
    """

    name = "planner"
    keeps_limits = True

    def __init__(self, robot: RobotSpec, settings: ProblemSettings | None = None, extra=(), world=None):
        self.robot = robot
        self.settings = settings or ProblemSettings.of(robot)
        self.world = world  # a whole-body env's CollisionWorld: its rows join the QP (recipes.planner_builder)
        self.builder = planner_builder(robot, self.settings, extra, world)
        self.tracking = self.builder.get(TrackingTask)
        self.last_problem: QPProblem | None = None

    def reset(self):
        """Forget any warm start (call at the start of an episode)."""

    def plan(self, q, x_d, xdot_d, dt: float, q_resolution=0.0) -> PlanResult:
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        resolution = np.broadcast_to(np.asarray(q_resolution, dtype=float), (self.robot.n,))
        if not (np.all(np.isfinite(resolution)) and np.all(resolution >= 0)):
            raise ValueError(f"q_resolution must be >= 0 rad (one value or one per joint), got {q_resolution!r}")
        q = np.asarray(q, dtype=float)
        state = self.robot.kinematics.state(q)
        self.tracking.set_target(x_d, xdot_d)
        self.last_problem = self.builder.build(state, dt)
        result = self.solve(self.last_problem)
        return self._within_box(result, q, resolution) if self.keeps_limits else result

    def _within_box(self, result: PlanResult, q, resolution) -> PlanResult:
        """``result`` with its command clipped to the box (class docstring), the rows checked after it."""
        problem = self.last_problem
        lb, ub = problem.lb.copy(), problem.ub.copy()
        if np.any(resolution > 0):
            escape = self.builder.get(EscapeVelocityLimit)
            low, _ = escape.bounds(q - resolution)
            _, high = escape.bounds(q + resolution)
            lb, ub = np.maximum(lb, low), np.minimum(ub, high)
            empty = lb > ub  # a joint range narrower than the resolution: the box at q itself
            lb[empty], ub[empty] = problem.lb[empty], problem.ub[empty]
        result.qdot = np.clip(result.qdot, lb, ub)
        _, result.info["row_violation"] = problem.residuals(result.qdot)
        result.info["box"] = (lb, ub)
        return result

    def solve(self, problem: QPProblem) -> PlanResult:
        raise NotImplementedError


class QPPlanner(Planner):
    """Eq. (11) solved each tick by ``solver`` (a registered name, a qpsolvers backend or a Solver);
    ``extra`` contributors (e.g. a SecondaryObjective) join the paper's; ``solver_options`` go to the
    solver. The previous tick's Solution warm-starts the next."""

    def __init__(self, robot: RobotSpec, solver="rnn", settings: ProblemSettings | None = None, extra=(),
                 world=None, **solver_options):
        super().__init__(robot, settings, extra, world)
        self.solver = make_solver(solver, self.settings, **solver_options)
        self.name = solver if isinstance(solver, str) else self.solver.name
        self._warm: Solution | None = None

    @property
    def keeps_limits(self) -> bool:
        """False for a solver that adds feedback noise (the RNN's ``velocity_noise``, Section III-A-4): its
        output models the noisy joint velocity itself, reported as it is."""
        return getattr(self.solver, "velocity_noise", 0.0) == 0.0

    def reset(self):
        self._warm = None
        self.solver.reset()

    def solve(self, problem: QPProblem) -> PlanResult:
        self._warm = self.solver.solve(problem, self._warm)
        return PlanResult.of(problem, self._warm)
