"""The PyBullet side of an environment: one client per instance, the robot, contacts, rendering.

PyBullet is the world here (physics in dynamic mode, contact detection, pictures); the planners never
call it. Only contacts between a link of arm 1 and a link of arm 2 are enabled: every other pair of the
robot's links (and the robot's body) is filtered out, so a contact always means the arms touch.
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

from dualarm_env.robots.spec import RobotSpec

_gui_owner = None  # PyBullet allows one GUI connection per process
# dynamic mode: PyBullet's default 50 leaves the modular robot's distal joints up to 0.2 rad/s off their
# velocity command; 200 bring every joint within 0.02 (tests/test_motor_model.py)
SOLVER_ITERATIONS = 200


class BulletSim:
    """One PyBullet client holding one dual-arm robot."""

    def __init__(self, robot: RobotSpec, physics_dt: float, gui: bool = False, dynamic: bool = False,
                 gravity: bool = True):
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
        for j in range(self.client.getNumJoints(self.body)):
            info = self.client.getJointInfo(self.body, j)
            names[info[1].decode()] = j
            children[j] = info[16]  # parent link index
        self.joint_indices = [names[name] for arm in robot.arm_joints for name in arm]
        self._id = self.client._client  # hot paths call pybullet directly: BulletClient adds ~2 us a call
        self._efforts = [self.client.getJointInfo(self.body, j)[10] for j in self.joint_indices]
        self._hold_other_joints_at_zero()
        self._filter_to_arm_pairs(children)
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
                                    forces=self._efforts, physicsClientId=self._id)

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
        self.flush()
        if not self.dynamic:
            p.performCollisionDetection(physicsClientId=self._id)
        return any(c[8] < 0.0 for c in p.getContactPoints(self.body, self.body, physicsClientId=self._id))

    def _markers(self):
        """Visual-only bodies (no collision shape, so never a contact): a floor and one sphere per target."""
        if getattr(self, "_marker_ids", None) is None:
            floor = self.client.createVisualShape(p.GEOM_BOX, halfExtents=[2.0, 2.0, 0.005], rgbaColor=[0.8, 0.8, 0.78, 1])
            self.client.createMultiBody(baseVisualShapeIndex=floor, basePosition=[0, 0, -0.005])
            ids = []
            for colour in ([0.9, 0.2, 0.1, 0.9], [0.1, 0.4, 0.9, 0.9]):
                sphere = self.client.createVisualShape(p.GEOM_SPHERE, radius=0.025, rgbaColor=colour)
                ids.append(self.client.createMultiBody(baseVisualShapeIndex=sphere, basePosition=[0, 0, -1]))
            self._marker_ids = ids
        return self._marker_ids

    def render(self, width: int, height: int, camera: dict, targets=None) -> np.ndarray:
        """An RGB frame; ``targets`` (2, m) in task space draws the references (arm 1 red, arm 2 blue)."""
        self.flush()
        markers = self._markers()
        if targets is not None:
            for body, x in zip(markers, np.asarray(targets)):
                world = np.zeros(3)
                world[list(self.robot.task_axes)] = x
                self.client.resetBasePositionAndOrientation(body, world.tolist(), [0, 0, 0, 1])
        view = self.client.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=camera["target"],
            distance=camera["distance"],
            yaw=camera["yaw"],
            pitch=camera["pitch"],
            roll=0.0,
            upAxisIndex=2,
        )
        proj = self.client.computeProjectionMatrixFOV(fov=camera.get("fov", 60.0), aspect=width / height, nearVal=0.05, farVal=10.0)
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
