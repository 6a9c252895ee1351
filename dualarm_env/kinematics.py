"""Numpy forward kinematics and point Jacobians of a dual-arm robot, read from its URDF.

The same URDF file that PyBullet loads is parsed here (joint origins, axes), so planners compute
positions and Jacobians (eq. 2, and J_1k, J_2l of eq. 5) without calling PyBullet. An arm's chain (root
to end effector) may hold only revolute and fixed joints; joints of other types elsewhere in the file (a
gripper's prismatic fingers) are read and left alone.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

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
    axis: np.ndarray  # unit axis in the joint frame (zeros where the URDF gives a zero one)
    lower: float
    upper: float
    velocity: float


def parse_urdf(path: str | Path) -> dict[str, UrdfJoint]:
    """Joints of a URDF file, keyed by child link name, of every type (``ArmChain`` checks its own).

    The axis is normalised; a zero one (pybullet_data's Panda gives its fixed ``panda_joint8`` one) is kept
    as zeros: meaningless on a fixed joint, refused on an arm's revolute joint by ``ArmChain``.
    """
    root = ET.parse(path).getroot()
    joints = {}
    for node in root.findall("joint"):
        name, parent, child = node.get("name"), node.find("parent"), node.find("child")
        if parent is None or child is None or parent.get("link") is None or child.get("link") is None:
            raise ValueError(f"joint {name!r} of {path} needs a <parent link=...> and a <child link=...>")
        origin = node.find("origin")
        xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()] if origin is not None else [0, 0, 0]
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()] if origin is not None else [0, 0, 0]
        axis_node = node.find("axis")
        axis = np.array([float(v) for v in axis_node.get("xyz", "1 0 0").split()]) if axis_node is not None \
            else np.array([1.0, 0, 0])
        norm = float(np.linalg.norm(axis))
        limits = node.find("limit")
        limit = {} if limits is None else {key: float(value) for key, value in limits.attrib.items()}
        joint = UrdfJoint(
            name=name,
            kind="revolute" if node.get("type") == "continuous" else node.get("type"),  # continuous: no limits
            parent=parent.get("link"),
            child=child.get("link"),
            rotation=_rpy_matrix(rpy),
            translation=np.array(xyz, dtype=float),
            axis=axis / norm if np.isfinite(norm) and norm > 0 else axis,
            lower=limit.get("lower", -np.inf),
            upper=limit.get("upper", np.inf),
            velocity=limit.get("velocity", np.inf),
        )
        joints[joint.child] = joint
    return joints


CHAIN_JOINT_TYPES = ("revolute", "fixed")  # what an arm's chain may hold


@dataclass(frozen=True)
class KeyPoint:
    """A point fixed in a link frame: the centre of one envelope sphere (Section II-B)."""

    link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


class ArmState:
    """Kinematic quantities of one arm at one configuration (world frame, metres).

    Positions come from one forward pass; the Jacobians (eq. 2, 5) are built from them on first use,
    so a check that needs no Jacobian (the shield's certified pre-screen far from contact) costs none.
    """

    __slots__ = ("_jacobians", "ee", "joint_axes", "joint_counts", "joint_origins", "key_joint_counts", "key_points",
                 "points")

    def __init__(self, points, joint_origins, joint_axes, joint_counts):
        self.points = points  # (1 + a, 3): the end effector, then the key points
        self.joint_origins = joint_origins  # (n, 3) world positions of the revolute joints (on their axes)
        self.joint_axes = joint_axes  # (n, 3) their unit axes in the world frame
        self.joint_counts = joint_counts  # (1 + a,) how many joints move each point (the first f of the chain)
        self.ee = points[0]  # (3,) end-effector position x_i (eq. 1)
        self.key_points = points[1:]  # (a, 3) envelope-sphere centres A_i(k)
        self.key_joint_counts = joint_counts[1:]
        self._jacobians = None

    @property
    def frames(self) -> np.ndarray:
        """Deprecated name of ``joint_counts``."""
        warnings.warn("ArmState.frames is deprecated: use joint_counts", DeprecationWarning, stacklevel=2)
        return self.joint_counts

    @property
    def key_frames(self) -> np.ndarray:
        """Deprecated name of ``key_joint_counts``."""
        warnings.warn("ArmState.key_frames is deprecated: use key_joint_counts", DeprecationWarning, stacklevel=2)
        return self.key_joint_counts

    @property
    def jacobians(self) -> np.ndarray:
        """(1 + a, 3, n) position Jacobians of the end effector and the key points."""
        if self._jacobians is None:
            self._jacobians = _point_jacobians(self.points, self.joint_origins, self.joint_axes, self.joint_counts)
        return self._jacobians

    @property
    def ee_jacobian(self) -> np.ndarray:
        """(3, n) position Jacobian J_i (eq. 2)."""
        return self.jacobians[0]

    @property
    def key_jacobians(self) -> np.ndarray:
        """(a, 3, n) the key points' Jacobians J_ik (eq. 5)."""
        return self.jacobians[1:]


@njit(cache=True)
def _point_jacobians(points, origins, axes, frames):
    """Column i of point k's Jacobian: z_i x (p_k - o_i) for the f_k joints that move it, else 0."""
    n = origins.shape[0]
    jac = np.zeros((points.shape[0], 3, n))
    for k in range(points.shape[0]):
        for i in range(frames[k]):
            d0, d1, d2 = points[k, 0] - origins[i, 0], points[k, 1] - origins[i, 1], points[k, 2] - origins[i, 2]
            jac[k, 0, i] = axes[i, 1] * d2 - axes[i, 2] * d1
            jac[k, 1, i] = axes[i, 2] * d0 - axes[i, 0] * d2
            jac[k, 2, i] = axes[i, 0] * d1 - axes[i, 1] * d0
    return jac


@njit(cache=True)
def _matmul3(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _chain_points(q, fixed_R, fixed_p, axes, point_frames, point_local, pts, origins, world_axes):
    """Forward pass along one chain: world positions of its points, and of its joints and their axes
    (``origins``, ``world_axes``, written when they have one row per joint; ``_point_jacobians`` builds
    the Jacobians of eq. 5 from them).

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
    if world_axes.shape[0] == n:
        world_axes[:] = z
    for k in range(point_frames.shape[0]):
        f = point_frames[k]
        for a in range(3):
            pts[k, a] = frames_p[f, a] + (frames_R[f, a, 0] * point_local[k, 0] + frames_R[f, a, 1] * point_local[k, 1]
                                          + frames_R[f, a, 2] * point_local[k, 2])


@njit(cache=True)
def _two_chains(q, n1, fR1, fp1, ax1, pf1, pl1, fR2, fp2, ax2, pf2, pl2):
    """Both arms' points, joint origins and joint axes in one call (one dispatch, not two)."""
    n2 = q.shape[0] - n1
    p1, o1, z1 = np.empty((pf1.shape[0], 3)), np.empty((n1, 3)), np.empty((n1, 3))
    p2, o2, z2 = np.empty((pf2.shape[0], 3)), np.empty((n2, 3)), np.empty((n2, 3))
    _chain_points(q[:n1], fR1, fp1, ax1, pf1, pl1, p1, o1, z1)
    _chain_points(q[n1:], fR2, fp2, ax2, pf2, pl2, p2, o2, z2)
    return p1, o1, z1, p2, o2, z2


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
    no_origins = np.empty((0, 3))
    for b in range(qs.shape[0]):
        _chain_points(qs[b], fixed_R, fixed_p, axes, point_frames, point_local, out[b], no_origins, no_origins)
    return out


_NO_ORIGINS = np.empty((0, 3))


class ArmChain:
    """The serial chain from the URDF root to one arm's end effector, with that arm's key points.

    Fixed joints are folded into constant transforms at construction, so a forward pass costs one
    rotation per revolute joint; passes are batched over configurations (q of shape (B, n)).
    """

    def __init__(self, joints: dict[str, UrdfJoint], joint_names, ee_link: str, key_points, arm: int | None = None):
        # errors name the argument as DualArmKinematics (and RobotSpec) call it: arm_joints[arm][i], ...
        tag = "" if arm is None else f"[{arm}]"
        links = {j.child for j in joints.values()} | {j.parent for j in joints.values()}
        if ee_link not in links:
            raise ValueError(f"ee_links{tag} {ee_link!r} is not a link of the URDF; known links: {sorted(links)}")
        for k, kp in enumerate(key_points):
            if kp.link not in links:
                raise ValueError(f"key_points{tag}[{k}] link {kp.link!r} is not a link of the URDF; known links: "
                                 f"{sorted(links)}")
        by_name = {j.name: j for j in joints.values()}
        for i, name in enumerate(joint_names):
            joint = by_name.get(name)
            if joint is None:
                raise ValueError(f"arm_joints{tag}[{i}] {name!r} is not a joint of the URDF; known joints: "
                                 f"{sorted(map(str, by_name))}")
            if joint.kind != "revolute":
                raise ValueError(f"arm_joints{tag}[{i}] {name!r} must be a revolute joint, got type {joint.kind!r}")
            if not (np.all(np.isfinite(joint.axis)) and np.any(joint.axis)):
                raise ValueError(f"arm_joints{tag}[{i}] {name!r} is a revolute joint with axis {joint.axis.tolist()}: "
                                 "its <axis xyz> must be a finite non-zero vector")
        path = []
        link = ee_link
        while link in joints:
            if len(path) > len(joints):
                raise ValueError(f"the URDF's joints above ee_links{tag} {ee_link!r} form a loop")
            path.append(joints[link])
            link = joints[link].parent
        path.reverse()
        for joint in path:
            if joint.kind not in CHAIN_JOINT_TYPES:
                raise ValueError(f"the chain to ee_links{tag} {ee_link!r} passes joint {joint.name!r} of type "
                                 f"{joint.kind!r}; an arm's chain may hold only {CHAIN_JOINT_TYPES} joints")
        revolute = [j.name for j in path if j.kind == "revolute"]
        if revolute != list(joint_names):
            raise ValueError(f"arm_joints{tag} must be the revolute joints of the chain to ee_links{tag} {ee_link!r}, "
                             f"root first, {revolute}, got {list(joint_names)}")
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
        for k, kp in enumerate(key_points):
            if kp.link not in link_pose:
                raise ValueError(f"key_points{tag}[{k}] link {kp.link!r} is not on the chain to ee_links{tag} "
                                 f"{ee_link!r} (its links: {list(link_pose)})")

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
        _chain_points(q, *self._args(), pts, _NO_ORIGINS, _NO_ORIGINS)
        return pts

    def reach(self) -> tuple[np.ndarray, float]:
        """(shoulder, radius): the first joint's origin (fixed in the world) and an upper bound on the hand's
        distance from it, whatever q: the constant distances between successive joint origins and from the
        last one to the hand, summed. A target farther than ``radius`` is out of the arm's reach."""
        state = self.state(np.zeros(self.n))
        chain = np.vstack([state.joint_origins, state.ee])
        return state.joint_origins[0].copy(), float(np.linalg.norm(np.diff(chain, axis=0), axis=1).sum())

    def state(self, q: np.ndarray) -> ArmState:
        pts, origins, axes = np.empty((len(self._point_frames), 3)), np.empty((self.n, 3)), np.empty((self.n, 3))
        _chain_points(np.ascontiguousarray(q, dtype=float), *self._args(), pts, origins, axes)
        return ArmState(pts, origins, axes, self._point_frames)


class ChainArrays(NamedTuple):
    """Both arms' chains as the compiled kernels read them (``_chain_points``; batch.py, planners'
    batched shield): arm 1's joint count, then per arm its fixed rotations and translations, joint axes,
    point frames and point offsets (``ArmChain``). Flat, because numba's parallel loops take no nesting."""

    n1: int
    fixed_R1: np.ndarray
    fixed_p1: np.ndarray
    axes1: np.ndarray
    point_frames1: np.ndarray
    point_local1: np.ndarray
    fixed_R2: np.ndarray
    fixed_p2: np.ndarray
    axes2: np.ndarray
    point_frames2: np.ndarray
    point_local2: np.ndarray

    def same(self, other: ChainArrays) -> bool:
        """Whether ``other`` is the same chain, array for array."""
        return self is other or all(np.array_equal(x, y) for x, y in zip(self, other))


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
        p1, p2 = self.arms[0].points, self.arms[1].points  # row 0: the end effector
        a = p1.shape[0] - 1 if a is None else a
        b = p2.shape[0] - 1 if b is None else b
        return float(_min_pair_distance(p1, p2, 1, 1 + a, 1, 1 + b))


class DualArmKinematics:
    """Forward kinematics of both arms of one URDF; q is ordered [arm-1 joints, arm-2 joints].

    ``state(q)`` remembers its last answer: the env's per-substep check and the shield's next filter
    call ask for the same configuration, and then share one evaluation. States are read-only by
    convention (their arrays are not copied).
    """

    def __init__(self, urdf: str | Path, arm_joints, ee_links, key_points):
        joints = parse_urdf(urdf)
        self.arms = tuple(ArmChain(joints, arm_joints[i], ee_links[i], key_points[i], arm=i) for i in range(2))
        self.dofs = tuple(arm.n for arm in self.arms)
        self.n = sum(self.dofs)
        self._last: tuple[bytes, DualArmState] | None = None
        #: both chains as the compiled kernels take them
        self.chain_arrays = ChainArrays(self.dofs[0], *self.arms[0]._args(), *self.arms[1]._args())

    @property
    def _chain_args(self) -> ChainArrays:  # the name before ChainArrays
        return self.chain_arrays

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
        arm1, arm2 = self.arms
        p1, o1, z1, p2, o2, z2 = _two_chains(q, *self.chain_arrays)
        state = DualArmState(q.copy(), (ArmState(p1, o1, z1, arm1._point_frames),
                                        ArmState(p2, o2, z2, arm2._point_frames)))
        self._last = (key, state)
        return state
