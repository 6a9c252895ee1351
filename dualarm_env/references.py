"""Reference trajectories x_d(t), xdot_d(t) for both end effectors, as data.

Every reference here is a (possibly degenerate) ellipse per arm, x(t) = c + a cos(w t) + b sin(w t):
a fixed point is a = b = 0. Coordinates are in the robot's task space (``RobotSpec.task_axes``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    """A target that stays at ``x`` (task-space coordinates, shape (m,)): the regulation reference."""
    x = np.asarray(x, dtype=float)
    return Ellipse(x, np.zeros_like(x), np.zeros_like(x), 0.0)


def ellipse(centre, a, b, omega) -> Ellipse:
    """x(t) = centre + a cos(omega t) + b sin(omega t): ``centre``, ``a`` and ``b`` are task-space vectors of
    shape (m,) (m), ``omega`` the angular rate (rad/s); a circle of radius r has ``a``, ``b`` orthogonal, of
    length r."""
    return Ellipse(np.array(centre, float), np.array(a, float), np.array(b, float), float(omega))


class ReferenceBatch:
    """The references of N sub-envs as arrays, evaluated together: row i holds sub-env i's ``DualReference``
    (``set(i, reference)``); ``__call__(t)`` with t (N,) gives x_d, xdot_d of shape (N, 2, m), each entry
    computed as ``Ellipse.__call__`` computes it."""

    def __init__(self, num_envs: int, m: int):
        self.centre, self.a, self.b = (np.zeros((num_envs, 2, m)) for _ in range(3))
        self.omega = np.zeros((num_envs, 2, 1))

    def set(self, i: int, reference: DualReference):
        for arm, ellipse in enumerate(reference.arms):
            self.centre[i, arm], self.a[i, arm], self.b[i, arm] = ellipse.centre, ellipse.a, ellipse.b
            self.omega[i, arm, 0] = ellipse.omega

    def __call__(self, t):
        angle = self.omega * np.asarray(t, dtype=float)[:, None, None]
        c, s = np.cos(angle), np.sin(angle)
        return self.centre + self.a * c + self.b * s, self.omega * (self.b * c - self.a * s)
