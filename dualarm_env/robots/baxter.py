"""Baxter (Section III-B, Fig. 8): both 7-DoF arms with the official kinematics, on its pedestal.

The URDF (scripts/build_baxter_urdf.py) keeps the official joint origins, axes, limits and inertias and
replaces the meshes by primitives. Arm 1 (tracking x_1d) is Baxter's left arm: with the paper's
theta_1(0) its hand is 0.100 m from x_1d(0) (the right arm's would be 0.68 m). The paper's theta_2(0)
has six values (a typo). With arm 1 at theta_1(0), no arm-2 configuration with its hand on x_2d(0) keeps
the key points D = 0.2 m apart (at best 0.177 m: arm 1's wrist is near x_2d(0)), so arm 2 starts, like
arm 1, near its target: hand 0.048 m from x_2d(0), key points at least 0.225 m apart, found by a search
inside the paper's limits.
"""

import numpy as np

from dualarm_env.kinematics import KeyPoint
from dualarm_env.references import DualReference, ellipse
from dualarm_env.robots.registry import register_robot
from dualarm_env.robots.spec import ASSETS, PlannerParameters, RobotSpec, Scenario

ARM1, ARM2 = "right", "left"
JOINTS = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
W1_IN_UPPER_FOREARM = np.array([0.01, 0.0, 0.2707])  # official w1 origin
HAND_IN_WRIST = np.array([0.0, 0.0, 0.11355])  # official hand_link origin


def _key_points(side):
    """8 envelope centres (Fig. 8a): joint 4 (e1), three points on the forearm up to joint 6 (w1), joint 6,
    then three points on the wrist up to the hand."""
    forearm = [KeyPoint(f"{side}_upper_forearm", tuple(W1_IN_UPPER_FOREARM * f)) for f in (0.0, 1 / 3, 2 / 3)]
    wrist = [KeyPoint(f"{side}_wrist", tuple(HAND_IN_WRIST * f)) for f in (0.0, 0.5)]
    return (KeyPoint(f"{side}_lower_elbow"), *forearm, KeyPoint(f"{side}_lower_forearm"), *wrist, KeyPoint(f"{side}_hand_link"))


_LOWER = np.deg2rad([-90, -110, -160, 0, -160, -80, -160])
_UPPER = np.deg2rad([90, 50, 160, 130, 150, 110, 160])
MIRROR = np.array([-1, 1, -1, 1, -1, 1, -1])  # joint signs that mirror an arm through the x-z plane
_Q1 = tuple(MIRROR * (-0.18, -0.17, -0.89, 2.0, 0.09, 0.89, 0.0))
_Q2 = tuple(MIRROR * (0.435, -0.387, 0.684, 1.562, 0.157, 0.848, 0.0))

BAXTER = RobotSpec(
    name="baxter",
    urdf=ASSETS / "baxter.urdf",
    arm_joints=tuple(tuple(f"{side}_{j}" for j in JOINTS) for side in (ARM1, ARM2)),
    ee_links=(f"{ARM1}_hand_link", f"{ARM2}_hand_link"),
    key_points=(_key_points(ARM1), _key_points(ARM2)),
    envelope_radius=0.085,
    safety_distance=0.2,
    task_axes=(0, 1, 2),
    q_lower=tuple(np.tile(_LOWER, 2)),
    q_upper=tuple(np.tile(_UPPER, 2)),
    qdot_max=(2.0,) * 14,
    # x1d = [0.4 - 0.15 cos 0.5t, -0.15 sin 0.5t, 1], x2d its mirror; the period is 4 pi s, Fig. 11 runs to 15 s
    scenarios={"circles": Scenario(_Q1 + _Q2, lambda ee0: DualReference((
        ellipse((0.4, 0, 1), (-0.15, 0, 0), (0, -0.15, 0), 0.5), ellipse((0.4, 0, 1), (0.15, 0, 0), (0, 0.15, 0), 0.5))),
        15.0, "both hands go round one circle, opposite each other (Section III-B); 15 s, as far as Fig. 11 shows")},
    nominal_q=_Q1 + _Q2,
    random_spread=0.3,
    workspace=((-0.5, -1.5, 0.0), (1.5, 1.5, 2.0)),
    camera={"target": (0.4, 0.0, 1.0), "distance": 1.5, "yaw": 90.0, "pitch": -35.0},  # from the front: the crossing in view
    urdf_flags=("URDF_USE_IMPLICIT_CYLINDER",),
    planner=PlannerParameters(),
    # dynamic mode: the heavy shoulder joints (s0, s1) get half the others' rate (tests/test_motor_model.py)
    motor_acceleration=(10.0, 10.0, 20.0, 20.0, 20.0, 20.0, 20.0) * 2,
)

register_robot(BAXTER, env_id="dualarm/Baxter-v0")
