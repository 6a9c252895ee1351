"""Numpy forward kinematics and point Jacobians of a dual-arm robot, read from its URDF.

The same URDF file that PyBullet loads is parsed here (joint origins, axes), so planners compute
positions and Jacobians (eq. 2, and J_1k, J_2l of eq. 5) without calling PyBullet. Only revolute and
fixed joints are supported: both robots of this library have nothing else.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit


def _rpy_matrix(rpy):
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    rotation: np.ndarray  # 3x3, origin rotation in the parent link frame
    translation: np.ndarray  # 3, origin translation in the parent link frame
    axis: np.ndarray  # unit axis in the joint frame
    lower: float
    upper: float
    velocity: float


def parse_urdf(path: str | Path) -> dict[str, UrdfJoint]:
    """Joints of a URDF file, keyed by child link name."""
    root = ET.parse(path).getroot()
    joints = {}
    for node in root.findall("joint"):
        origin = node.find("origin")
        xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()] if origin is not None else [0, 0, 0]
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()] if origin is not None else [0, 0, 0]
        axis_node = node.find("axis")
        axis = np.array([float(v) for v in axis_node.get("xyz").split()]) if axis_node is not None else np.array([1.0, 0, 0])
        limits = node.find("limit")
        limit = {} if limits is None else {key: float(value) for key, value in limits.attrib.items()}
        joint = UrdfJoint(
            name=node.get("name"),
            kind=node.get("type"),
            parent=node.find("parent").get("link"),
            child=node.find("child").get("link"),
            rotation=_rpy_matrix(rpy),
            translation=np.array(xyz, dtype=float),
            axis=axis / np.linalg.norm(axis),
            lower=limit.get("lower", -np.inf),
            upper=limit.get("upper", np.inf),
            velocity=limit.get("velocity", np.inf),
        )
        if joint.kind not in ("revolute", "fixed"):
            raise ValueError(f"joint {joint.name!r} has type {joint.kind!r}; supported: 'revolute', 'fixed'")
        joints[joint.child] = joint
    return joints


@dataclass(frozen=True)
class KeyPoint:
    """A point fixed in a link frame: the centre of one envelope sphere (Section II-B)."""

    link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class ArmState:
    """Kinematic quantities of one arm at one configuration (world frame, metres)."""

    ee: np.ndarray  # (3,) end-effector position x_i (eq. 1)
    ee_jacobian: np.ndarray  # (3, n) position Jacobian J_i (eq. 2)
    key_points: np.ndarray  # (a, 3) envelope-sphere centres A_i(k)
    key_jacobians: np.ndarray  # (a, 3, n) their Jacobians J_ik (eq. 5)
    joint_origins: np.ndarray  # (n, 3) world positions of the revolute joints (on their axes)
    key_frames: np.ndarray  # (a,) how many joints move each key point (the first f joints of the chain)


@njit(cache=True)
def _matmul3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _chain_points(q, fixed_R, fixed_p, axes, point_frames, point_local, pts, jac, want_jacobian, origins):
    """Forward pass along one chain: world positions of its points (and their Jacobians, eq. 5), and
    of its joints (``origins``, written when it has one row per joint).

    Frame 0 is the root; frame i + 1 follows revolute joint i. Scalar loops for numba: at these sizes
    numpy's per-call overhead, and even numba's BLAS-backed @ on 3x3 blocks, would dominate (measured
    12.5 us per Baxter arm with @, 2.6 us with loops).
    """
    n = q.shape[0]
    frames_R = np.empty((n + 1, 3, 3))
    frames_p = np.zeros((n + 1, 3))
    z = np.empty((n, 3))
    R = np.eye(3)
    p = np.zeros(3)
    tmp = np.empty((3, 3))
    rot = np.empty((3, 3))
    frames_R[0] = R
    for i in range(n):
        for a in range(3):
            p[a] += R[a, 0] * fixed_p[i, 0] + R[a, 1] * fixed_p[i, 1] + R[a, 2] * fixed_p[i, 2]
        _matmul3(R, fixed_R[i], tmp)
        R[:] = tmp
        x, y, w = axes[i, 0], axes[i, 1], axes[i, 2]
        for a in range(3):
            z[i, a] = R[a, 0] * x + R[a, 1] * y + R[a, 2] * w
        c, s_ = np.cos(q[i]), np.sin(q[i])
        t = 1.0 - c  # Rodrigues' rotation about the joint axis
        rot[0, 0], rot[0, 1], rot[0, 2] = t * x * x + c, t * x * y - s_ * w, t * x * w + s_ * y
        rot[1, 0], rot[1, 1], rot[1, 2] = t * x * y + s_ * w, t * y * y + c, t * y * w - s_ * x
        rot[2, 0], rot[2, 1], rot[2, 2] = t * x * w - s_ * y, t * y * w + s_ * x, t * w * w + c
        _matmul3(R, rot, tmp)
        R[:] = tmp
        frames_R[i + 1] = R
        frames_p[i + 1] = p
    if origins.shape[0] == n:
        origins[:] = frames_p[1:]
    for k in range(point_frames.shape[0]):
        f = point_frames[k]
        for a in range(3):
            pts[k, a] = frames_p[f, a] + (frames_R[f, a, 0] * point_local[k, 0] + frames_R[f, a, 1] * point_local[k, 1]
                                          + frames_R[f, a, 2] * point_local[k, 2])
        if want_jacobian:
            for i in range(n):
                if i < f:  # joint i moves the point: column z_i x (p_k - o_i), o_i = origin of frame i + 1
                    d0, d1, d2 = pts[k, 0] - frames_p[i + 1, 0], pts[k, 1] - frames_p[i + 1, 1], pts[k, 2] - frames_p[i + 1, 2]
                    jac[k, 0, i] = z[i, 1] * d2 - z[i, 2] * d1
                    jac[k, 1, i] = z[i, 2] * d0 - z[i, 0] * d2
                    jac[k, 2, i] = z[i, 0] * d1 - z[i, 1] * d0
                else:
                    jac[k, :, i] = 0.0


@njit(cache=True)
def _min_pair_distance(p1, p2, start1, stop1, start2, stop2):
    """Smallest distance between points p1[start1:stop1] and p2[start2:stop2]."""
    best = np.inf
    for k in range(start1, stop1):
        for m in range(start2, stop2):
            d = (p1[k, 0] - p2[m, 0]) ** 2 + (p1[k, 1] - p2[m, 1]) ** 2 + (p1[k, 2] - p2[m, 2]) ** 2
            best = min(best, d)
    return np.sqrt(best)


@njit(cache=True)
def _chain_points_batch(qs, fixed_R, fixed_p, axes, point_frames, point_local):
    out = np.empty((qs.shape[0], point_frames.shape[0], 3))
    dummy = np.empty((1, 3, 1))
    no_origins = np.empty((0, 3))
    for b in range(qs.shape[0]):
        _chain_points(qs[b], fixed_R, fixed_p, axes, point_frames, point_local, out[b], dummy, False, no_origins)
    return out


_NO_JACOBIAN = np.empty((1, 3, 1))
_NO_ORIGINS = np.empty((0, 3))


class ArmChain:
    """The serial chain from the URDF root to one arm's end effector, with that arm's key points.

    Fixed joints are folded into constant transforms at construction, so a forward pass costs one
    rotation per revolute joint; passes are batched over configurations (q of shape (B, n)).
    """

    def __init__(self, joints: dict[str, UrdfJoint], joint_names, ee_link: str, key_points):
        links = {j.child for j in joints.values()} | {j.parent for j in joints.values()}
        for link in [ee_link] + [kp.link for kp in key_points]:
            if link not in links:
                raise ValueError(f"link {link!r} is not in the URDF; known links: {sorted(links)}")
        path = []
        link = ee_link
        while link in joints:
            path.append(joints[link])
            link = joints[link].parent
        path.reverse()
        revolute = [j.name for j in path if j.kind == "revolute"]
        if revolute != list(joint_names):
            raise ValueError(f"the chain to {ee_link!r} has revolute joints {revolute}, expected {list(joint_names)}")
        self.n = len(revolute)
        # walk the path once: constant transform before each revolute joint, and where each link sits
        # relative to the frame after the last revolute joint before it (frame index s = 0 is the root)
        R, p, frame = np.eye(3), np.zeros(3), 0
        fixed, axes = [], []
        link_pose = {path[0].parent: (0, np.eye(3), np.zeros(3))}
        for joint in path:
            p = p + R @ joint.translation
            R = R @ joint.rotation
            if joint.kind == "revolute":
                fixed.append((R, p))
                axes.append(joint.axis)
                R, p, frame = np.eye(3), np.zeros(3), frame + 1
            link_pose[joint.child] = (frame, R, p)
        for kp in key_points:
            if kp.link not in link_pose:
                raise ValueError(f"key-point link {kp.link!r} is not on the chain to {ee_link!r}")

        def anchor(link, offset):
            frame, R, p = link_pose[link]
            return frame, p + R @ np.asarray(offset, dtype=float)

        anchors = [anchor(ee_link, (0, 0, 0))] + [anchor(kp.link, kp.offset) for kp in key_points]
        self._point_frames = np.array([a[0] for a in anchors], dtype=np.int64)  # point 0: the end effector
        self._point_local = np.array([a[1] for a in anchors])
        self._fixed_R = np.array([f[0] for f in fixed])
        self._fixed_p = np.array([f[1] for f in fixed])
        self._axes = np.array(axes, dtype=float)
        self.lower = np.array([j.lower for j in path if j.kind == "revolute"])
        self.upper = np.array([j.upper for j in path if j.kind == "revolute"])
        self.velocity = np.array([j.velocity for j in path if j.kind == "revolute"])

    def _args(self):
        return self._fixed_R, self._fixed_p, self._axes, self._point_frames, self._point_local

    def points(self, q):
        """World positions (B, 1 + a, 3) of the end effector and the key points for q of shape (B, n)."""
        return _chain_points_batch(np.ascontiguousarray(q, dtype=float), *self._args())

    def positions(self, q: np.ndarray) -> np.ndarray:
        """(1 + a, 3): the end effector then the key points, without Jacobians."""
        pts = np.empty((len(self._point_frames), 3))
        _chain_points(q, *self._args(), pts, _NO_JACOBIAN, False, _NO_ORIGINS)
        return pts

    def state(self, q: np.ndarray) -> ArmState:
        count = len(self._point_frames)
        pts, jac, origins = np.empty((count, 3)), np.empty((count, 3, self.n)), np.empty((self.n, 3))
        _chain_points(np.ascontiguousarray(q, dtype=float), *self._args(), pts, jac, True, origins)
        return ArmState(pts[0], jac[0], pts[1:], jac[1:], origins, self._point_frames[1:])


@dataclass
class DualArmState:
    """Both arms at one configuration q = [q1; q2]."""

    q: np.ndarray
    arms: tuple[ArmState, ArmState]

    @property
    def ee(self) -> np.ndarray:
        """(2, 3) end-effector positions."""
        return np.stack([a.ee for a in self.arms])

    def pair_vectors(self) -> np.ndarray:
        """(a, b, 3) vectors A_1(k) - A_2(l) between all key-point pairs (eq. 5)."""
        return self.arms[0].key_points[:, None, :] - self.arms[1].key_points[None, :, :]

    def pair_distances(self) -> np.ndarray:
        """(a, b) distances ||A_1(k) A_2(l)|| between all key-point pairs."""
        return np.linalg.norm(self.pair_vectors(), axis=-1)

    def min_distance(self, a: int | None = None, b: int | None = None) -> float:
        """Smallest distance between the first ``a`` key points of arm 1 and the first ``b`` of arm 2."""
        p1, p2 = self.arms[0].key_points, self.arms[1].key_points
        a = p1.shape[0] if a is None else a
        b = p2.shape[0] if b is None else b
        return float(_min_pair_distance(p1, p2, 0, a, 0, b))


class DualArmKinematics:
    """Forward kinematics of both arms of one URDF; q is ordered [arm-1 joints, arm-2 joints].

    ``state(q)`` remembers its last answer: the env's per-substep check and the shield's next filter
    call ask for the same configuration, and then share one evaluation. States are read-only by
    convention (their arrays are not copied).
    """

    def __init__(self, urdf: str | Path, arm_joints, ee_links, key_points):
        joints = parse_urdf(urdf)
        self.arms = tuple(ArmChain(joints, arm_joints[i], ee_links[i], key_points[i]) for i in range(2))
        self.dofs = tuple(arm.n for arm in self.arms)
        self.n = sum(self.dofs)
        self._last: tuple[bytes, DualArmState] | None = None

    def points(self, q):
        """End effectors (B, 2, 3) and key points (B, 2, a, 3) for configurations q of shape (B, n)."""
        n1 = self.dofs[0]
        p1, p2 = self.arms[0].points(q[:, :n1]), self.arms[1].points(q[:, n1:])
        return np.stack([p1[:, 0], p2[:, 0]], 1), np.stack([p1[:, 1:], p2[:, 1:]], 1)

    def min_distance(self, q) -> float:
        """Smallest key-point distance between the arms at q (no Jacobians: the env's per-substep check)."""
        q = np.asarray(q, dtype=float)
        n1 = self.dofs[0]
        p1, p2 = self.arms[0].positions(q[:n1]), self.arms[1].positions(q[n1:])
        return float(_min_pair_distance(p1, p2, 1, p1.shape[0], 1, p2.shape[0]))  # row 0: the end effector

    def state(self, q) -> DualArmState:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"q must have shape ({self.n},), got {q.shape}")
        key = q.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        n1 = self.dofs[0]
        state = DualArmState(q.copy(), (self.arms[0].state(q[:n1]), self.arms[1].state(q[n1:])))
        self._last = (key, state)
        return state
