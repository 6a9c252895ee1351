"""The registry of planners: ``make_planner(name, robot)`` for name in ``planner_names()``, the
registered planners (the paper's RNN, the exact QP, JMPI) and every registered solver as a QP planner."""

from __future__ import annotations

from collections.abc import Callable

from planners.base import QPPlanner
from planners.jmpi import JMPIPlanner
from planners.solver_registry import SOLVERS, is_registered_solver, qpsolvers_names

PLANNERS: dict[str, Callable] = {}  # name -> factory(robot, settings, **options) -> Planner


def register_planner(name: str, factory, overwrite: bool = False):
    """Make ``name`` a planner: ``factory(robot, settings, **options) -> Planner``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if name in PLANNERS and not overwrite:
        raise ValueError(f"planner {name!r} is already registered (pass overwrite=True to replace it)")
    PLANNERS[name] = factory


def planner_names() -> tuple[str, ...]:
    """Registered planners, then every registered solver as a QP planner (each once: no aliases)."""
    return tuple(PLANNERS) + tuple(s for s in SOLVERS if s not in PLANNERS)


def is_planner(name) -> bool:
    """``name`` makes a planner: a registered planner, a solver (or solver alias), a qpsolvers backend."""
    return isinstance(name, str) and (name in PLANNERS or is_registered_solver(name) or name in qpsolvers_names())


def make_planner(name: str, robot, settings=None, world=None, **options):
    """A planner by name (``planner_names()``, a solver alias, a qpsolvers backend) for a RobotSpec;
    options go to its solver. ``world``: a whole-body env's ``CollisionWorld``, whose rows the QP planners
    add (a factory registered without a ``world`` argument gets it only when it is given)."""
    if world is not None:
        options["world"] = world
    if name in PLANNERS:
        return PLANNERS[name](robot, settings, **options)
    if is_planner(name):
        return QPPlanner(robot, name, settings, **options)
    raise ValueError(f"planner must be one of {planner_names()}, got {name!r}")


def _qp_planner(solver):
    def factory(robot, settings=None, **options):
        return QPPlanner(robot, solver, settings, **options)

    return factory


register_planner("rnn", _qp_planner("rnn"))
register_planner("qp", _qp_planner("qp"))
register_planner("jmpi", lambda robot, settings=None, world=None, **options: JMPIPlanner(robot, settings, **options))
