"""Bring your own robot: two KUKA LBR iiwa 7 arms from pybullet_data, 0.8 m apart, in one module.

    python -m train --import examples.dual_iiwa --env dualarm/DualIiwa-v0 --algo ppo --shield rnn
    python -m evaluate --import examples.dual_iiwa --robot dual_iiwa

Importing this module writes the combined URDF (both arms, meshes from pybullet_data) to a cache folder
and registers the robot with ``register_robot``. The iiwa's collision shapes are meshes: the library
derives the spheres that cover them (PyBullet collides each mesh as its convex hull) when the robot is
registered, and the shield keeps every pair of them apart, not only the key points below.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pybullet_data

from dualarm_env import RobotSpec, Scenario, register_robot
from dualarm_env.kinematics import KeyPoint
from dualarm_env.references import DualReference, ellipse, fixed_point
from planners import PlannerParameters, register_robot_parameters

ENV_ID = "dualarm/DualIiwa-v0"
SOURCE = Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
ARMS = ("a", "b")
MOUNTS = {"a": (-0.4, 0.0), "b": (0.4, 3.141592653589793)}  # x (m) and yaw (rad): the arms face each other
JOINTS = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))


def combined_urdf(folder: str | Path | None = None) -> Path:
    """Both arms in one URDF (links and joints prefixed ``a_``, ``b_``), written once; its path."""
    source = ET.parse(SOURCE).getroot()
    robot = ET.Element("robot", name="dual_iiwa")
    ET.SubElement(robot, "link", name="world")
    for arm in ARMS:
        for node in source:
            if node.tag not in ("link", "joint"):
                continue
            node = ET.fromstring(ET.tostring(node))  # a copy
            node.set("name", f"{arm}_{node.get('name')}")
            for ref in node.iter():
                if ref.tag in ("parent", "child"):
                    ref.set("link", f"{arm}_{ref.get('link')}")
                if ref.tag == "mesh":
                    ref.set("filename", str(SOURCE.parent / ref.get("filename")))
            robot.append(node)
        x, yaw = MOUNTS[arm]
        mount = ET.SubElement(robot, "joint", name=f"{arm}_mount", type="fixed")
        ET.SubElement(mount, "parent", link="world")
        ET.SubElement(mount, "child", link=f"{arm}_lbr_iiwa_link_0")
        ET.SubElement(mount, "origin", xyz=f"{x} 0 0", rpy=f"0 0 {yaw}")
    text = ET.tostring(robot, encoding="unicode", xml_declaration=True)
    folder = Path(folder or Path(tempfile.gettempdir()) / "dualarm")
    path = folder / "dual_iiwa.urdf"
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        folder.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        partial.write_text(text, encoding="utf-8")
        partial.replace(path)  # atomic: concurrent processes never read half a file
    return path


def urdf_limits():
    """The URDF's angle limits of both arms (rad), and 1.5 rad/s for every joint."""
    joints = {j.get("name"): j.find("limit") for j in ET.parse(SOURCE).getroot().iter("joint")}
    lower = tuple(float(joints[name].get("lower")) for name in JOINTS) * 2
    upper = tuple(float(joints[name].get("upper")) for name in JOINTS) * 2
    return lower, upper, (1.5,) * 14


def key_points(arm: str) -> tuple:
    """Six per arm: elbow, forearm, wrist, flange, and two along the upper arm (offsets in each link's frame)."""
    links = ((3, (0, 0, 0)), (3, (0, 0, 0.2)), (4, (0, 0, 0.1)), (5, (0, 0, 0)), (5, (0, 0, 0.2)), (7, (0, 0, 0)))
    return tuple(KeyPoint(f"{arm}_lbr_iiwa_link_{i}", offset) for i, offset in links)


# both arms reach forward (+y), hands 0.34 m apart; arm b turned by pi about z: mirrored angles
NOMINAL_Q = (1.2, 0.6, 0.0, -1.4, 0.0, 0.8, 0.0) + (-1.2, 0.6, 0.0, -1.4, 0.0, 0.8, 0.0)
Q_LOWER, Q_UPPER, QDOT_MAX = urdf_limits()

DUAL_IIWA = RobotSpec(
    name="dual_iiwa",
    urdf=combined_urdf(),
    arm_joints=tuple(tuple(f"{arm}_{name}" for name in JOINTS) for arm in ARMS),
    ee_links=("a_lbr_iiwa_link_7", "b_lbr_iiwa_link_7"),
    key_points=(key_points("a"), key_points("b")),
    envelope_radius=0.06,
    safety_distance=0.15,
    task_axes=(0, 1, 2),
    q_lower=Q_LOWER,
    q_upper=Q_UPPER,
    qdot_max=QDOT_MAX,
    scenarios={
        "circle": Scenario(NOMINAL_Q, lambda ee0: DualReference((ellipse(ee0[0] - (0, 0.1, 0), (0, 0.1, 0), (0, 0, 0.1), 0.5),
                                                                 fixed_point(ee0[1]))),
                           10.0, "arm a circles in a vertical plane, arm b holds its hand still"),
    },
    nominal_q=NOMINAL_Q,
    random_spread=0.4,
    workspace=((-1.5, -1.5, -0.5), (1.5, 1.5, 1.8)),
    camera={"target": (0.0, 0.0, 0.6), "distance": 2.2, "yaw": 30.0, "pitch": -20.0},
)

register_robot(DUAL_IIWA, env_id=ENV_ID, overwrite=True)
# the planner's gains and the dynamic-mode shield's motor model go by the robot's name (the defaults, stated)
register_robot_parameters("dual_iiwa", PlannerParameters(), motor_acceleration=20.0, overwrite=True)
