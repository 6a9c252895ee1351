"""Baxter (Section III-B, Fig. 8): both 7-DoF arms with the official kinematics, on its pedestal.

The URDF (scripts/build_baxter_urdf.py) keeps the official joint origins, axes, limits and inertias and
replaces the meshes by primitives. Joint vectors are ordered [right arm; left arm] (robot arm 1 = right).

Scenarios (both hands go round one circle, opposite each other; x_1d(0) = (0.25, 0, 1)):
- ``circles``, the paper's reading: the left hand tracks x_1d (the paper's theta_1(0) puts the left hand
  0.100 m from x_1d(0), the right hand 0.68 m), the right hand x_2d. The start is not the paper's:
  scripts/baxter_continuation.py finds that every start on target at t = 0 dead-ends by 3.9 s (no
  continuous motion with the hands on target, D and the limits held goes further); this one is the first
  configuration (t = 3.72 s) of a branch that runs to 16.4 s (``--time 9.42 --reading paper --seed 2``,
  sample 3). At t = 0 both hands are 0.24 m from their targets and the error feedback brings them on by
  ~3.5 s (the paper's start has its hands off target too: 0.10 and 0.67 m). ``elbows_apart`` (left elbow
  up, right elbow down) is the scenario's self-motion preference, at weight 0: on this branch the paper's
  objective alone tracks 15 s, and weight 1 measured the same (README, Results).
- ``circles_right_first``, the other reading: the right hand tracks x_1d from the paper's theta_1(0)
  mirrored onto the right arm, the left arm near x_2d(0) (the paper's theta_2(0) has six values, a
  typo); it tracks until the crossing at ~8.7 s, where every continuation dead-ends at 8.8 s.
"""

import numpy as np

from dualarm_env.kinematics import KeyPoint
from dualarm_env.references import DualReference, ellipse
from dualarm_env.robots.registry import register_robot
from dualarm_env.robots.spec import ASSETS, RobotSpec, Scenario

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
# x1d = [0.4 - 0.15 cos 0.5t, -0.15 sin 0.5t, 1], x2d its mirror through the circle's centre (period 4 pi s)
_X1D = ellipse((0.4, 0, 1), (-0.15, 0, 0), (0, -0.15, 0), 0.5)
_X2D = ellipse((0.4, 0, 1), (0.15, 0, 0), (0, 0.15, 0), 0.5)


def elbows_apart(state):
    """grad of (left elbow height - right elbow height): with a positive weight the left elbow rises and
    the right one sinks while the hands track (the crossing's vertical order)."""
    right, left = state.arms
    return np.concatenate([-right.key_jacobians[0][2], left.key_jacobians[0][2]])


# the branch's first configuration moved <= 4 mrad to keep every pair >= D + 6 mm (it rides D there)
_Q_PAPER = (0.0086, 0.8591, 0.7685, 2.0884, -1.1154, -0.7467, 2.6156,  # right arm (tracks x_2d)
            -0.9455, -0.7255, -0.5927, 2.1023, -2.6929, -0.0057, 0.0173)  # left arm (tracks x_1d)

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
    scenarios={
        "circles": Scenario(_Q_PAPER, lambda ee0: DualReference((_X2D, _X1D)), 15.0,
                            "the left hand tracks x_1d, the right x_2d (the paper's reading); 15 s as Fig. 11",
                            preference=elbows_apart, preference_weight=0.0),
        "circles_right_first": Scenario(_Q1 + _Q2, lambda ee0: DualReference((_X1D, _X2D)), 15.0,
                                        "the right hand tracks x_1d (the other reading); 15 s"),
    },
    nominal_q=_Q1 + _Q2,
    random_spread=0.3,
    workspace=((-0.5, -1.5, 0.0), (1.5, 1.5, 2.0)),
    camera={"target": (0.4, 0.0, 1.0), "distance": 1.5, "yaw": 90.0, "pitch": -35.0},  # from the front: the crossing in view
    urdf_flags=("URDF_USE_IMPLICIT_CYLINDER",),
)  # the planner's gains and the shield's motor model: planners/parameters.py

register_robot(BAXTER, env_id="dualarm/Baxter-v0")
# v1: the random tasks stay inside both arms' reach and the whole robot is kept safe (v0 stays, unchanged)
register_robot(BAXTER, env_id="dualarm/Baxter-v1", env_kwargs={"task": "random_within_reach", "whole_body": True})
