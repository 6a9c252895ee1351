"""The paper's planar 8-DoF modular robot (Section III-A, Fig. 3), geometry as in scripts/build_modular_urdf.py."""

import numpy as np

from dualarm_env.kinematics import KeyPoint
from dualarm_env.references import DualReference, ellipse, fixed_point
from dualarm_env.robots.registry import register_robot
from dualarm_env.robots.spec import ASSETS, RobotSpec, Scenario

LINK_LENGTHS = (0.225, 0.15, 0.125, 0.10)


def _key_points(arm):
    """Joints 2-4 with the centres of links 2-4 between them, then the end effector (7 points, Fig. 3a)."""
    points = []
    for i in (2, 3, 4):
        points.append(KeyPoint(f"{arm}_link{i}"))
        points.append(KeyPoint(f"{arm}_link{i}", (LINK_LENGTHS[i - 1] / 2, 0.0, 0.0)))
    points.append(KeyPoint(f"{arm}_ee"))
    return tuple(points)


_P6, _P4, _P2 = np.pi / 6, np.pi / 4, np.pi / 2

MODULAR = RobotSpec(
    name="modular",
    urdf=ASSETS / "modular.urdf",
    arm_joints=tuple(tuple(f"{arm}_joint{i}" for i in range(1, 5)) for arm in ("arm1", "arm2")),
    ee_links=("arm1_ee", "arm2_ee"),
    key_points=(_key_points("arm1"), _key_points("arm2")),
    envelope_radius=0.05,
    safety_distance=0.15,
    task_axes=(0, 2),  # the paper's planar [x; y] is the world x-z plane
    q_lower=(-2.0,) * 8,
    q_upper=(2.0,) * 8,
    qdot_max=(2.0,) * 8,
    scenarios={
        # Section III-A-1: x1d = [0.45 + 0.1 sin t; 0.9 + 0.1 cos t], arm 2 holds its initial position
        "regulation": Scenario((_P2, -_P6, -_P6, -_P6, _P4, _P6, _P6, _P6),
                               lambda ee0: DualReference((ellipse((0.45, 0.9), (0, 0.1), (0.1, 0), 1.0),
                                                          fixed_point(ee0[1]))),
                               10.0, "arm 1 tracks a circle, arm 2 holds its hand still (Section III-A-1)"),
        # Section III-A-2 (and 3, 4): x1d = [0.4 - 0.1 sin t; 0.9 + 0.1 cos t], x2d = [-0.4 + 0.1 sin t; ...]
        "tracking": Scenario((_P2, -_P6, -_P6, -_P6, _P2, _P6, _P6, _P6),
                             lambda ee0: DualReference((ellipse((0.4, 0.9), (0, 0.1), (-0.1, 0), 1.0),
                                                        ellipse((-0.4, 0.9), (0, 0.1), (0.1, 0), 1.0))),
                             10.0, "both arms track circles (Section III-A-2 to 4)"),
    },
    nominal_q=(_P2, -_P6, -_P6, -_P6, _P2, _P6, _P6, _P6),
    random_spread=0.35,
    workspace=((-1.0, -0.1, 0.0), (1.0, 0.1, 1.5)),
    camera={"target": (0.0, 0.0, 0.85), "distance": 1.5, "yaw": 0.0, "pitch": -5.0},
)

register_robot(MODULAR, env_id="dualarm/Modular-v0")
# v1: the random tasks stay inside both arms' reach (v0 stays, unchanged, for reproduction)
register_robot(MODULAR, env_id="dualarm/Modular-v1", env_kwargs={"task": "random_within_reach", "whole_body": True})
