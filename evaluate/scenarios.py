"""Run one of the paper's scenarios through one planner in the env's kinematic mode and measure it."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from dualarm_env import ROBOTS, DualArmEnv, get_robot
from dualarm_env.body import CollisionWorld
from dualarm_env.sim import BulletSim
from planners import QPPlanner, SecondaryObjective, make_planner


class _RegisteredScenarios(Mapping):
    """Robot name -> its scenario names, read from the robot registry at each look-up (so robots
    registered after this module was imported, e.g. by ``--import``, are in it)."""

    def __getitem__(self, name):
        return tuple(ROBOTS[name].scenarios)

    def __iter__(self):
        return iter(tuple(ROBOTS))

    def __len__(self):
        return len(ROBOTS)

    def __repr__(self):
        return repr(dict(self))


PAPER_SCENARIOS = _RegisteredScenarios()  # every registered robot's scenarios, read at each use
CONTROL_DT = 1e-3  # the paper's planners run at ~1 kHz
SETTLE_FRACTION = 0.8  # steady state: the last 20% of a run
ON_TARGET = 0.01  # m: a hand is on target while its tracking error is below this


@dataclass
class RunResult:
    metrics: dict
    traces: dict  # name -> array over ticks
    # PyBullet frames (targets drawn): "snapshots" {t: image} and "video" [images] at "fps"; None if not asked
    frames: dict | None = None


def robot_with_scenario(robot: str, scenario: str):
    """The registered robot's RobotSpec, if ``scenario`` is one of its scenarios; else a ValueError naming the
    argument and the values allowed (read from the registry now: robots registered since count)."""
    spec = get_robot(robot)
    if scenario not in spec.scenarios:
        raise ValueError(f"scenario must be one of {tuple(spec.scenarios)} for robot {robot!r}, got {scenario!r}")
    return spec


def run_scenario(robot: str, scenario: str, planner: str, duration: float = 10.0, noise: float = 0.0,
                 control_dt: float = CONTROL_DT, solution_error: bool = True, progress=None,
                 snapshot_times=(), video_fps: float = 0.0) -> RunResult:
    """Track the scenario's references for ``duration`` s; returns metrics.json content and traces.

    ``noise`` is the standard deviation (rad/s) of white noise on the RNN's joint-velocity feedback.
    ``solution_error`` also solves each tick's QP exactly, to report ||qdot - qdot*|| (slower).
    ``snapshot_times`` (s) and ``video_fps`` render PyBullet frames with the targets drawn (``frames``).
    """
    spec = robot_with_scenario(robot, scenario)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a standard deviation >= 0 (rad/s), got {noise!r}")
    if noise and planner != "rnn":
        raise ValueError(f"noise perturbs the RNN's velocity feedback: it needs planner 'rnn', got {planner!r}")
    snapshot_times = sorted(float(t) for t in snapshot_times)
    if any(not (0 <= t <= duration) for t in snapshot_times):
        raise ValueError(f"snapshot_times must lie in [0, duration = {duration}] s, got {snapshot_times}")
    if not (np.isfinite(video_fps) and 0 <= video_fps <= 1 / control_dt):
        raise ValueError(f"video_fps must be in [0, {1 / control_dt:g}] frames/s, got {video_fps!r}")
    options = {"velocity_noise": noise} if noise else {}
    chosen = spec.scenarios[scenario]
    if chosen.preference is not None and chosen.preference_weight and planner != "jmpi":  # JMPI has its own
        options["extra"] = [SecondaryObjective(chosen.preference, chosen.preference_weight)]
    solver = make_planner(planner, spec, **options)
    reference_qp = QPPlanner(spec, "qp", solver.settings) if solution_error and planner != "qp" else None
    rendering = bool(snapshot_times) or video_fps > 0
    env = DualArmEnv(robot=robot, task=scenario, mode="kinematic", control_dt=control_dt, physics_dt=control_dt,
                     terminate_on_violation=False, render_mode="rgb_array" if rendering else None)
    env.reset(seed=0)
    solver.reset()
    steps = round(duration / control_dt)
    frames = {"snapshots": {}, "video": [], "fps": video_fps} if rendering else None
    video_every = round(1 / (video_fps * control_dt)) if video_fps else 0

    def capture(tick):  # after ``tick`` ticks, at t = tick * control_dt
        while snapshot_times and snapshot_times[0] <= tick * control_dt + 1e-9:
            frames["snapshots"][snapshot_times.pop(0)] = env.render()
        if video_every and tick % video_every == 0:
            frames["video"].append(env.render())

    if rendering:
        capture(0)
    _, _, qdot_max = spec.limits
    keys = ("t", "error", "min_distance", "residual", "solution_error", "lambda1", "lambda2", "qdot", "q",
            "slack", "step_time")
    traces = {k: [] for k in keys}
    traces["body_penetration"] = []
    body = BulletSim(spec, control_dt, world=CollisionWorld(spec))  # the whole body, beside the paper's scope
    for i in range(steps):
        x_d, xdot_d = env.reference(env.sim_time)
        start = time.perf_counter()
        result = solver.plan(env.q, x_d, xdot_d, control_dt)
        traces["step_time"].append(time.perf_counter() - start)
        if reference_qp is not None:
            exact = reference_qp.solve(solver.last_problem).qdot
            traces["solution_error"].append(np.linalg.norm(result.qdot - exact))
        else:
            traces["solution_error"].append(0.0)
        traces["t"].append(env.sim_time)
        traces["qdot"].append(result.qdot)
        traces["residual"].append(result.residual)
        traces["lambda1"].append(result.lambda1)
        traces["lambda2"].append(result.lambda2)
        traces["slack"].append(np.linalg.norm(result.slack))
        _, _, _, _, info = env.step(np.clip(result.qdot / qdot_max, -1.0, 1.0))
        traces["q"].append(env.q.copy())
        body.set_state(env.q, np.zeros_like(env.q))
        traces["body_penetration"].append(body.penetration("body_collision"))
        traces["error"].append(info["tracking_error"])
        traces["min_distance"].append(info["min_distance"])
        if rendering:
            capture(i + 1)
        if progress is not None and i % 100 == 0:
            progress(100)
    env.close()
    body.close()
    traces = {k: np.asarray(v) for k, v in traces.items()}
    traces["t"] = traces["t"] + control_dt  # errors and distances are measured after each step
    return RunResult(_metrics(spec, scenario, planner, duration, noise, traces, control_dt), traces, frames)


def _metrics(spec, scenario, planner, duration, noise, traces, control_dt):
    q_lower, q_upper, qdot_max = spec.limits
    settle = traces["t"] >= SETTLE_FRACTION * duration
    after = traces["t"] >= min(1.0, 0.5 * duration)  # after the initial convergence
    step_us = traces["step_time"] * 1e6
    q, qdot = traces["q"], traces["qdot"]
    return {
        "robot": spec.name,
        "scenario": scenario,
        "planner": planner,
        "noise_std_rad_s": noise,
        "duration_s": duration,
        "control_dt_s": control_dt,
        "steady_state_error_m": traces["error"][settle].mean(axis=0).tolist(),
        "max_error_after_settle_m": traces["error"][after].max(axis=0).tolist(),
        "max_steady_state_error_m": traces["error"][settle].max(axis=0).tolist(),
        **_on_target(traces["t"], traces["error"]),
        "min_distance_m": float(traces["min_distance"].min()),
        "safety_distance_m": spec.safety_distance,
        "joint_limit_violation_rad": float(max(0.0, np.max(q - q_upper), np.max(q_lower - q))),
        # beyond the paper's scope (arm against arm): an arm inside the robot's own body (dualarm_env/body.py)
        "max_body_penetration_m": float(np.max(traces.get("body_penetration", 0.0), initial=0.0)),
        "body_contact_steps": int(np.count_nonzero(np.asarray(traces.get("body_penetration", ())) > 0)),
        "velocity_limit_violation_rad_s": float(max(0.0, np.max(np.abs(qdot) - qdot_max))),
        "max_joint_speed_rad_s": float(np.abs(qdot).max()),
        "max_qp_residual": float(traces["residual"][after].max()),
        "median_solution_error_rad_s": float(np.median(traces["solution_error"][after])),
        "max_slack_m_s": float(traces["slack"].max()),
        "step_time_us": {"median": float(np.median(step_us)), "p95": float(np.percentile(step_us, 95))},
        "real_time_factor": float(control_dt / np.mean(traces["step_time"])),
    }


def _on_target(t, error):
    """Per arm: its error after the first tick; the time from which it stays below ON_TARGET to the end of
    the run (None if it ends above); the last time it was below ON_TARGET (None if never). Times in s,
    rounded to the microsecond."""
    initial, since, last = [], [], []
    for e in np.asarray(error).T:
        below = e < ON_TARGET
        above = np.flatnonzero(~below)
        first = 0 if above.size == 0 else above[-1] + 1  # the first tick of the final run below ON_TARGET
        initial.append(float(e[0]))
        since.append(round(float(t[first]), 6) if first < len(e) else None)
        last.append(round(float(t[np.flatnonzero(below)[-1]]), 6) if below.any() else None)
    return {"initial_error_m": initial, "on_target_from_s": since, "last_on_target_s": last}
