"""Planners for dual-arm robots, independent of gymnasium: the paper's QP (eq. 11) composed from
contributors, solved by its RNN (eq. 14) or an exact solver (daqp, any qpsolvers backend), the
pseudo-inverse (JMPI) baseline, and the safety shield.

One level per module: ``parameters`` (the gains per robot), ``problem`` (the QP as data and its builder),
``contributors`` (its parts), ``compiled_bounds`` (bounds with compiled kernels), ``recipes`` (the planner's and the shield's QPs), ``solvers`` and ``rnn``
(the solvers), ``solver_registry`` and ``planner_registry`` (names), ``base`` and ``jmpi`` (planners),
``shield``, ``policy`` (a planner as an SB3 policy), ``attacks`` (actions that try to break a shield).
"""

from planners.base import Planner, PlanResult, QPPlanner
from planners.compiled_bounds import CompiledBounds
from planners.contributors import (
    BodyCollisionLimit,
    CollisionLimit,
    Contributor,
    EscapeVelocityLimit,
    MotorLimit,
    NearestVelocity,
    SecondaryObjective,
    TrackingTask,
)
from planners.jmpi import JMPIPlanner
from planners.parameters import (
    DynamicSettings,
    PlannerParameters,
    RobotParameters,
    parameters_of,
    register_robot_parameters,
)
from planners.planner_registry import PLANNERS, make_planner, planner_names, register_planner
from planners.policy import ExpertPolicy
from planners.problem import ProblemBuilder, ProblemSettings, QPProblem
from planners.recipes import build_problem, planner_builder, shield_builder
from planners.rnn import RNNSolver
from planners.shield import Shield
from planners.solver_registry import (
    SOLVER_ALIASES,
    SOLVERS,
    make_solver,
    register_solver,
    register_solver_alias,
    solver_names,
)
from planners.solvers import DaqpSolver, ExactSolver, QpsolversSolver, Solution, Solver

__all__ = [
    "PLANNERS",
    "SOLVERS",
    "SOLVER_ALIASES",
    "BodyCollisionLimit",
    "CollisionLimit",
    "CompiledBounds",
    "Contributor",
    "DaqpSolver",
    "DynamicSettings",
    "EscapeVelocityLimit",
    "ExactSolver",
    "ExpertPolicy",
    "JMPIPlanner",
    "MotorLimit",
    "NearestVelocity",
    "PlanResult",
    "Planner",
    "PlannerParameters",
    "ProblemBuilder",
    "ProblemSettings",
    "QPPlanner",
    "QPProblem",
    "QpsolversSolver",
    "RNNSolver",
    "RobotParameters",
    "SecondaryObjective",
    "Shield",
    "Solution",
    "Solver",
    "TrackingTask",
    "build_problem",
    "make_planner",
    "make_solver",
    "parameters_of",
    "planner_builder",
    "planner_names",
    "register_planner",
    "register_robot_parameters",
    "register_solver",
    "register_solver_alias",
    "shield_builder",
    "solver_names",
]
