"""Planners for dual-arm robots, independent of gymnasium: the paper's QP (eq. 11) composed from
contributors, solved by its RNN (eq. 14) or an exact solver (daqp, any qpsolvers backend), the
pseudo-inverse (JMPI) baseline, and the safety shield; solvers and planners resolve through one registry."""

from planners.base import Planner, PlanResult, QPPlanner
from planners.contributors import (
    CollisionLimit,
    Contributor,
    EscapeVelocityLimit,
    NearestVelocity,
    SecondaryObjective,
    TrackingTask,
)
from planners.jmpi import JMPIPlanner
from planners.problem import ProblemBuilder, ProblemSettings, QPProblem, build_problem, planner_builder
from planners.registry import (
    PLANNERS,
    SOLVERS,
    make_planner,
    make_solver,
    planner_names,
    register_planner,
    register_solver,
    solver_names,
)
from planners.rnn import RNNSolver
from planners.solvers import DaqpSolver, ExactSolver, QpsolversSolver, Solution, Solver


def __getattr__(name):
    if name == "ExpertPolicy":  # lazy: keeps `import planners` light
        from planners.policy import ExpertPolicy

        return ExpertPolicy
    if name == "Shield":
        from planners.shield import Shield

        return Shield
    raise AttributeError(name)


__all__ = [
    "PLANNERS",
    "SOLVERS",
    "CollisionLimit",
    "Contributor",
    "DaqpSolver",
    "EscapeVelocityLimit",
    "ExactSolver",
    "ExpertPolicy",
    "JMPIPlanner",
    "NearestVelocity",
    "PlanResult",
    "Planner",
    "ProblemBuilder",
    "ProblemSettings",
    "QPPlanner",
    "QPProblem",
    "QpsolversSolver",
    "RNNSolver",
    "SecondaryObjective",
    "Shield",
    "Solution",
    "Solver",
    "TrackingTask",
    "build_problem",
    "make_planner",
    "make_solver",
    "planner_builder",
    "planner_names",
    "register_planner",
    "register_solver",
    "solver_names",
]
