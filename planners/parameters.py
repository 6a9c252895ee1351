"""The planners' and the shield's parameters per robot, kept out of the robot description.

``PlannerParameters`` are the paper's gains (Section III); ``DynamicSettings`` is what the dynamic-mode
shield assumes of the velocity motors and the margins it keeps for their tracking error (shield.py).
``parameters_of(robot)`` looks a robot's up by name: the built-in robots' values are registered below, a
user robot gives its own with ``register_robot_parameters(name, ...)``; a robot without an entry gets
the defaults (a ``RobotSpec`` built with the deprecated ``planner=`` or ``motor_acceleration=`` gets
those values instead).

    register_robot_parameters("my_robot", PlannerParameters(K=100.0), motor_acceleration=15.0)
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from dualarm_env.validation import real, reals


@dataclass(frozen=True)
class PlannerParameters:
    """The paper's parameters (Section III) for the QP (eq. 11) and the RNN (eq. 14).

    rho = 1 follows Section III; Section II asks 0 < rho < 1 (finite-time convergence). Both are allowed.
    ``alpha`` (the escape-velocity gain of eq. 10) is not given in the paper.
    """

    k: float = 8.0  # tracking feedback gain (eq. 3)
    rho: float = 1.0  # feedback exponent (eq. 3)
    K: float = 200.0  # collision-avoidance gain (eq. 4)
    alpha: float = 10.0  # escape-velocity gain (eq. 10)
    epsilon: float = 1e-3  # RNN time constant (eq. 14)

    def __post_init__(self):
        for name in ("k", "K", "alpha", "epsilon"):
            real(f"PlannerParameters.{name}", getattr(self, name), 0.0)
        real("PlannerParameters.rho", self.rho, 0.0, 1.0)


@dataclass(frozen=True)
class DynamicSettings:
    """The shield's dynamic mode (PyBullet's velocity motors drive the joints; shield.py):

    - ``motor_acceleration`` (rad/s^2, one for all joints or one per joint): the motors follow a command
      that changes by at most a_j dt per physics step (tests/test_motor_model.py measures how closely);
    - ``joint_margin`` (rad) kept inside each joint limit and ``clearance_margin`` (m) added to every
      pair's distance, for the motors' tracking error;
    - ``safe_within`` (m/s per unit row): a row missed by less counts as met (0.2 um per 2 ms step, inside
      the margins; kinematic mode uses solvers.SAFE_WITHIN).
    """

    motor_acceleration: float | tuple[float, ...] = 20.0
    joint_margin: float = 1e-3
    clearance_margin: float = 2e-3
    safe_within: float = 1e-4

    def __post_init__(self):
        if isinstance(self.motor_acceleration, numbers.Real):
            real("motor_acceleration", self.motor_acceleration, 0.0)
        else:
            object.__setattr__(self, "motor_acceleration",
                               reals("motor_acceleration", self.motor_acceleration, low=0.0,
                                     what="one number for all joints or one per joint"))
        for name in ("joint_margin", "clearance_margin"):
            real(name, getattr(self, name), 0.0, low_open=False)
        real("safe_within", self.safe_within, 0.0)

    def accelerations(self, n: int) -> np.ndarray:
        """(n,) a_j per joint (ValueError if ``motor_acceleration`` has neither one nor n values)."""
        a = np.asarray(self.motor_acceleration, dtype=float)
        if a.ndim and a.shape != (n,):
            raise ValueError(f"motor_acceleration must have length {n} (one per joint) or be one number, "
                             f"got {len(a)} values")
        return np.broadcast_to(a, (n,)).copy()


@dataclass(frozen=True)
class RobotParameters:
    """One robot's entry: the planner's gains and the dynamic-mode shield's settings."""

    planner: PlannerParameters = field(default_factory=PlannerParameters)
    dynamic: DynamicSettings = field(default_factory=DynamicSettings)

    def __post_init__(self):
        if not isinstance(self.planner, PlannerParameters):
            raise TypeError(f"planner must be a PlannerParameters, got {type(self.planner).__name__} {self.planner!r}")
        if not isinstance(self.dynamic, DynamicSettings):
            raise TypeError(f"dynamic must be a DynamicSettings, got {type(self.dynamic).__name__} {self.dynamic!r}")


ROBOT_PARAMETERS: dict[str, RobotParameters] = {}


def register_robot_parameters(name: str, planner: PlannerParameters | None = None, *,
                              motor_acceleration=None, dynamic: DynamicSettings | None = None,
                              overwrite: bool = False) -> RobotParameters:
    """Give robot ``name`` its own parameters (defaults where not given); ``motor_acceleration`` is a
    shorthand for ``dynamic=DynamicSettings(motor_acceleration=...)``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a robot's name (a non-empty str), got {name!r}")
    if name in ROBOT_PARAMETERS and not overwrite:
        raise ValueError(f"robot {name!r} has parameters already (pass overwrite=True to replace them)")
    if dynamic is not None and motor_acceleration is not None:
        raise ValueError("pass motor_acceleration or dynamic, not both")
    if dynamic is None:
        dynamic = DynamicSettings() if motor_acceleration is None else DynamicSettings(motor_acceleration)
    entry = ROBOT_PARAMETERS[name] = RobotParameters(planner or PlannerParameters(), dynamic)
    return entry


def parameters_of(robot) -> RobotParameters:
    """The parameters of ``robot`` (a RobotSpec): its registered entry, else the defaults, except where
    the spec was built with the deprecated ``planner=`` / ``motor_acceleration=`` (those values win)."""
    entry = ROBOT_PARAMETERS.get(robot.name, RobotParameters())
    planner = getattr(robot, "planner", None)
    motor = getattr(robot, "motor_acceleration", None)
    if planner is None and motor is None:
        return entry
    dynamic = entry.dynamic if motor is None else DynamicSettings(motor, entry.dynamic.joint_margin,
                                                                  entry.dynamic.clearance_margin,
                                                                  entry.dynamic.safe_within)
    return RobotParameters(entry.planner if planner is None else planner, dynamic)


# the built-in robots (dualarm_env.robots): the modular robot keeps the defaults
register_robot_parameters("modular", PlannerParameters())
# dynamic mode: Baxter's heavy shoulder joints (s0, s1) get half the others' rate (tests/test_motor_model.py)
register_robot_parameters("baxter", PlannerParameters(), motor_acceleration=(10.0, 10.0, 20.0, 20.0, 20.0, 20.0, 20.0) * 2)
