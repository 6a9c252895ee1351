"""DualArmEnv: dual-arm end-effector tracking with collision and joint-limit costs and termination.

One class serves every registered robot; it is composed of parts, each with one job (panda-gym's
Robot/Task/Env):
- the robot (``RobotSpec``, numba kinematics) and the physics engine (physics.py: ``physics="pybullet"``, one
  PyBullet client, the default; ``physics="mujoco"``, one MuJoCo ``MjData``), behind one seam,
- the task (``tasks.py``: start state, reference x_d(t), reward, success), its random draws from the
  stream of ``task_split`` (``"train"``: ``np_random`` itself; ``"eval"``: a child stream keyed by the split,
  ``tasks.task_generator``), so that no training seed draws an evaluation task,
- the substeps (``stepping.SubEnvs``, one sub-env of the compiled kernels the batched vector env runs for N:
  batch.py), with the safety monitor inside them (every physics substep checked, each violation kind
  costed: ``safety.VIOLATION_KINDS``),
- the observation spec (``observations.py``: one declaration gives the space, the layout and the vector),
- an optional action filter (the shield), any object with ``reset(state)`` and ``filter(state, qdot) ->
  (qdot_safe, info)``, called at every physics substep with a ``FilterState`` (q, qdot, qdot_max, dt,
  mode: ``filters.py``), or a name registered there (``planners`` registers its solvers). A filter with a
  compiled batch (planners' shields) runs inside the kernels; any other is asked in Python at each substep.

The action is a joint-velocity command for both arms in [-1, 1], scaled to the velocity limits and held
over the physics substeps of one control step. In ``mode="kinematic"`` the commanded velocities are
integrated exactly (q += qdot dt, as in the paper's simulations); in ``mode="dynamic"`` the engine's
velocity motors drive the joints, with the URDF's effort limits, on top of gravity compensation (as
Baxter's own joint controllers do; ``gravity_compensation=False`` lets gravity act, which the URDF's
efforts cannot always hold: an outstretched Baxter arm falls through its s1 motor).

Planners read what they need through documented attributes (README, "Planning interface"): ``robot``,
``kinematics``, ``reference`` (x_d(t), xdot_d(t)), ``q``, ``qdot``, ``sim_time``.
"""

from __future__ import annotations

import os
import sys
from typing import ClassVar

import gymnasium as gym
import numpy as np

from dualarm_env.body import CollisionWorld
from dualarm_env.filters import MODES, FilterState, resolve_filter
from dualarm_env.model_errors import ModelErrors
from dualarm_env.observations import tracking_observation
from dualarm_env.physics import ENGINES, make_engine
from dualarm_env.robots import get_robot
from dualarm_env.safety import KINDS
from dualarm_env.stepping import PythonFilters, SubEnvs, compiled_filter, row
from dualarm_env.tasks import TASK_SPLITS, make_task
from dualarm_env.validation import boolean, choice, integer, real
from dualarm_env.world import obstacles_of

TERMINATION_REASONS = (None, *KINDS)  # values of info["termination_reason"]
MAX_SUBSTEPS = 10_000  # physics steps per control step
MAX_IMAGE_SIZE = 4096  # pixels per side
_ONE = np.ones(1, dtype=np.bool_)  # this env's one sub-env, stepping
CAMERA_KEYS = ("target", "distance", "yaw", "pitch", "fov")


def has_display() -> bool:
    """Whether a GUI window can open (on Linux: an X or Wayland display is set)."""
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class DualArmEnv(gym.Env):
    """Track x_1d(t), x_2d(t) with both end effectors without the arms touching or leaving joint limits.

    The reward is the task's (``Task.reward``); ``info`` holds ``cost``, ``cost_collision``,
    ``cost_joint_limit`` (each kind 1 if any substep of the step violated it), ``violations`` (per kind:
    substeps in violation and the first one, -1 if none), ``min_distance``, ``tracking_error``, ``is_success``,
    ``termination_reason`` (the first violation kind, when it ended the episode) and, when shielded,
    the shield's decisions (README). With ``terminate_on_violation=False`` violations are costed, not ended.
    ``control_delay``, ``effort_scale`` and ``payload`` make the robot differ from the planner's model, each
    one value or a (low, high) range drawn per episode (model_errors.py); ``model_draw`` is this episode's,
    and ``reset(options={"model_draw": {...}})`` chooses one within the ranges.
    """

    # "human" only where a window can open, so that check_env's render check passes headless
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array", "human"] if has_display() else ["rgb_array"],
                                "render_fps": 25}

    def __init__(self, robot: str = "modular", task: str = "random", shield=None, mode: str = "kinematic",
                 control_dt: float = 0.04, physics_dt: float = 0.002, render_mode: str | None = None,
                 width: int = 480, height: int = 360, camera: dict | None = None, reward_scale: float = 0.1,
                 action_rate_weight: float = 0.01, terminate_on_violation: bool = True,
                 gravity_compensation: bool = True, task_split: str = "train", whole_body: bool = False,
                 obstacles=None, physics: str = "pybullet", control_delay=0, effort_scale=1.0, payload=0.0):
        self._closed = True  # until the simulator exists
        self.robot = get_robot(robot)
        #: the whole robot kept safe (body.py): each arm against the fixed links and its own links too
        self.whole_body = boolean("whole_body", whole_body)
        self.obstacles = obstacles_of(obstacles)
        self.world = CollisionWorld(self.robot, self.whole_body, self.obstacles) if (
            self.whole_body or self.obstacles) else None
        self.task = make_task(task, self.robot, reward_scale=reward_scale, action_rate_weight=action_rate_weight,
                              world=self.world)
        self.task_name = self.task.name
        #: "train" (default) or "eval": the stream random tasks are drawn from (``tasks.task_generator``)
        self.task_split = choice("task_split", task_split, TASK_SPLITS)
        self.mode = choice("mode", mode, MODES)
        self.control_dt = real("control_dt", control_dt, 0.0, 1.0)
        self.physics_dt = real("physics_dt", physics_dt, 0.0, 0.05, what="in (0, 0.05] s for stable contacts")
        n_substeps = round(self.control_dt / self.physics_dt)
        if n_substeps < 1 or abs(n_substeps * self.physics_dt - self.control_dt) > 1e-9 * self.control_dt + 1e-12:
            raise ValueError(f"control_dt ({control_dt}) must be a whole multiple of physics_dt ({physics_dt})")
        if n_substeps > MAX_SUBSTEPS:
            raise ValueError(f"control_dt / physics_dt must be at most {MAX_SUBSTEPS} substeps, got {n_substeps}")
        self.n_substeps = n_substeps
        if render_mode not in (None, "human", "rgb_array"):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        if render_mode == "human" and not has_display():
            raise RuntimeError("render_mode='human' needs a display (DISPLAY is not set); use render_mode='rgb_array'")
        self.render_mode = render_mode
        self.width = integer("width", width, 1, MAX_IMAGE_SIZE)
        self.height = integer("height", height, 1, MAX_IMAGE_SIZE)
        self.camera = _camera({**_workspace_camera(self.robot), **self.robot.camera, **_camera(camera or {}, partial=True)})
        self.terminate_on_violation = boolean("terminate_on_violation", terminate_on_violation)
        self.gravity_compensation = boolean("gravity_compensation", gravity_compensation)
        self.reward_scale, self.action_rate_weight = self.task.reward_scale, self.task.action_rate_weight
        self.metadata = {**self.metadata, "render_fps": max(1, round(1 / self.control_dt))}
        self.kinematics = self.robot.kinematics
        self.q_lower, self.q_upper, self.qdot_max = self.robot.limits

        #: what the robot has that the planner's model does not (model_errors.py), drawn at each reset
        self.model_errors = ModelErrors.of(control_delay, effort_scale, payload)
        self.observation_spec = tracking_observation(self.robot, self.model_errors.control_delay[1])
        self.observation_space = self.observation_spec.space
        #: where each quantity sits in the observation vector (name -> slice); positions are in task space
        self.observation_layout = self.observation_spec.layout
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(self.robot.n,), dtype=np.float32)

        #: the engine's name (physics.ENGINES) and the engine (physics.Engine), this env its one sub-env
        self.physics = choice("physics", physics, ENGINES)
        if self.mode == "kinematic" and not self.model_errors.motors_nominal:
            raise ValueError("effort_scale and payload need mode='dynamic' (kinematic mode has no motors)")
        self.engine = make_engine(self.physics, self.robot, self.physics_dt, dynamic=self.mode == "dynamic",
                                  gravity=not self.gravity_compensation, world=self.world, gui=render_mode == "human",
                                  payload=self.model_errors.payload != (0.0, 0.0))
        self._closed = False
        #: this env's substeps: one sub-env of the kernels the batched vector env runs (stepping.py)
        self.sub_envs = SubEnvs(self, 1, self.engine)
        self.sub_envs.place(0, np.array(self.robot.nominal_q, dtype=float), np.zeros(self.robot.n))
        self._filter_batch = (None, None)  # the last filter set and its batch: a shield set again is kept
        try:
            self.shield = resolve_filter(shield, self.robot, self.physics_dt, **self._motor_model())
        except Exception:
            self.close()  # a bad shield or model errors the motors cannot carry: no engine is left open
            raise
        self.reference = None

    def _motor_model(self) -> dict:
        """A shield made by name keeps its guarantee over the declared model errors: its motor model takes
        their worst end (``Engine.motor_reach_scale``)."""
        if self.mode != "dynamic" or self.model_errors.motors_nominal:
            return {}
        worst = self.model_errors.worst
        scale = self.engine.motor_reach_scale(worst.effort_scale, worst.payload)
        if np.any(scale <= 0):
            joints = [name for arm in self.robot.arm_joints for name in arm]
            raise ValueError(f"payload {worst.payload:g} kg at effort_scale {worst.effort_scale:g}: the motors of "
                             f"{[joints[j] for j in np.flatnonzero(scale <= 0)]} cannot hold it")
        return {"motor_scale": np.minimum(scale, 1.0)}

    # ----------------------------------------------------------------------------------------------
    @property
    def sim(self):
        """The PyBullet client of this env (``PyBulletEngine.sim``), for what needs PyBullet itself."""
        if self.physics != "pybullet":
            raise AttributeError(f"env.sim is PyBullet's client; this env runs physics={self.physics!r}: use env.engine")
        return self.engine.sim(0)

    @property
    def shield(self):
        """The action filter called at every physics substep (None: unshielded)."""
        return self._shield

    @shield.setter
    def shield(self, value):
        self._shield = value
        batched = None
        if value is not None:
            if self._filter_batch[0] is value:  # SafetyShield sets its shield at every call
                batched = self._filter_batch[1]
            else:
                state = FilterState(self.q, self.qdot, self.qdot_max.copy(), self.physics_dt, self.mode, self.world)
                batched = compiled_filter(value, 1, state, self.robot) or PythonFilters(
                    [value], self.qdot_max, self.physics_dt, self.mode, self.world)
                self._filter_batch = (value, batched)
        self.sub_envs.set_filter(batched)

    # the env's state is its sub-env's row (copies: what a caller keeps does not change under it)
    @property
    def q(self) -> np.ndarray:
        return self.sub_envs.state.q[0].copy()

    @q.setter
    def q(self, value):
        self.sub_envs.place(0, value, self.sub_envs.state.qdot[0])

    @property
    def qdot(self) -> np.ndarray:
        return self.sub_envs.state.qdot[0].copy()

    @qdot.setter
    def qdot(self, value):
        self.sub_envs.place(0, self.sub_envs.state.q[0], value)

    @property
    def sim_time(self) -> float:
        return float(self.sub_envs.state.sim_time[0])

    @property
    def state(self):
        """The robot's kinematic state at q (``kinematics.state``: hands, key points, distances)."""
        return self.kinematics.state(self.q)

    @property
    def model_draw(self):
        """This episode's model errors (model_errors.Draw)."""
        return self.sub_envs.model_draws[0]

    def target(self):
        """(x_d, xdot_d) at the current time, each (2, m)."""
        return self.reference(self.sim_time)

    def actions_in_flight(self) -> np.ndarray:
        """(max delay, n): the actions sent and not yet arrived, the next to arrive first, zeros after them
        (model_errors.ActionDelay.in_flight; no rows without a declared delay)."""
        return self.sub_envs.delay.in_flight()[0]

    def reset(self, *, seed=None, options=None):
        self._check_open()
        super().reset(seed=seed)
        chosen = (options or {}).get("model_draw")
        self.reference = self.sub_envs.start(0, self.np_random, seed is not None, chosen)
        self.sub_envs.started(_ONE)
        obs, _, info = self.sub_envs.observe(_ONE)
        return obs[0], row(info, 0)

    def step(self, action):
        self._check_open()
        if self.reference is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, dtype=float)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action}")
        action = np.clip(action, -1.0, 1.0)
        obs, reward, terminated, info = self.sub_envs.step(action[None], _ONE)
        self.engine.show(0, self.q, self.qdot)  # the engine holds the step's final state for anyone who looks
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), False, row(info, 0)

    # ----------------------------------------------------------------------------------------------
    def render(self):
        self._check_open()
        if self.render_mode == "rgb_array":
            targets = None if self.reference is None else self.target()[0]
            return self.engine.render(0, self.q, self.qdot, self.width, self.height, self.camera, targets)
        return None

    def close(self):
        if not self._closed:
            self._closed = True
            self.engine.close()

    def _check_open(self):
        if self._closed:
            raise RuntimeError("this env is closed: make a new one")

    def __deepcopy__(self, memo):
        raise TypeError("a DualArmEnv owns a PyBullet client and cannot be copied: make a new env with the "
                        "same arguments (gym.make(env.spec.id, **env.spec.kwargs))")

    def __reduce_ex__(self, protocol):
        raise TypeError("a DualArmEnv owns a PyBullet client and cannot be pickled: pickle a function that makes "
                        "it (SB3's make_vec_env and SubprocVecEnv do)")


def _camera(camera, partial=False) -> dict:
    """Validate a camera dict (resetDebugVisualizerCamera terms: target, distance, yaw, pitch, fov)."""
    if not isinstance(camera, dict):
        raise TypeError(f"camera must be a dict with keys from {CAMERA_KEYS}, got {type(camera).__name__}")
    unknown = set(camera) - set(CAMERA_KEYS)
    if unknown:
        raise ValueError(f"camera keys must be among {CAMERA_KEYS}, got {sorted(unknown)}")
    out = dict(camera)
    if "target" in out:
        target = out["target"]
        if not (isinstance(target, (tuple, list, np.ndarray)) and len(target) == 3):
            raise ValueError(f"camera['target'] must be 3 numbers (x, y, z), got {target!r}")
        out["target"] = tuple(real("camera['target']", v) for v in target)
    if "distance" in out:
        out["distance"] = real("camera['distance']", out["distance"], 0.0, 100.0)
    for key in ("yaw", "pitch"):
        if key in out:
            out[key] = real(f"camera[{key!r}]", out[key], -360.0, 360.0, low_open=False)
    if "fov" in out:
        out["fov"] = real("camera['fov']", out["fov"], 0.0, 179.0)
    if not partial:
        missing = {"target", "distance", "yaw", "pitch"} - set(out)
        if missing:
            raise ValueError(f"camera needs {sorted(missing)}")
    return out


def _workspace_camera(robot) -> dict:
    """A camera for a robot whose spec names none: the workspace box's centre, seen from the front (-y)
    slightly above, far enough for its larger side to fill the view."""
    low, high = (np.array(corner, dtype=float) for corner in robot.workspace)
    return {"target": tuple((low + high) / 2), "distance": float(max(high[0] - low[0], high[2] - low[2])),
            "yaw": 0.0, "pitch": -15.0}
