"""The two QPs of this library as recipes of contributors (contributors.py) composed by a ProblemBuilder.

- the paper's planner, eq. (11): ``NearestVelocity()`` (the minimum-norm objective 11a) + ``TrackingTask``
  (eq. 3) + ``EscapeVelocityLimit`` (eq. 10) + ``CollisionLimit`` over the paper's key points (eq. 7);
- the shield's projection: ``NearestVelocity(a)`` + ``EscapeVelocityLimit`` + ``MotorLimit`` (dynamic
  mode only) + ``CollisionLimit`` over the robot's whole envelope (``RobotSpec.enveloped``), plus the
  whole-body rows (``BodyCollisionLimit``) and any extra contributors.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.robots import RobotSpec
from planners.contributors import (
    BodyCollisionLimit,
    CollisionLimit,
    CompiledBounds,
    EscapeVelocityLimit,
    MotorLimit,
    NearestVelocity,
    TrackingTask,
)
from planners.problem import ProblemBuilder, ProblemSettings, QPProblem


def _body(world, p, settings, clearance=None, max_gain=np.inf):
    """The whole-body rows (``BodyCollisionLimit``) of a world with pairs, else none."""
    if world is None or world.empty:
        return []
    return [BodyCollisionLimit(world, p.K, settings.screen, clearance, max_gain)]


def planner_builder(robot: RobotSpec, settings: ProblemSettings | None = None, extra=(), world=None) -> ProblemBuilder:
    """Eq. (11): the minimum-norm objective, tracking (eq. 3), escape velocities (eq. 10) and the
    collision rows of the paper's key points (eq. 7), plus, with a ``world`` (a whole-body env's
    ``CollisionWorld``), the rows that keep the arms off the fixed links, their own links and the obstacles,
    plus any ``extra`` contributors."""
    settings = settings or ProblemSettings.of(robot)
    p = settings.params
    parts = [NearestVelocity(robot.n), TrackingTask(robot, p.k, p.rho), EscapeVelocityLimit(robot, p.alpha),
             CollisionLimit(robot, p.K, settings.collision_metric, settings.screen), *_body(world, p, settings),
             *extra]
    return ProblemBuilder(robot.n, parts, settings.tracking_penalty)


def build_problem(robot: RobotSpec, state, x_d, xdot_d, settings: ProblemSettings, dt: float = 1e-3) -> QPProblem:
    """Eq. (11) at one kinematic state for references x_d, xdot_d of shape (2, m) (a fresh builder:
    convenient, not fast; planners keep theirs)."""
    builder = planner_builder(robot, settings)
    builder.get(TrackingTask).set_target(x_d, xdot_d)
    return builder.build(state, dt).copy()


def shield_builder(robot: RobotSpec, settings: ProblemSettings, motor_acceleration, extra=(),
                   world=None, mode=None) -> ProblemBuilder:
    """The shield's projection QP (shield.py): the nearest velocity to an action (``NearestVelocity``'s
    target) within eq. (10)'s bounds, the motors' one-step reach (``MotorLimit``, ``motor_acceleration``
    rad/s^2 per joint; engaged in dynamic mode only) and eq. (7)'s rows over ``robot.enveloped``, plus
    any ``extra`` contributors; with a ``world``, the whole-body rows as the planner's. ``mode`` (a
    ``shield.ShieldMode``; None: the paper's values) gives the bounds, gains, clearances and gain cap the
    contributors are made with. The Shield finds its parts with ``builder.get``."""
    p = settings.params
    if mode is None:
        limit, collision, body = EscapeVelocityLimit(robot, p.alpha), {}, {}
    else:
        limit = EscapeVelocityLimit(robot, mode.alpha, (mode.q_lower, mode.q_upper))
        collision = {"clearance": mode.clearance, "max_gain": mode.max_gain}
        body = {"clearance": mode.body_clearance, "max_gain": mode.max_gain}
    motor = MotorLimit(robot, motor_acceleration, engaged=mode is not None and mode.name == "dynamic")
    parts = [NearestVelocity(robot.n), limit, motor,
             CollisionLimit(robot.enveloped, p.K, settings.collision_metric, settings.screen, **collision),
             *_body(world, p, settings, **body), *extra]
    return ProblemBuilder(robot.n, parts, settings.tracking_penalty)


def is_shield_recipe(builder: ProblemBuilder, body: bool = False) -> bool:
    """Whether every part of ``builder`` has a compiled path, so that the shield runs it in one compiled call:
    the nearest-velocity objective, eq. (7)'s rows, bounds with kernels (``CompiledBounds``: eq. 10's, the
    motors' reach, any extra) and, with ``body``, the whole-body rows (the batched shield compiles both)."""
    kinds = [type(c) for c in builder.contributors]
    rows = [BodyCollisionLimit] if body else []
    if kinds.count(NearestVelocity) != 1 or kinds.count(CollisionLimit) != 1 or kinds.count(BodyCollisionLimit) > 1:
        return False
    return all(kind in (NearestVelocity, CollisionLimit, *rows) or (issubclass(kind, CompiledBounds)
               and kind.kernel is not None) for kind in kinds)
