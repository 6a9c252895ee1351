"""Reference trajectories x_d(t), xdot_d(t) for both end effectors: the paper's and randomised ones.

Every reference here is a (possibly degenerate) ellipse per arm, x(t) = c + a cos(w t) + b sin(w t):
a fixed point is a = b = 0. Coordinates are in the robot's task space (``RobotSpec.task_axes``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm_env.robots.spec import RobotSpec


@dataclass(frozen=True)
class Ellipse:
    """x(t) = centre + a cos(omega t) + b sin(omega t) in task space."""

    centre: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega: float

    def __call__(self, t: float):
        c, s = np.cos(self.omega * t), np.sin(self.omega * t)
        return self.centre + self.a * c + self.b * s, self.omega * (self.b * c - self.a * s)


@dataclass(frozen=True)
class DualReference:
    """The references of both arms: ``reference(t) -> (x_d, xdot_d)``, each of shape (2, m)."""

    arms: tuple[Ellipse, Ellipse]

    def __call__(self, t: float):
        (x1, v1), (x2, v2) = self.arms[0](t), self.arms[1](t)
        return np.stack([x1, x2]), np.stack([v1, v2])


def fixed_point(x) -> Ellipse:
    x = np.asarray(x, dtype=float)
    return Ellipse(x, np.zeros_like(x), np.zeros_like(x), 0.0)


def _ellipse(centre, a, b, omega) -> Ellipse:
    return Ellipse(np.array(centre, float), np.array(a, float), np.array(b, float), omega)


def paper_reference(name: str, ee0: np.ndarray) -> DualReference:
    """The paper's references (Section III); ``ee0`` (2, m) are the initial end-effector positions."""
    if name == "modular_regulation":  # x1d = [0.45 + 0.1 sin t; 0.9 + 0.1 cos t], arm 2 holds still
        return DualReference((_ellipse((0.45, 0.9), (0, 0.1), (0.1, 0), 1.0), fixed_point(ee0[1])))
    if name == "modular_tracking":  # x1d = [0.4 - 0.1 sin t; 0.9 + 0.1 cos t], x2d = [-0.4 + 0.1 sin t; ...]
        return DualReference(
            (_ellipse((0.4, 0.9), (0, 0.1), (-0.1, 0), 1.0), _ellipse((-0.4, 0.9), (0, 0.1), (0.1, 0), 1.0))
        )
    if name == "baxter_circles":  # x1d = [0.4 - 0.15 cos 0.5t, -0.15 sin 0.5t, 1], x2d its mirror
        return DualReference(
            (
                _ellipse((0.4, 0, 1), (-0.15, 0, 0), (0, -0.15, 0), 0.5),
                _ellipse((0.4, 0, 1), (0.15, 0, 0), (0, 0.15, 0), 0.5),
            )
        )
    raise ValueError(f"unknown paper reference {name!r}")


def random_task(robot: RobotSpec, rng: np.random.Generator, max_tries: int = 1000):
    """A random start state and a random circle per arm that starts at that arm's end effector.

    The start is drawn uniformly within ``random_spread`` of the robot's nominal configuration (inside
    the joint limits with a 0.1 rad margin) and rejected until every key-point pair is at least D apart.
    Each circle has radius 0.02-0.10 m, angular speed 0.3-1.0 rad/s of random sign, and a random plane
    (the task plane itself for a planar robot), so the initial tracking error is zero. The circles may
    bring the arms into conflict: resolving it is the planner's or the agent's job.
    """
    q_lower, q_upper, _ = robot.limits
    nominal = np.array(robot.nominal_q)
    lo = np.maximum(nominal - robot.random_spread, q_lower + 0.1)
    hi = np.minimum(nominal + robot.random_spread, q_upper - 0.1)
    for _ in range(max_tries):
        q0 = rng.uniform(lo, hi)
        state = robot.kinematics.state(q0)
        if state.pair_distances().min() >= robot.safety_distance:
            break
    else:
        raise RuntimeError(f"no collision-free start found in {max_tries} draws for robot {robot.name!r}")
    ee0 = state.ee[:, robot.task_axes]
    arms = []
    for i in range(2):
        radius = rng.uniform(0.02, 0.10)
        omega = rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0])
        u, v = _random_plane(robot.m, rng)
        centre = ee0[i] - radius * u
        arms.append(Ellipse(centre, radius * u, radius * v, omega))
    return q0, DualReference(tuple(arms))


def _random_plane(m: int, rng: np.random.Generator):
    """Two orthonormal vectors spanning a random plane of R^m (the plane itself when m = 2)."""
    basis, _ = np.linalg.qr(rng.standard_normal((m, 2)))
    return basis[:, 0], basis[:, 1]
