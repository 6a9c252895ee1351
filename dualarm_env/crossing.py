"""The crossing task family (``task="crossing"``): random references that make the hands swap sides.

The paper's Baxter circles put both hands on one circle, diametrically opposite, turning together: the
hands stay the circle's diameter apart but swap sides every half turn, so the arms must pass each other.
Every planner that keeps the safety distance and the joint limits stalls there: a local velocity-level QP
cannot plan a motion through the crossing, where a policy that sees the whole episode could reconfigure
early. This family draws such tasks at random, for a robot whose task space has three axes (a planar
robot's arms cannot pass each other in their plane).

A task: a random collision-free start (as the random tasks draw it), with its hands at least
``MIN_DIAMETER`` apart and arm 2's hand at least ``MIN_LATERAL`` to arm 2's side of arm 1's (the lateral
direction runs from arm 1's shoulder to arm 2's); the circle through both hands, centred between them, in a
plane through the hand-to-hand line tilted at random about it; an angular speed in ``OMEGA`` of random
sign, so that the hands swap sides (a half turn) within the first 6.3 s of an episode. Tasks whose circle
leaves an arm's reach (``REACH_MARGIN`` inside) are drawn again.
"""

from __future__ import annotations

import numpy as np

from dualarm_env.references import DualReference, Ellipse

#: m: the hands start at least this far apart (the circle's diameter): the safety distance and 5 cm
MIN_CLEARANCE = 0.05
#: m: arm 2's hand starts at least this far to arm 2's side of arm 1's
MIN_LATERAL = 0.05
#: rad/s: the circle's angular speed (a half turn within 6.3 s)
OMEGA = (0.5, 1.0)
#: m: every point of the circle at least this far inside each arm's reach
REACH_MARGIN = 0.05
_SAMPLES = 64


def crossing_reference(robot, ee0: np.ndarray, rng: np.random.Generator) -> DualReference | None:
    """The circle through the hands at ``ee0`` (2, 3) (module docstring), or None where this start does not
    fit (hands too close, not on their own sides, or the circle out of reach)."""
    (s1, r1), (s2, r2) = (arm.reach() for arm in robot.kinematics.arms)
    lateral = (s2 - s1) / np.linalg.norm(s2 - s1)
    half = (ee0[1] - ee0[0]) / 2  # from the centre to arm 2's hand
    radius = float(np.linalg.norm(half))
    if 2 * radius < robot.safety_distance + MIN_CLEARANCE or 2 * half @ lateral < MIN_LATERAL:
        return None
    centre = ee0[0] + half
    a = -half  # arm 1's hand from the centre
    axis = a / radius
    seed = rng.standard_normal(3)
    across = seed - (seed @ axis) * axis
    across *= radius / np.linalg.norm(across)
    omega = rng.uniform(*OMEGA) * rng.choice([-1.0, 1.0])
    reference = DualReference((Ellipse(centre, a, across, omega), Ellipse(centre, -a, -across, omega)))
    t = np.linspace(0.0, 2 * np.pi / abs(omega), _SAMPLES)
    points = np.array([reference(ti)[0] for ti in t])  # (T, 2, 3)
    for i, (shoulder, reach) in enumerate(((s1, r1), (s2, r2))):
        if np.any(np.linalg.norm(points[:, i] - shoulder, axis=1) > reach - REACH_MARGIN):
            return None
    return reference
