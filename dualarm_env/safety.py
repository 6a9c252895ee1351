"""The kinds of violation the monitor checks at every physics substep (the kernels of batch.py: every
violation counted, nothing lost between substeps), and their table.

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
