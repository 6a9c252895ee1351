"""Tasks: what the hands must track, where an episode starts, and how a step is rewarded.

In the style of panda-gym's Task: ``start(rng) -> (q0, reference)``, ``reward(errors, action,
last_action)`` and ``is_success(errors)``. The paper's scenarios (registered by each robot module) and
the random circles are tasks; ``make_task(name, robot)`` resolves a name.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.references import DualReference, Ellipse
from dualarm_env.robots.spec import RobotSpec
from dualarm_env.validation import real

RANDOM = "random"
START_MARGIN = 0.005  # m beyond every shield pair's distance at a random start


class Task:
    """Reward per control step: ``1 - tanh((||e_1|| + ||e_2||) / reward_scale) - action_rate_weight *
    mean((a_t - a_{t-1})^2)``: a survival bonus of 1 minus a saturating tracking error (reward_scale =
    0.1 m: a summed error of 0.1 m costs 0.76), so that ending an episode by a collision never pays.
    Rewards lie in [-4 * action_rate_weight, 1]. Success: both errors below ``success_tolerance`` (m).
    """

    def __init__(self, robot: RobotSpec, reward_scale: float = 0.1, action_rate_weight: float = 0.01,
                 success_tolerance: float = 0.01):
        self.robot = robot
        self.reward_scale = real("reward_scale", reward_scale, 0.0)
        self.action_rate_weight = real("action_rate_weight", action_rate_weight, 0.0, low_open=False)
        self.success_tolerance = real("success_tolerance", success_tolerance, 0.0)

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, DualReference]:
        raise NotImplementedError

    def reward(self, errors, action, last_action) -> float:
        rate = float(np.mean((np.asarray(action) - np.asarray(last_action)) ** 2))
        return float(1.0 - np.tanh(np.sum(errors) / self.reward_scale) - self.action_rate_weight * rate)

    def is_success(self, errors) -> bool:
        return bool(np.all(np.asarray(errors) < self.success_tolerance))


class RandomCircles(Task):
    """A random start and a random circle per arm through its hand (``random_task``)."""

    name = RANDOM

    def start(self, rng):
        return random_task(self.robot, rng)


class PaperScenario(Task):
    """One of the robot's named scenarios: its start state and reference (``RobotSpec.scenarios``)."""

    def __init__(self, robot: RobotSpec, name: str, **kwargs):
        super().__init__(robot, **kwargs)
        self.name, self.scenario = name, robot.scenarios[name]

    def start(self, rng):
        q0 = np.array(self.scenario.q0, dtype=float)
        ee0 = self.robot.kinematics.state(q0).ee[:, list(self.robot.task_axes)]
        return q0, self.scenario.reference(ee0)


def task_names(robot: RobotSpec) -> tuple[str, ...]:
    return (RANDOM, *robot.scenarios)


def make_task(name, robot: RobotSpec, **kwargs) -> Task:
    """``"random"`` or one of the robot's scenario names; kwargs are the reward's."""
    if isinstance(name, Task):
        return name
    if not isinstance(name, str) or name not in task_names(robot):
        raise ValueError(f"task must be one of {task_names(robot)} for robot {robot.name!r}, got {name!r}")
    return RandomCircles(robot, **kwargs) if name == RANDOM else PaperScenario(robot, name, **kwargs)


def random_task(robot: RobotSpec, rng: np.random.Generator, max_tries: int = 1000):
    """A random start state and a random circle per arm that starts at that arm's end effector.

    The start is drawn uniformly within ``random_spread`` of the robot's nominal configuration (inside
    the joint limits with a 0.1 rad margin) and rejected until every pair of the shield's envelope (the
    paper's key points and the spheres covering every collision shape) keeps its distance with
    ``START_MARGIN`` to spare: a start never violates a shield row.
    Each circle has radius 0.02-0.10 m, angular speed 0.3-1.0 rad/s of random sign, and a random plane
    (the task plane itself for a planar robot), so the initial tracking error is zero. The circles may
    bring the arms into conflict: resolving it is the planner's or the agent's job.
    """
    q_lower, q_upper, _ = robot.limits
    nominal = np.array(robot.nominal_q)
    lo = np.maximum(nominal - robot.random_spread, q_lower + 0.1)
    hi = np.minimum(nominal + robot.random_spread, q_upper - 0.1)
    shield = robot.shield_robot
    keep = shield.pair_safety_distances() + START_MARGIN
    for _ in range(max_tries):
        q0 = rng.uniform(lo, hi)
        if np.all(shield.kinematics.state(q0).pair_distances() >= keep):
            state = robot.kinematics.state(q0)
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
