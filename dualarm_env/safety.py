"""SafetyMonitor: every physics substep checked, every violation counted, nothing lost.

Four kinds of violation, each with its own cost:
- ``collision``: PyBullet reports a penetration between a link of arm 1 and a link of arm 2, or two key
  points are closer than the sum of their envelope radii;
- ``joint_limit``: a joint outside the paper's angle limits;
- ``body_collision`` (whole-body envs): a link of an arm penetrates a fixed link of the robot (torso,
  pedestal) or a link of its own arm, for the pairs the collision model checks (body.py);
- ``obstacle_collision`` (envs with ``obstacles``): a link of the robot penetrates an obstacle.
PyBullet is asked only when spheres covering every collision shape (envelope.py) come within ``MARGIN`` of
each other, or within ``body.WORLD_MARGIN`` of a fixed link, an obstacle or a checked link of their own arm,
so each check stays exact. Over one control step the
monitor records, per kind, how many substeps violated it and the first one that did; the step's costs are
1 per kind seen (``cost`` their sum), whether or not the episode terminates. Cost-based safe RL
(Lagrangian methods) trains with ``terminate_on_violation=False`` and needs exactly this. A kind an env
does not check (the last two on the v0 ids) is reported with zero counts.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from dualarm_env.body import OBSTACLE, WORLD_MARGIN
from dualarm_env.envelope import ContactGate


class ViolationKind(NamedTuple):
    """One kind of violation: its ``name`` (``info["violations"]``'s key, ``termination_reason``), its
    ``column`` (its index in the batched env's counts, its bit in a contact answer: batch.py), its ``cost_key``
    in ``info``, its ``count_name`` (training's ``ep_<count>``, ``total_<count>``, ``train_<count>``) and
    whether the whole-body world's pairs decide it (``world``: by the group of the pair's static piece)."""

    name: str
    column: int
    cost_key: str
    count_name: str
    world: bool


#: every kind, in column order: the one table the monitor, the kernels and the info builders read
VIOLATION_KINDS = (
    ViolationKind("collision", 0, "cost_collision", "collisions", False),
    ViolationKind("joint_limit", 1, "cost_joint_limit", "joint_limit_violations", False),
    ViolationKind("body_collision", 2, "cost_body_collision", "body_collisions", True),
    ViolationKind("obstacle_collision", 3, "cost_obstacle_collision", "obstacle_collisions", True),
)
if any(kind.column != k for k, kind in enumerate(VIOLATION_KINDS)):
    raise AssertionError("VIOLATION_KINDS must list the kinds in column order")
KINDS = tuple(kind.name for kind in VIOLATION_KINDS)
COUNT_NAMES = {kind.name: kind.count_name for kind in VIOLATION_KINDS}  # each kind's name as a count
COST_KEYS = tuple(kind.cost_key for kind in VIOLATION_KINDS)  # info's per-kind costs
WORLD_KINDS = tuple(kind.name for kind in VIOLATION_KINDS if kind.world)
COLLISION, JOINT_LIMIT, BODY_COLLISION, OBSTACLE_COLLISION = (kind.column for kind in VIOLATION_KINDS)


class SafetyMonitor:
    """``begin()`` each control step, ``check(q, min_distance)`` each substep, ``report()`` at the end.
    ``contacts(q)``: the engine's violation kinds in contact at the substep's state (physics.Engine)."""

    def __init__(self, robot, contacts, world=None):
        self.q_lower, self.q_upper, _ = robot.limits
        self.touch = 2 * robot.envelope_radius
        self.contacts = contacts
        self.gate = ContactGate(robot)  # PyBullet is asked only when a contact is geometrically possible
        self.world = None if world is None or world.empty else world
        if self.world is not None:
            self._envelope = robot.enveloped.kinematics
            self._obstacle_pair = self.world.pair_groups == OBSTACLE
        self.begin()

    def begin(self):
        self.counts = dict.fromkeys(KINDS, 0)
        self.first = dict.fromkeys(KINDS)
        self.order: list[str] = []  # kinds in the order they first occurred
        self.min_distance = np.inf
        self.substeps = 0

    def check(self, q, min_distance: float, spheres=None) -> bool:
        """Record the state after one substep; True if it violates anything. ``spheres``: the gate's sphere
        centres at q, already evaluated (``ContactGate.overlap``'s p1, p2), else the gate evaluates them."""
        index = self.substeps
        self.substeps += 1
        self.min_distance = min(self.min_distance, min_distance)
        violated, kinds = False, None
        if min_distance < self.touch:
            violated = self._record("collision", index)
        elif self._contact_possible(q, spheres):
            kinds = self.contacts(q)
            if "collision" in kinds:
                violated = self._record("collision", index)
        if _outside(q, self.q_lower, self.q_upper):
            violated = self._record("joint_limit", index)
        if self.world is not None and self._world_contact_possible(q):
            kinds = self.contacts(q) if kinds is None else kinds
            for kind in WORLD_KINDS:
                if kind in kinds:
                    violated = self._record(kind, index)
        return violated

    def _world_contact_possible(self, q) -> bool:
        """Whether some checked pair of the world (an arm sphere and a fixed link or an obstacle, two spheres
        of one arm) comes within WORLD_MARGIN: else no such contact exists (the spheres cover every shape).
        The distances at q are the ones the shield's next call screens (``CollisionWorld.shared``)."""
        return self.world.shared.gate(self._envelope.state(q), WORLD_MARGIN)

    def _contact_possible(self, q, spheres) -> bool:
        return self.gate.possible(q) if spheres is None else self.gate.overlap(*spheres)

    def _record(self, kind: str, index: int) -> bool:
        if self.counts[kind] == 0:
            self.first[kind] = index
            self.order.append(kind)
        self.counts[kind] += 1
        return True

    @property
    def first_kind(self) -> str | None:
        return self.order[0] if self.order else None

    def report(self) -> dict:
        """The step's safety entries of ``info``."""
        costs = {kind.cost_key: float(self.counts[kind.name] > 0) for kind in VIOLATION_KINDS}
        return {
            "cost": sum(costs.values()),
            **costs,
            # -1, not None, when a kind did not occur: a vector env stacks each entry into one int array
            "violations": {kind: {"substeps": self.counts[kind],
                                  "first_substep": -1 if self.first[kind] is None else self.first[kind]}
                           for kind in KINDS},
            "min_distance": float(self.min_distance),
        }


@njit(cache=True)
def _outside(q, lower, upper):
    for j in range(q.shape[0]):
        if q[j] < lower[j] or q[j] > upper[j]:
            return True
    return False
