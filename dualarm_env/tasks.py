"""Tasks: what the hands must track, where an episode starts, and how a step is rewarded.

In the style of panda-gym's Task: ``start(rng) -> (q0, reference)``, ``reward(errors, action,
last_action)`` and ``is_success(errors)``. The paper's scenarios (registered by each robot module) and
the random circles are tasks; ``make_task(name, robot)`` resolves a name: ``"random"`` (the v0 ids'
default), ``"random_within_reach"`` (the v1 ids' default: the same circles, drawn until both stay
``REACH_MARGIN`` inside their arm's reach), ``"crossing"`` (a robot with three task axes: one circle through
both hands that makes them swap sides, crossing.py) or a scenario's name.

Train and evaluation tasks come from two streams (``task_generator``): the env's ``task_split``
(``"train"``, the default, or ``"eval"``) picks the generator a random task is drawn from, so that no
training seed (reset seed, or the stream an env continues after it) yields an evaluation task.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.crossing import crossing_reference
from dualarm_env.references import DualReference, Ellipse
from dualarm_env.robots.spec import RobotSpec
from dualarm_env.validation import boolean, choice, real

RANDOM = "random"
RANDOM_WITHIN_REACH = "random_within_reach"
CROSSING = "crossing"
START_MARGIN = 0.005  # m beyond every shield pair's distance at a random start
REACH_MARGIN = 0.05  # m: a "random_within_reach" circle keeps at least this far inside its arm's reach
TASK_SPLITS = ("train", "eval")
# the evaluation stream's spawn key: "eval" in ASCII, then a 0 word that no integer seed's words end in
EVAL_SPAWN_KEY = (0x6576616C, 0)


def task_generator(np_random: np.random.Generator, split: str) -> np.random.Generator:
    """The generator a random task of ``split`` is drawn from, given the env's ``np_random``.

    ``"train"``: ``np_random`` itself, so training draws exactly the tasks the v0 ids drew before the split
    existed (reset seed s: ``Generator(PCG64(SeedSequence(s)))``, continued by later resets).
    ``"eval"``: a new ``Generator(PCG64(SeedSequence(entropy, spawn_key=(*spawn_key, *EVAL_SPAWN_KEY))))``
    of ``np_random``'s own SeedSequence (reset seed s: entropy s, no spawn key): a child stream keyed by the
    split. Its assembled entropy (the seed's words padded to 4, then the key's two words, the last 0) is
    that of no integer seed (an integer's words never end in 0), so its state is that of no training
    stream, up to a collision of SeedSequence's 128-bit hash. An ``np_random`` without a SeedSequence
    (set by hand) seeds the child with four words drawn from it.
    """
    split = choice("task_split", split, TASK_SPLITS)
    if split == "train":
        return np_random
    seq = getattr(np_random.bit_generator, "seed_seq", None)
    if not isinstance(seq, np.random.SeedSequence):
        seq = np.random.SeedSequence(np_random.integers(0, 2**32, size=4, dtype=np.uint64))
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, *EVAL_SPAWN_KEY))
    return np.random.Generator(np.random.PCG64(child))


class TaskStream:
    """Where one env draws its random tasks from (``task_generator``): ``np_random`` itself for "train"; for
    "eval" its child stream, made anew at a seeded reset (or when ``np_random`` was replaced) and continued
    by the resets after it."""

    def __init__(self, split: str):
        self.split = choice("task_split", split, TASK_SPLITS)
        self._rng, self._parent = None, None

    def generator(self, np_random: np.random.Generator, seeded: bool) -> np.random.Generator:
        if self.split == "train":
            return np_random
        if seeded or self._parent is not np_random:
            self._rng, self._parent = task_generator(np_random, self.split), np_random
        return self._rng


class Task:
    """Reward per control step: ``1 - tanh((||e_1|| + ||e_2||) / reward_scale) - action_rate_weight *
    mean((a_t - a_{t-1})^2)``: a survival bonus of 1 minus a saturating tracking error (reward_scale =
    0.1 m: a summed error of 0.1 m costs 0.76), so that ending an episode by a collision never pays.
    Rewards lie in [-4 * action_rate_weight, 1]. Success: both errors below ``success_tolerance`` (m).
    """

    def __init__(self, robot: RobotSpec, reward_scale: float = 0.1, action_rate_weight: float = 0.01,
                 success_tolerance: float = 0.01, world=None):
        self.robot = robot
        self.world = world  # a whole-body env's body.CollisionWorld: random starts keep its pairs apart too
        self.reward_scale = real("reward_scale", reward_scale, 0.0)
        self.action_rate_weight = real("action_rate_weight", action_rate_weight, 0.0, low_open=False)
        self.success_tolerance = real("success_tolerance", success_tolerance, 0.0)

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, DualReference]:
        raise NotImplementedError

    def reward(self, errors, action, last_action) -> float:
        return float(self.rewards(np.asarray(errors)[None], np.asarray(action)[None], np.asarray(last_action)[None])[0])

    def rewards(self, errors, actions, last_actions) -> np.ndarray:
        """``reward`` of a batch: errors (N, 2), actions and last actions (N, n) -> (N,)."""
        rate = np.mean((actions - last_actions) ** 2, axis=-1)
        return 1.0 - np.tanh(np.sum(errors, axis=-1) / self.reward_scale) - self.action_rate_weight * rate

    def is_success(self, errors) -> bool:
        return bool(np.all(np.asarray(errors) < self.success_tolerance))

    def successes(self, errors) -> np.ndarray:
        """``is_success`` of a batch: errors (N, 2) -> (N,) bool."""
        return np.all(errors < self.success_tolerance, axis=-1)


class RandomCircles(Task):
    """A random start and a random circle per arm through its hand (``random_task``); ``within_reach``:
    drawn until every point of both circles lies ``reach_margin`` (m) inside its arm's reach."""

    def __init__(self, robot: RobotSpec, within_reach: bool = False, reach_margin: float = REACH_MARGIN, **kwargs):
        super().__init__(robot, **kwargs)
        self.within_reach = boolean("within_reach", within_reach)
        self.reach_margin = real("reach_margin", reach_margin, 0.0, low_open=False) if within_reach else None
        self.name = RANDOM_WITHIN_REACH if within_reach else RANDOM

    def start(self, rng):
        return random_task(self.robot, rng, reach_margin=self.reach_margin, world=self.world)


class Crossing(Task):
    """A random start and one circle through both hands that makes them swap sides (crossing.py)."""

    name = CROSSING

    def __init__(self, robot: RobotSpec, max_tries: int = 1000, **kwargs):
        if robot.m != 3:
            raise ValueError(f"task {CROSSING!r} needs a robot whose task space has three axes (robot "
                             f"{robot.name!r} has {robot.m}: its arms cannot pass each other in their plane)")
        super().__init__(robot, **kwargs)
        self.max_tries = max_tries

    def start(self, rng):
        for _ in range(self.max_tries):
            q0 = random_start(self.robot, rng, self.max_tries, self.world)
            ee0 = self.robot.kinematics.state(q0).ee[:, list(self.robot.task_axes)]
            reference = crossing_reference(self.robot, ee0, rng)
            if reference is not None:
                return q0, reference
        raise RuntimeError(f"no crossing task found in {self.max_tries} draws for robot {self.robot.name!r}")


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
    return (RANDOM, RANDOM_WITHIN_REACH, *((CROSSING,) if robot.m == 3 else ()), *robot.scenarios)


def make_task(name, robot: RobotSpec, **kwargs) -> Task:
    """``"random"``, ``"random_within_reach"``, ``"crossing"`` or one of the robot's scenario names; kwargs are
    the reward's."""
    if isinstance(name, Task):
        return name
    if name == CROSSING:
        return Crossing(robot, **kwargs)
    if not isinstance(name, str) or name not in task_names(robot):
        raise ValueError(f"task must be one of {task_names(robot)} for robot {robot.name!r}, got {name!r}")
    if name in (RANDOM, RANDOM_WITHIN_REACH):
        return RandomCircles(robot, within_reach=name == RANDOM_WITHIN_REACH, **kwargs)
    return PaperScenario(robot, name, **kwargs)


def random_task(robot: RobotSpec, rng: np.random.Generator, max_tries: int = 1000,
                reach_margin: float | None = None, world=None):
    """A random start state and a random circle per arm that starts at that arm's end effector.

    The start is drawn uniformly within ``random_spread`` of the robot's nominal configuration (inside
    the joint limits with a 0.1 rad margin) and rejected until every pair of the shield's envelope (the
    paper's key points and the spheres covering every collision shape) keeps its distance with
    ``START_MARGIN`` to spare: a start never violates a shield row. With a ``world`` (a whole-body env's
    ``body.CollisionWorld``) its pairs must keep their clearance with ``body.START_GAP`` to spare.
    Each circle has radius 0.02-0.10 m, angular speed 0.3-1.0 rad/s of random sign, and a random plane
    (the task plane itself for a planar robot), so the initial tracking error is zero. The circles may
    bring the arms into conflict: resolving it is the planner's or the agent's job.

    ``reach_margin`` (m; None: no such condition, the v0 ids' tasks): whole tasks (start and circles) are
    drawn as above until every point of each circle lies at least ``reach_margin`` inside its arm's reach
    (``ArmChain.reach``: within ``radius - reach_margin`` of the shoulder, in task space; ``reach_slack``),
    i.e. the v0 task distribution conditioned on staying inside reach. The first draw is the v0 task of
    the same generator, so a seed whose v0 task already fits gets the same task.
    """
    for _ in range(max_tries):
        q0, reference, slack = _random_circles(robot, rng, max_tries, world)
        if reach_margin is None or np.all(slack >= reach_margin):
            return q0, reference
    raise RuntimeError(f"no task inside the reach (margin {reach_margin} m) found in {max_tries} draws "
                       f"for robot {robot.name!r}")


def reach_slack(robot: RobotSpec, centres, radii, planes) -> np.ndarray:
    """Per arm: how far (m) the farthest point of its circle (``centre + radius (u cos t + v sin t)``,
    ``plane = (u, v)`` orthonormal) lies inside the arm's reach (negative: beyond it). Exact: with
    ``d = centre - shoulder``, max_t |d + r (u cos t + v sin t)|^2 = |d|^2 + r^2 + 2 r |(d.u, d.v)|."""
    axes = list(robot.task_axes)
    out = np.empty(2)
    for i, (shoulder, bound) in enumerate(arm.reach() for arm in robot.kinematics.arms):
        d, r, (u, v) = np.asarray(centres[i]) - shoulder[axes], radii[i], planes[i]
        farthest = np.sqrt(d @ d + r * r + 2 * r * np.hypot(d @ u, d @ v))
        out[i] = bound - farthest
    return out


def random_start(robot: RobotSpec, rng: np.random.Generator, max_tries: int = 1000, world=None) -> np.ndarray:
    """A random start state as ``random_task`` draws it (its docstring)."""
    q_lower, q_upper, _ = robot.limits
    nominal = np.array(robot.nominal_q)
    lo = np.maximum(nominal - robot.random_spread, q_lower + 0.1)
    hi = np.minimum(nominal + robot.random_spread, q_upper - 0.1)
    shield = robot.enveloped
    keep = shield.pair_safety_distances() + START_MARGIN
    for _ in range(max_tries):
        q0 = rng.uniform(lo, hi)
        if np.all(shield.kinematics.state(q0).pair_distances() >= keep) and (
                world is None or world.clear_at(q0)):
            break
    else:
        raise RuntimeError(f"no collision-free start found in {max_tries} draws for robot {robot.name!r}")
    return q0


def _random_circles(robot: RobotSpec, rng: np.random.Generator, max_tries: int, world=None):
    """One draw of ``random_task`` without the reach condition: (q0, reference, reach_slack per arm)."""
    q0 = random_start(robot, rng, max_tries, world)
    ee0 = robot.kinematics.state(q0).ee[:, robot.task_axes]
    arms, centres, radii, planes = [], [], [], []
    for i in range(2):
        radius = rng.uniform(0.02, 0.10)
        omega = rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0])
        u, v = _random_plane(robot.m, rng)
        centre = ee0[i] - radius * u
        arms.append(Ellipse(centre, radius * u, radius * v, omega))
        centres.append(centre)
        radii.append(radius)
        planes.append((u, v))
    return q0, DualReference(tuple(arms)), reach_slack(robot, centres, radii, planes)


def _random_plane(m: int, rng: np.random.Generator):
    """Two orthonormal vectors spanning a random plane of R^m (the plane itself when m = 2)."""
    basis, _ = np.linalg.qr(rng.standard_normal((m, 2)))
    return basis[:, 0], basis[:, 1]
