"""Spheres that contain every collision shape of each arm, derived from the URDF (not placed by hand).

For each link of an arm with collision geometry (capsules, cylinders, boxes, spheres; a link fixed to a
chain link counts as part of it), every shape is covered by spheres: a cylinder of radius r and length l
by n spheres centred along its axis at spacing s = l / n, of radius sqrt(r^2 + (s/2)^2) (a point at axial
offset <= s/2 from a centre and radial distance <= r is within it), n the fewest that keep the radius
at most R = max(the robot's envelope radius, 1.12 r); a capsule like the cylinder of length l + 2r that
contains it; a box by one sphere of its half-diagonal; a sphere by itself. Every point of every shape is then inside some sphere of its arm, so
two arms whose spheres are all apart cannot touch.

``ContactGate`` uses this to ask PyBullet for contacts only when contact is possible (the check stays
exact); a robot with a shape it cannot bound (a mesh) keeps asking every time.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
from numba import njit

from dualarm_env.kinematics import DualArmKinematics, KeyPoint, _rpy_matrix

MARGIN = 0.01  # m added to every radius: PyBullet's collision margins and single-precision link poses


def _origin(node):
    origin = node.find("origin") if node is not None else None
    xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()] if origin is not None else [0.0, 0.0, 0.0]
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()] if origin is not None else [0.0, 0.0, 0.0]
    return _rpy_matrix(rpy), np.array(xyz)


def _shape_spheres(geometry, target_radius: float):
    """Spheres (centre in the shape frame, radius) covering one URDF geometry, or None (a mesh)."""
    shape = geometry[0]
    if shape.tag in ("capsule", "cylinder"):
        r, length = float(shape.get("radius")), float(shape.get("length"))
        if shape.tag == "capsule":
            length += 2 * r  # the cylinder that contains the capsule
        R = max(target_radius, math.hypot(r, r / 2))
        n = max(1, math.ceil(length / (2 * math.sqrt(R * R - r * r))))
        s = length / n
        return [(np.array([0.0, 0.0, -length / 2 + s / 2 + i * s]), math.hypot(r, s / 2)) for i in range(n)]
    if shape.tag == "box":
        return [(np.zeros(3), 0.5 * float(np.linalg.norm([float(v) for v in shape.get("size").split()])))]
    if shape.tag == "sphere":
        return [(np.zeros(3), float(shape.get("radius")))]
    return None


def collision_spheres(robot):
    """Per arm: KeyPoints (sphere centres on chain links) and radii covering every collision shape of the
    arm's links; None if some shape cannot be bounded."""
    root = ET.parse(robot.urdf).getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    links = {link.get("name"): link for link in root.findall("link")}
    out = []
    for arm in range(2):
        chain, link = [], robot.ee_links[arm]
        while link in joints:
            chain.append(link)
            link = joints[link].find("parent").get("link")
        first = next(j.find("child").get("link") for j in joints.values() if j.get("name") == robot.arm_joints[arm][0])
        chain = set(chain[: chain.index(first) + 1])  # the arm's moving links
        points, radii = [], []
        for name, node in links.items():
            # walk up through fixed joints to the chain link carrying this one (its frame: R, t)
            R, t, carrier = np.eye(3), np.zeros(3), name
            while carrier not in chain and carrier in joints and joints[carrier].get("type") == "fixed":
                Rj, tj = _origin(joints[carrier])
                R, t = Rj @ R, Rj @ t + tj
                carrier = joints[carrier].find("parent").get("link")
            if carrier not in chain:
                continue  # not on this arm (the torso, the pedestal, the other arm)
            for collision in node.findall("collision"):
                spheres = _shape_spheres(collision.find("geometry"), robot.envelope_radius)
                if spheres is None:
                    return None
                Rs, ts = _origin(collision)
                for centre, radius in spheres:
                    points.append(KeyPoint(carrier, tuple(R @ (Rs @ centre + ts) + t)))
                    radii.append(radius)
        out.append((tuple(points), np.array(radii)))
    return out


@njit(cache=True)
def _apart(p1, r1, p2, r2, margin):
    """True if every sphere of arm 1 is more than ``margin`` away from every sphere of arm 2."""
    for k in range(r1.shape[0]):
        for m in range(r2.shape[0]):
            d = (p1[k + 1, 0] - p2[m + 1, 0]) ** 2 + (p1[k + 1, 1] - p2[m + 1, 1]) ** 2 + (p1[k + 1, 2] - p2[m + 1, 2]) ** 2
            reach = r1[k] + r2[m] + margin
            if d <= reach * reach:
                return False
    return True


class ContactGate:
    """``possible(q)``: False only when the arms' covering spheres are all apart (no contact can exist)."""

    def __init__(self, robot, margin: float = MARGIN):
        spheres = collision_spheres(robot)
        self.margin = margin
        if spheres is None:
            self.kinematics = None
            return
        (points1, self.r1), (points2, self.r2) = spheres
        self.kinematics = DualArmKinematics(robot.urdf, robot.arm_joints, robot.ee_links, (points1, points2))

    def possible(self, q) -> bool:
        if self.kinematics is None:
            return True
        n1 = self.kinematics.dofs[0]
        arm1, arm2 = self.kinematics.arms
        return not _apart(arm1.positions(q[:n1]), self.r1, arm2.positions(q[n1:]), self.r2, self.margin)
