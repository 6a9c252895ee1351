"""DualArmEnv: dual-arm end-effector tracking with collision and joint-limit termination.

One class serves every robot; the robot, the task and the rates are constructor kwargs. The action is a
joint-velocity command for both arms in [-1, 1], scaled to the velocity limits and held over the physics
substeps of one control step. In ``mode="kinematic"`` the commanded velocities are integrated exactly
(q += qdot dt, as in the paper's simulations); in ``mode="dynamic"`` PyBullet's velocity motors drive
the joints. Collisions and limits are checked at every physics substep.

Planners read what they need through documented attributes (see README, "Planning interface"):
``robot`` (RobotSpec: limits, key points, D, parameters), ``kinematics`` (numpy FK), ``reference``
(x_d(t), xdot_d(t)), ``q``, ``qdot``, ``sim_time``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dualarm_env.robots import get_robot
from dualarm_env.sim import BulletSim
from dualarm_env.tasks import DualReference, paper_reference, random_task

MODES = ("kinematic", "dynamic")
TERMINATION_REASONS = (None, "collision", "joint_limit")  # values of info["termination_reason"]


class DualArmEnv(gym.Env):
    """Track x_1d(t), x_2d(t) with both end effectors without the arms touching or leaving joint limits.

    Reward per control step: ``1 - tanh((||e_1|| + ||e_2||) / reward_scale) - action_rate_weight *
    mean((a_t - a_{t-1})^2)``: a survival bonus of 1 minus a saturating tracking error (reward_scale =
    0.1 m: a summed error of 0.1 m costs 0.76), so that ending an episode by a collision never pays.
    Rewards lie in [-4 * action_rate_weight, 1].
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(
        self,
        robot: str = "modular",
        task: str = "random",
        shield=None,
        mode: str = "kinematic",
        control_dt: float = 0.04,
        physics_dt: float = 0.002,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        camera: dict | None = None,
        reward_scale: float = 0.1,
        action_rate_weight: float = 0.01,
        terminate_on_violation: bool = True,
    ):
        self.robot = get_robot(robot)
        tasks = ("random", *self.robot.scenarios)
        if task not in tasks:
            raise ValueError(f"task must be one of {tasks} for robot {robot!r}, got {task!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}")
        for name, value in (("control_dt", control_dt), ("physics_dt", physics_dt), ("reward_scale", reward_scale)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        n_substeps = round(control_dt / physics_dt)
        if n_substeps < 1 or abs(n_substeps * physics_dt - control_dt) > 1e-9 * control_dt + 1e-12:
            raise ValueError(
                f"control_dt ({control_dt}) must be a whole multiple of physics_dt ({physics_dt})"
            )
        if physics_dt > 0.05:
            raise ValueError(f"physics_dt must be at most 0.05 s for stable contacts, got {physics_dt}")
        for name, value in (("width", width), ("height", height)):
            if not (isinstance(value, (int, np.integer)) and value > 0):
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        self.task_name, self.mode, self.render_mode = task, mode, render_mode
        self.control_dt, self.physics_dt, self.n_substeps = control_dt, physics_dt, n_substeps
        self.metadata = {**self.metadata, "render_fps": max(1, round(1 / control_dt))}
        self.width, self.height = width, height
        self.camera = {**self.robot.camera, **(camera or {})}
        self.reward_scale, self.action_rate_weight = reward_scale, action_rate_weight
        self.terminate_on_violation = terminate_on_violation
        self.kinematics = self.robot.kinematics
        self.q_lower, self.q_upper, self.qdot_max = self.robot.limits
        self.shield = _make_shield(shield, self)
        self._shared_kinematics = _shared_kinematics(self.shield, self.robot)

        n, m = self.robot.n, self.robot.m
        a = len(self.robot.key_points[0]) + len(self.robot.key_points[1])
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        lo_ws, hi_ws = (np.array(v)[list(self.robot.task_axes)] for v in self.robot.workspace)
        reach = np.full(2 * m, 5.0)
        low = np.concatenate(
            [self.q_lower - 1.0, -1.5 * self.qdot_max, np.tile(lo_ws, 2), np.tile(lo_ws, 2), -reach, -reach, np.zeros(a)]
        )
        high = np.concatenate(
            [self.q_upper + 1.0, 1.5 * self.qdot_max, np.tile(hi_ws, 2), np.tile(hi_ws, 2), reach, reach, np.full(a, 5.0)]
        )
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        sizes = {"q": n, "qdot": n, "ee": 2 * m, "x_d": 2 * m, "xdot_d": 2 * m, "error": 2 * m,
                 "min_distance_arm1": len(self.robot.key_points[0]), "min_distance_arm2": len(self.robot.key_points[1])}
        edges = np.cumsum([0, *sizes.values()])
        #: where each quantity sits in the observation vector (name -> slice); positions are in task space
        self.observation_layout = {name: slice(int(a), int(b)) for name, a, b in zip(sizes, edges[:-1], edges[1:])}

        self.sim = BulletSim(self.robot, physics_dt, gui=render_mode == "human", dynamic=mode == "dynamic")
        self.q = np.array(self.robot.nominal_q, dtype=float)
        self.qdot = np.zeros(n)
        self.sim_time = 0.0
        self.reference: DualReference | None = None
        self._last_action = np.zeros(n)

    # ----------------------------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.task_name == "random":
            q0, self.reference = random_task(self.robot, self.np_random)
        else:
            scenario = self.robot.scenarios[self.task_name]
            q0 = np.array(scenario.q0, dtype=float)
            ee0 = self.kinematics.state(q0).ee[:, self.robot.task_axes]
            self.reference = paper_reference(scenario.reference, ee0)
        self.q, self.qdot, self.sim_time = q0.copy(), np.zeros_like(q0), 0.0
        self._last_action = np.zeros_like(q0)
        self.sim.set_state(self.q, self.qdot)
        if self.shield is not None:
            self.shield.reset(self)
        self._kin = self.kinematics.state(self.q)
        return self._observation(), self._info(self._kin.pair_distances().min(), None, {})

    def step(self, action):
        action = np.asarray(action, dtype=float)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action}")
        action = np.clip(action, -1.0, 1.0)
        qdot_nominal = action * self.qdot_max
        min_distance, reason, shield_log = np.inf, None, []
        for _ in range(self.n_substeps):
            qdot_cmd = qdot_nominal
            if self.shield is not None:
                qdot_cmd, shield_info = self.shield.filter(self, qdot_nominal)
                shield_log.append(shield_info)
            self._physics_step(qdot_cmd)
            min_distance = min(min_distance, self._substep_distance())
            reason = self._violation(min_distance)
            if reason is not None and self.terminate_on_violation:
                break
        self._kin = self.kinematics.state(self.q)
        error = self._errors()
        delta = action - self._last_action
        self._last_action = action
        reward = 1.0 - np.tanh(error.sum() / self.reward_scale) - self.action_rate_weight * float(np.mean(delta**2))
        terminated = reason is not None and self.terminate_on_violation
        info = self._info(min_distance, reason, _merge_shield_log(shield_log, action, self.qdot_max), error)
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), terminated, False, info

    def _physics_step(self, qdot):
        if self.mode == "kinematic":
            self.q = self.q + qdot * self.physics_dt
            self.qdot = qdot.copy()
            self.sim.set_state(self.q, self.qdot)
        else:
            self.sim.command_velocity(qdot)
            self.q, self.qdot = self.sim.step()
        self.sim_time += self.physics_dt

    def _substep_distance(self):
        """Smallest key-point distance at the current q; with a shield that evaluates a superset of the
        key points, its evaluation is shared (its next filter call reuses it)."""
        if self._shared_kinematics is None:
            return self.kinematics.min_distance(self.q)
        a, b = (len(points) for points in self.robot.key_points)
        return self._shared_kinematics.state(self.q).min_distance(a, b)

    def _violation(self, min_distance):
        if self.sim.arms_in_contact() or min_distance < 2 * self.robot.envelope_radius:
            return "collision"
        if np.any(self.q < self.q_lower) or np.any(self.q > self.q_upper):
            return "joint_limit"
        return None

    # ----------------------------------------------------------------------------------------------
    def _errors(self):
        """Per-arm tracking error ||x_id - x_i|| (m)."""
        x_d, _ = self.reference(self.sim_time)
        return np.linalg.norm(x_d - self._kin.ee[:, self.robot.task_axes], axis=1)

    def _observation(self):
        axes = list(self.robot.task_axes)
        ee = self._kin.ee[:, axes]
        x_d, xdot_d = self.reference(self.sim_time)
        d = self._kin.pair_distances()
        obs = np.concatenate(
            [self.q, self.qdot, ee.ravel(), x_d.ravel(), xdot_d.ravel(), (x_d - ee).ravel(), d.min(axis=1), d.min(axis=0)]
        )
        return np.clip(obs, self.observation_space.low, self.observation_space.high).astype(np.float32)

    def _info(self, min_distance, reason, shield_info, error=None):
        collision, limit = reason == "collision", reason == "joint_limit"
        return {
            "tracking_error": self._errors() if error is None else error,
            "min_distance": float(min_distance),
            "safety_distance": self.robot.safety_distance,
            "cost": float(collision or limit),
            "cost_collision": float(collision),
            "cost_joint_limit": float(limit),
            "termination_reason": reason,
            "sim_time": self.sim_time,
            **shield_info,
        }

    def render(self):
        if self.render_mode == "rgb_array":
            return self.sim.render(self.width, self.height, self.camera)
        return None

    def close(self):
        if getattr(self, "sim", None) is not None:
            self.sim.close()


def _make_shield(shield, env):
    """Resolve the ``shield`` kwarg: None, a backend name, or an object with reset(env)/filter(env, qdot)."""
    if shield is None:
        return None
    if isinstance(shield, str):
        from planners.registry import solver_names  # planners depend on dualarm_env, not the reverse
        from planners.shield import Shield

        if shield not in solver_names():
            raise ValueError(f"shield must be None or one of {solver_names()}, got {shield!r}")
        return Shield(env.robot, backend=shield)
    if hasattr(shield, "filter") and hasattr(shield, "reset"):
        return shield
    raise ValueError(f"shield must be None, a backend name or a shield object, got {shield!r}")


def _shared_kinematics(shield, robot):
    """The shield's kinematics if its key points start with the robot's (then one evaluation serves both)."""
    kinematics = getattr(shield, "kinematics", None)
    points = getattr(getattr(shield, "robot", None), "key_points", None)
    if kinematics is None or points is None:
        return None
    if all(tuple(points[i][: len(robot.key_points[i])]) == tuple(robot.key_points[i]) for i in range(2)):
        return kinematics
    return None


def _merge_shield_log(log, action, qdot_max):
    """Summarise the shield's per-substep decisions for one control step's ``info``."""
    if not log:
        return {}
    safe = np.mean([entry["qdot_safe"] for entry in log], axis=0) / qdot_max
    return {
        "action_nominal": action.astype(np.float32),
        "action_safe": safe.astype(np.float32),
        "shield_correction": float(max(entry["correction"] for entry in log)),
        "shield_active": bool(any(entry["active"] for entry in log)),
        "shield_feasible": bool(all(entry["feasible"] for entry in log)),
        "shield_fallbacks": int(sum(entry.get("fallback", False) for entry in log)),
    }
