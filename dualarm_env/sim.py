"""The PyBullet side of an environment: one client per instance, the robot, contacts, rendering.

PyBullet is the world here (physics in dynamic mode, contact detection, pictures); the planners never
call it. Contacts between a link of arm 1 and a link of arm 2 are enabled; with a ``CollisionWorld``
(dualarm_env/body.py) also its checked pairs (an arm against a fixed link, two links of one arm), and its
obstacles are bodies of their own. Every other pair is filtered out, so a contact is always one the
monitor counts, of the kind ``contact_kinds`` names.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

import numpy as np


@contextlib.contextmanager
def silenced_output(fds=(1, 2)):
    """Silence what C code prints to the process's stdout and stderr (PyBullet's build-time banner on
    import, ``argv[0]=`` on connect); Python's own output is untouched outside the block."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(fd) for fd in fds]
    except (OSError, ValueError, AttributeError):  # no real file descriptors (some notebooks): nothing to do
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    for fd in fds:
        os.dup2(devnull, fd)
    try:
        yield
    finally:
        for fd, copy in zip(fds, saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with silenced_output():
    import pybullet as p
    from pybullet_utils import bullet_client

from dualarm_env.robots.spec import TARGET_COLOURS, RobotSpec

_gui_owner = None  # PyBullet allows one GUI connection per process
# dynamic mode: PyBullet's default 50 leaves the modular robot's distal joints up to 0.2 rad/s off their
# velocity command; 200 bring every joint within 0.02 (tests/test_motor_model.py)
SOLVER_ITERATIONS = 200
FAR = 10.0  # m: the frames' far clipping plane
_UNSEEN = (0.0, 0.0, -10 * FAR)  # where a marker not drawn waits: beyond the far plane of every camera


class BulletSim:
    """One PyBullet client holding one dual-arm robot."""

    def __init__(self, robot: RobotSpec, physics_dt: float, gui: bool = False, dynamic: bool = False,
                 gravity: bool = True, world=None):
        global _gui_owner
        if gui and _gui_owner is not None:
            raise RuntimeError(
                "a PyBullet GUI is already open in this process (PyBullet allows one): close that env "
                "first, or use render_mode='rgb_array'"
            )
        with silenced_output():
            self.client = bullet_client.BulletClient(connection_mode=p.GUI if gui else p.DIRECT)
        self.gui = gui
        if gui:
            _gui_owner = self
            self.client.configureDebugVisualizer(p.COV_ENABLE_GUI, 0)
        self.robot = robot
        self.dynamic = dynamic
        self.client.setTimeStep(physics_dt)
        self.client.setGravity(0, 0, -9.81 if dynamic and gravity else 0.0)  # no gravity: compensated
        if dynamic:  # the velocity motors are constraints, solved iteratively: enough passes to follow them
            self.client.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS)
        flags = p.URDF_USE_SELF_COLLISION | p.URDF_USE_INERTIA_FROM_FILE
        for name in robot.urdf_flags:
            flags |= getattr(p, name)
        self.body = self.client.loadURDF(str(robot.urdf), useFixedBase=True, flags=flags)
        names = {}
        children = {}
        self.link_names = {-1: self.client.getBodyInfo(self.body)[0].decode()}
        for j in range(self.client.getNumJoints(self.body)):
            info = self.client.getJointInfo(self.body, j)
            names[info[1].decode()] = j
            children[j] = info[16]  # parent link index
            self.link_names[j] = info[12].decode()
        self.joint_indices = [names[name] for arm in robot.arm_joints for name in arm]
        self._id = self.client._client  # hot paths call pybullet directly: BulletClient adds ~2 us a call
        self._efforts = np.array([self.client.getJointInfo(self.body, j)[10] for j in self.joint_indices])
        #: the motors' efforts are the URDF's times this (model_errors.py)
        self.effort_scale = 1.0
        self._hold_other_joints_at_zero()
        self._filter_to_arm_pairs(children)
        self._kinds = {}  # (link, link) -> violation kind, for the pairs a contact may come from
        for a in self.arm_links[0]:
            for b in self.arm_links[1]:
                self._kinds[(min(a, b), max(a, b))] = "collision"
        self.obstacle_ids = ()
        if world is not None:
            self._enable_world_pairs(world)
            self.obstacle_ids = tuple(self._load_obstacle(item) for item in world.obstacles)
            on_arms = set(self.arm_links[0]) | set(self.arm_links[1])
            for obstacle in self.obstacle_ids:  # a fixed link on or in an obstacle (a base on its table) is no contact
                for link in self.link_names:
                    if link not in on_arms:
                        self.client.setCollisionFilterPair(self.body, obstacle, link, -1, 0)
        self._closed = False
        self._pending = None
        self.physics_steps, self.physics_seconds = 0, 0.0  # dynamic mode: PyBullet's physics steps, their time

    def _hold_other_joints_at_zero(self):
        """Joints that move but are not arm joints (a gripper's fingers, a slider) stay at zero, where the
        kinematics and the covering spheres (envelope.py) place their links: position motors in dynamic
        mode (kinematic mode never moves them)."""
        held = [j for j in range(self.client.getNumJoints(self.body))
                if j not in self.joint_indices and self.client.getJointInfo(self.body, j)[2] != p.JOINT_FIXED]
        if held and self.dynamic:
            forces = [max(self.client.getJointInfo(self.body, j)[10], 100.0) for j in held]
            self.client.setJointMotorControlArray(self.body, held, p.POSITION_CONTROL, targetPositions=[0.0] * len(held),
                                                  forces=forces)

    def _filter_to_arm_pairs(self, parent_of):
        """Enable collisions only between links of arm 1 and links of arm 2."""
        arm_of = {-1: None}
        first = {self.joint_indices[0]: 0, self.joint_indices[self.robot.kinematics.dofs[0]]: 1}
        for link in sorted(parent_of):
            arm_of[link] = first.get(link, arm_of.get(parent_of[link]))
        links = sorted(arm_of)
        for i, a in enumerate(links):
            for b in links[i + 1 :]:
                enable = {arm_of[a], arm_of[b]} == {0, 1}
                self.client.setCollisionFilterPair(self.body, self.body, a, b, int(enable))
        self.arm_links = tuple(tuple(lk for lk in links if arm_of[lk] == k) for k in (0, 1))

    def _enable_world_pairs(self, world):
        """Enable the collision model's checked pairs (dualarm_env/body.py) beside arm against arm."""
        if world.model is None:
            return
        index = {name: link for link, name in self.link_names.items()}
        for a, b in world.model.checked:
            i, j = index[a], index[b]
            self.client.setCollisionFilterPair(self.body, self.body, i, j, 1)
            self._kinds[(min(i, j), max(i, j))] = "body_collision"

    def _load_obstacle(self, item) -> int:
        """A static body for one obstacle (world.py), with a grey visual shape of the same geometry."""
        f, c = dict(item.fields), self.client
        colour = [0.55, 0.5, 0.45, 1.0]
        position, orientation = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
        if item.shape == "box":
            half = list(f["half_extents"])
            shape = c.createCollisionShape(p.GEOM_BOX, halfExtents=half)
            visual = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=colour)
            position, orientation = list(f["position"]), list(c.getQuaternionFromEuler(f.get("rpy", (0, 0, 0))))
        elif item.shape == "sphere":
            shape = c.createCollisionShape(p.GEOM_SPHERE, radius=f["radius"])
            visual = c.createVisualShape(p.GEOM_SPHERE, radius=f["radius"], rgbaColor=colour)
            position = list(f["position"])
        elif item.shape == "capsule":
            start, end = np.array(f["start"]), np.array(f["end"])
            axis = end - start
            length = float(np.linalg.norm(axis))
            shape = c.createCollisionShape(p.GEOM_CAPSULE, radius=f["radius"], height=length)
            visual = c.createVisualShape(p.GEOM_CAPSULE, radius=f["radius"], length=length, rgbaColor=colour)
            position, orientation = ((start + end) / 2).tolist(), _quaternion_from_z(axis / length)
        else:  # a plane: PyBullet's infinite plane collides as the half-space behind its normal
            normal = np.array(f["normal"]) / np.linalg.norm(f["normal"])
            shape = c.createCollisionShape(p.GEOM_PLANE, planeNormal=[0, 0, 1])
            visual = c.createVisualShape(p.GEOM_BOX, halfExtents=[2.0, 2.0, 0.001], rgbaColor=colour)
            position, orientation = list(f.get("point", (0.0, 0.0, 0.0))), _quaternion_from_z(normal)
        return c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, baseVisualShapeIndex=visual,
                                 basePosition=position, baseOrientation=orientation)

    def set_state(self, q, qdot, lazy: bool = False):
        """Teleport the joints (positions and velocities), and zero the motor targets in dynamic mode.

        ``lazy``: only remember the state; PyBullet gets it when something needs it (a contact query, a
        frame, ``flush``). Kinematic rollouts then skip the ~15 us call on substeps that ask PyBullet nothing.
        """
        self._pending = (q, qdot)
        if not lazy:
            self.flush()

    def flush(self):
        """Hand a lazily set state to PyBullet."""
        if self._pending is None:
            return
        q, qdot = self._pending
        self._pending = None
        p.resetJointStatesMultiDof(self.body, self.joint_indices, [[v] for v in q],
                                   targetVelocities=[[v] for v in qdot], physicsClientId=self._id)
        if self.dynamic:
            self.command_velocity(np.zeros(len(q)))

    def command_velocity(self, qdot):
        """Velocity motors (dynamic mode), with the URDF's effort limits."""
        p.setJointMotorControlArray(self.body, self.joint_indices, p.VELOCITY_CONTROL, targetVelocities=list(qdot),
                                    forces=list(self._efforts * self.effort_scale), physicsClientId=self._id)

    def step(self):
        """One physics step (dynamic mode); returns the joint positions and velocities."""
        self.flush()
        start = time.perf_counter()
        p.stepSimulation(physicsClientId=self._id)
        self.physics_seconds += time.perf_counter() - start
        self.physics_steps += 1
        states = p.getJointStates(self.body, self.joint_indices, physicsClientId=self._id)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def arms_in_contact(self) -> bool:
        """True when a link of arm 1 penetrates a link of arm 2 at the current state."""
        return "collision" in self.contact_kinds()

    def penetration(self, kind: str) -> float:
        """The deepest penetration (m, 0 if none) among the current contacts of one kind (``contact_kinds``)."""
        return self._contacts().get(kind, 0.0)

    def contact_kinds(self) -> set:
        """The violation kinds of the penetrations at the current state: ``collision`` (arm against arm),
        ``body_collision`` (a checked pair of the collision model), ``obstacle_collision`` (a link inside an
        obstacle)."""
        return set(self._contacts())

    def _contacts(self) -> dict:
        """kind -> deepest penetration (m) at the current state."""
        self.flush()
        if not self.dynamic:
            p.performCollisionDetection(physicsClientId=self._id)
        depths = {}
        for c in p.getContactPoints(self.body, physicsClientId=self._id):
            if c[8] >= 0.0:
                continue
            if c[2] != self.body:
                kind = "obstacle_collision"
            else:
                kind = self._kinds.get((min(c[3], c[4]), max(c[3], c[4])), "collision")
            depths[kind] = max(depths.get(kind, 0.0), -c[8])
        return depths

    def _markers(self):
        """Visual-only bodies (no collision shape, so never a contact): a floor and one sphere per target."""
        if getattr(self, "_marker_ids", None) is None:
            floor = self.client.createVisualShape(p.GEOM_BOX, halfExtents=[2.0, 2.0, 0.005], rgbaColor=[0.8, 0.8, 0.78, 1])
            self.client.createMultiBody(baseVisualShapeIndex=floor, basePosition=[0, 0, -0.005])
            ids = []
            for colour in TARGET_COLOURS:
                sphere = self.client.createVisualShape(p.GEOM_SPHERE, radius=0.025, rgbaColor=colour)
                ids.append(self.client.createMultiBody(baseVisualShapeIndex=sphere, basePosition=_UNSEEN))
            self._marker_ids = ids
        return self._marker_ids

    def render(self, width: int, height: int, camera: dict, targets=None) -> np.ndarray:
        """An RGB frame; ``targets`` (2, m) in task space draws the references (``TARGET_COLOURS``), None
        draws none (the markers go beyond the far clipping plane)."""
        self.flush()
        for i, body in enumerate(self._markers()):
            world = np.array(_UNSEEN)
            if targets is not None:
                world[:] = 0.0
                world[list(self.robot.task_axes)] = np.asarray(targets)[i]
            self.client.resetBasePositionAndOrientation(body, world.tolist(), [0, 0, 0, 1])
        view = self.client.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=camera["target"],
            distance=camera["distance"],
            yaw=camera["yaw"],
            pitch=camera["pitch"],
            roll=0.0,
            upAxisIndex=2,
        )
        proj = self.client.computeProjectionMatrixFOV(fov=camera.get("fov", 60.0), aspect=width / height, nearVal=0.05, farVal=FAR)
        renderer = p.ER_BULLET_HARDWARE_OPENGL if self.gui else p.ER_TINY_RENDERER
        _, _, rgba, _, _ = self.client.getCameraImage(width, height, view, proj, renderer=renderer)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3]

    def close(self):
        global _gui_owner
        if self._closed:
            return
        self._closed = True
        self.client.disconnect()
        if _gui_owner is self:
            _gui_owner = None


def _quaternion_from_z(direction) -> list:
    """The rotation (x, y, z, w) taking the z axis to the unit vector ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    s, c = np.linalg.norm(axis), float(z @ direction)
    if s < 1e-12:
        return [0.0, 0.0, 0.0, 1.0] if c > 0 else [1.0, 0.0, 0.0, 0.0]
    half = np.arctan2(s, c) / 2
    return [*(axis / s * np.sin(half)).tolist(), float(np.cos(half))]


def contact_sampler(robot: RobotSpec, samples: int, seed: int):
    """Per pair of links (sorted names), in how many of ``samples`` configurations drawn uniformly within the
    joint limits (seeded) PyBullet finds them penetrating, with every pair enabled but parent-child; and the
    pairs in contact at ``nominal_q``. Joints that are not arm joints stay at zero (as the env holds them)."""
    with silenced_output():
        client = bullet_client.BulletClient(connection_mode=p.DIRECT)
    try:
        flags = p.URDF_USE_SELF_COLLISION
        for name in robot.urdf_flags:
            flags |= getattr(p, name)
        body = client.loadURDF(str(robot.urdf), useFixedBase=True, flags=flags)
        names = {-1: client.getBodyInfo(body)[0].decode()}
        joints = {}
        for j in range(client.getNumJoints(body)):
            info = client.getJointInfo(body, j)
            names[j], joints[info[1].decode()] = info[12].decode(), j
        for i in names:
            for k in names:
                if i < k:
                    client.setCollisionFilterPair(body, body, i, k, 1)
        indices = [joints[name] for arm in robot.arm_joints for name in arm]

        def pairs_at(q):
            for j, value in zip(indices, q):
                client.resetJointState(body, j, float(value))
            client.performCollisionDetection()
            return {tuple(sorted((names[c[3]], names[c[4]]))) for c in client.getContactPoints(body, body) if c[8] < 0}

        default = pairs_at(robot.nominal_q)
        lower, upper, _ = robot.limits
        rng = np.random.default_rng(seed)
        counts = {}
        for _ in range(samples):
            for pair in pairs_at(rng.uniform(lower, upper)):
                counts[pair] = counts.get(pair, 0) + 1
        return counts, default
    finally:
        client.disconnect()
