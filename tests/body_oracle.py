"""An independent judge of whole-body contacts: its own PyBullet client, the robot loaded from its URDF with
exactly the pairs a whole-body env checks enabled (every link of arm 1 against every link of arm 2, and the
collision model's checked pairs), each obstacle built here from its dict. It shares no code with the env's
simulator, monitor or gate: it answers from PyBullet's contact points alone."""

import numpy as np
import pybullet as p
from pybullet_utils import bullet_client


class BodyOracle:
    def __init__(self, robot, checked_pairs=(), obstacles=()):
        self.client = bullet_client.BulletClient(connection_mode=p.DIRECT)
        c = self.client
        flags = p.URDF_USE_SELF_COLLISION
        for name in robot.urdf_flags:
            flags |= getattr(p, name)
        self.body = c.loadURDF(str(robot.urdf), useFixedBase=True, flags=flags)
        names = {-1: c.getBodyInfo(self.body)[0].decode()}
        parent, joints = {}, {}
        for j in range(c.getNumJoints(self.body)):
            info = c.getJointInfo(self.body, j)
            names[j], parent[j], joints[info[1].decode()] = info[12].decode(), info[16], j
        index = {name: link for link, name in names.items()}
        self.joints = [joints[name] for arm in robot.arm_joints for name in arm]
        first = (self.joints[0], self.joints[len(robot.arm_joints[0])])

        def arm_of(link):
            while link != -1:
                if link in first:
                    return first.index(link)
                link = parent[link]
            return None

        arms = {link: arm_of(link) for link in names}
        self.kind = {}
        for a in names:
            for b in names:
                if a < b:
                    c.setCollisionFilterPair(self.body, self.body, a, b, 0)
                    if {arms[a], arms[b]} == {0, 1}:
                        c.setCollisionFilterPair(self.body, self.body, a, b, 1)
                        self.kind[(a, b)] = "collision"
        for a, b in checked_pairs:
            i, j = sorted((index[a], index[b]))
            c.setCollisionFilterPair(self.body, self.body, i, j, 1)
            self.kind[(i, j)] = "body_collision"
        self.obstacles = [self._obstacle(spec) for spec in obstacles]
        for obstacle in self.obstacles:
            for link in names:
                if arms[link] is None:
                    c.setCollisionFilterPair(self.body, obstacle, link, -1, 0)
        self.names = names

    def _obstacle(self, spec):
        c, shape = self.client, spec["shape"]
        orientation = [0, 0, 0, 1]
        if shape == "box":
            col = c.createCollisionShape(p.GEOM_BOX, halfExtents=list(spec["half_extents"]))
            position = list(spec["position"])
            orientation = list(c.getQuaternionFromEuler(spec.get("rpy", (0, 0, 0))))
        elif shape == "sphere":
            col = c.createCollisionShape(p.GEOM_SPHERE, radius=spec["radius"])
            position = list(spec["position"])
        elif shape == "capsule":
            a, b = np.array(spec["start"], dtype=float), np.array(spec["end"], dtype=float)
            col = c.createCollisionShape(p.GEOM_CAPSULE, radius=spec["radius"], height=float(np.linalg.norm(b - a)))
            position = ((a + b) / 2).tolist()
            z = (b - a) / np.linalg.norm(b - a)
            axis = np.cross([0, 0, 1.0], z)
            angle = np.arccos(np.clip(z[2], -1, 1))
            orientation = [0, 0, 0, 1] if np.linalg.norm(axis) < 1e-12 else list(
                c.getQuaternionFromAxisAngle(axis / np.linalg.norm(axis), angle))
        else:
            n = np.array(spec["normal"], dtype=float)
            n /= np.linalg.norm(n)
            col = c.createCollisionShape(p.GEOM_PLANE, planeNormal=n.tolist())
            position = list(spec.get("point", (0, 0, 0)))
        return c.createMultiBody(0.0, col, -1, position, orientation)

    def contacts(self, q) -> dict:
        """kind -> deepest penetration (m, > 0) at joint angles q, over the enabled pairs and the obstacles."""
        for j, value in zip(self.joints, q):
            self.client.resetJointState(self.body, j, float(value))
        self.client.performCollisionDetection()
        out = {}
        for cp in self.client.getContactPoints(self.body):
            if cp[8] >= 0:
                continue
            if cp[2] != self.body:
                kind = "obstacle_collision"
            else:
                kind = self.kind.get(tuple(sorted((cp[3], cp[4]))))
                if kind is None:
                    continue
            out[kind] = max(out.get(kind, 0.0), -cp[8])
        return out

    def closest_between_arms(self, q) -> float:
        """The smallest signed distance (m, < 0: penetration) between a link of arm 1 and one of arm 2 at q,
        as far as 5 cm (beyond: inf)."""
        for j, value in zip(self.joints, q):
            self.client.resetJointState(self.body, j, float(value))
        best = np.inf
        for (a, b), kind in self.kind.items():
            if kind == "collision":
                for cp in self.client.getClosestPoints(self.body, self.body, 0.05, a, b):
                    best = min(best, cp[8])
        return best

    def close(self):
        self.client.disconnect()
