"""Planners for dual-arm robots, independent of gymnasium: the paper's RNN (eq. 14), an exact QP
reference (eq. 11 through qpsolvers) and the pseudo-inverse (JMPI) baseline."""

from planners.base import Planner, PlanResult
from planners.jmpi import JMPIPlanner
from planners.problem import ProblemSettings, QPProblem, build_problem
from planners.qp import QPPlanner
from planners.rnn import RNNPlanner

PLANNERS = ("rnn", "qp", "jmpi")


def __getattr__(name):
    if name == "ExpertPolicy":  # lazy: planners.policy imports make_planner from here
        from planners.policy import ExpertPolicy

        return ExpertPolicy
    if name == "Shield":
        from planners.shield import Shield

        return Shield
    raise AttributeError(name)


def make_planner(name: str, robot, settings: ProblemSettings | None = None, velocity_noise: float = 0.0) -> Planner:
    """A planner by name (``PLANNERS``) for a RobotSpec. ``velocity_noise`` applies to the RNN only."""
    if name == "rnn":
        return RNNPlanner(robot, settings, velocity_noise=velocity_noise)
    if name == "qp":
        return QPPlanner(robot, settings)
    if name == "jmpi":
        return JMPIPlanner(robot, settings)
    raise ValueError(f"planner must be one of {PLANNERS}, got {name!r}")


__all__ = [
    "PLANNERS",
    "ExpertPolicy",
    "JMPIPlanner",
    "PlanResult",
    "Planner",
    "ProblemSettings",
    "QPPlanner",
    "QPProblem",
    "RNNPlanner",
    "Shield",
    "build_problem",
    "make_planner",
]
