"""Rolling policies out: one deterministic episode's metrics (``rollout``), a policy on an env's held-out
evaluation tasks (``evaluate_one``), the planners that are rolled out by default, and how far each
evaluation task's targets leave the arms' reach (``reach_excess``).

An evaluation env is named by its key (``env_key``): the id, or the id with the constructor arguments an
evaluation sets on top of it, ``"dualarm/ModularDynamic-v1[physics=pybullet]"`` (``python -m evaluate agents
--on physics=pybullet``: agents trained on one engine rolled out on the other, the transfer rows)."""

from __future__ import annotations

import re

import numpy as np

from dualarm_env.safety import KINDS
from evaluate.agents.statistics import nanmean
from planners import PLANNERS

SEED_BASE = 100_000  # evaluation seeds: far from the training and EvalCallback seeds
TASK_SPLIT = "eval"  # evaluation tasks come from the env's held-out stream (dualarm_env.tasks.task_generator)
SUCCESS_ERROR = 0.02  # m: success = no termination and a mean final-second error per arm below this
FINAL_STEPS = 25  # the final second at the 25 Hz control rate
STALL_ERROR = 0.05  # m: an episode stalls where a hand first falls this far behind its target
CONTACT_KINDS = tuple(kind for kind in KINDS if kind != "joint_limit")  # the "collisions" metric: any contact


def env_key(env_id: str, on: dict | None = None) -> str:
    """The name of ``env_id`` made with the arguments ``on`` on top of its own (module docstring)."""
    if not on:
        return env_id
    return f"{env_id}[{','.join(f'{k}={_shown(v)}' for k, v in sorted(on.items()))}]"


def env_of(key: str) -> tuple[str, dict]:
    """The id and the arguments of an evaluation env's key (``env_key``'s inverse)."""
    import yaml

    env_id, sep, rest = key.partition("[")
    if not sep:
        return key, {}
    if not rest.endswith("]"):
        raise ValueError(f"{key!r} is not an evaluation env's key: ENV_ID or ENV_ID[KEY=VALUE,...]")
    items = re.split(r",(?=[A-Za-z_][A-Za-z0-9_]*=)", rest[:-1])  # a comma inside a value ([1, 2]) stays in it
    pairs = [item.partition("=") for item in items]
    return env_id, {k: yaml.safe_load(v) for k, _, v in pairs}


def _shown(value) -> str:
    import yaml

    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def make_eval_env(key: str, **kwargs):
    """``gym.make`` of an evaluation env's key (its id and arguments) on the held-out tasks, with ``kwargs``."""
    import gymnasium as gym

    env_id, on = env_of(key)
    return gym.make(env_id, task_split=kwargs.pop("task_split", TASK_SPLIT), **{**on, **kwargs})


SHIELDED = "+shield"  # a planner given as NAME+shield runs behind the env's RNN shield


def planner_spec(spec: str) -> tuple[str, str]:
    """A planner as ``--planners`` names it: (the planner, the shield it acts through): ``"rnn"`` is the RNN
    planner alone, ``"rnn+shield"`` the RNN planner behind the RNN shield (the model-based baseline where the
    planner's model is wrong: the dynamic tracks)."""
    name = spec.removesuffix(SHIELDED)
    return name, "rnn" if spec.endswith(SHIELDED) else "none"


def planner_group(spec: str) -> str:
    """A planner's group label: ``planner rnn``, or ``planner rnn / shield rnn`` behind the shield."""
    name, shield = planner_spec(spec)
    return f"planner {name}" + ("" if shield == "none" else f" / shield {shield}")


def planner_of_group(group: str) -> tuple[str, str]:
    """(planner, shield) of a planner's group label (``planner_group``'s inverse); a ValueError for another."""
    match = re.fullmatch(r"planner (\S+)(?: / shield (\S+))?", group)
    if match is None:
        raise ValueError(f"{group!r} is not a planner's group: 'planner NAME' or 'planner NAME / shield SHIELD'")
    return match[1], match[2] or "none"


def default_planners() -> tuple[str, ...]:
    """The planners rolled out beside the agents unless told otherwise: every registered planner (rnn, qp,
    jmpi and any registered since), read from the registry at each call, not frozen at import."""
    return tuple(PLANNERS)


def relative_correction(info) -> float:
    """||a - a_shielded|| / ||a|| of one step: how much of the commanded action (``action_nominal``, after a
    residual's planner part) the shield changed (``action_safe``: its command averaged over the substeps, in
    the same units); NaN without a shield or for a zero action."""
    if "action_nominal" not in info:
        return float("nan")
    nominal = np.asarray(info["action_nominal"], dtype=float)
    norm = np.linalg.norm(nominal)
    if norm == 0.0:
        return float("nan")
    return float(np.linalg.norm(nominal - np.asarray(info["action_safe"], dtype=float)) / norm)


def rollout(env, policy, seed: int, frames_at=()) -> dict:
    """One deterministic episode: the table's metrics for it (``cost``: the summed step costs of every
    violation kind; ``shield_relative_correction``: the mean over its steps of ``relative_correction``).
    ``frames_at``: control steps (0: after the reset) whose ``env.render()`` frame goes into ``"frames"``
    (step -> image; the env made with ``render_mode="rgb_array"``), and the last step's where the episode
    ended before one of them."""
    obs, _ = env.reset(seed=seed)
    policy.reset()
    base = env.unwrapped
    frames_at, frames = {int(k) for k in frames_at}, {}
    if 0 in frames_at:
        frames[0] = env.render()
    total, errors, active, done, clearance, margin = 0.0, [], 0, False, [], []
    cost, corrections = 0.0, []
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        if len(errors) + 1 in frames_at:
            frames[len(errors) + 1] = env.render()
        total += reward
        errors.append(info["tracking_error"])
        active += bool(info.get("shield_active", False))
        cost += float(info.get("cost", 0.0))
        corrections.append(relative_correction(info))
        clearance.append(info["min_distance"] - info["safety_distance"])
        margin.append(min(np.min(base.q - base.q_lower), np.min(base.q_upper - base.q)))
        done = terminated or truncated
    if frames_at and max(frames_at) > len(errors):  # ended before a requested step: its last frame too
        frames[len(errors)] = env.render()
    errors = np.array(errors)
    reason = info["termination_reason"]
    behind = np.flatnonzero(errors.max(axis=1) > STALL_ERROR)
    final = errors[-FINAL_STEPS:].mean(axis=0)
    return {
        "seed": seed,
        "return": total,
        "tracking_error_arm1": errors[:, 0].mean(),
        "tracking_error_arm2": errors[:, 1].mean(),
        "success": float(not terminated and truncated and bool(np.all(final < SUCCESS_ERROR))),
        "collisions": float(reason in CONTACT_KINDS),  # any contact
        "joint_limit_violations": float(reason == "joint_limit"),
        "shield_interventions": active / len(errors),
        "length": len(errors),
        "cost": cost,
        "shield_relative_correction": nanmean(corrections),
        "final_error": float(final.max()),
        # the crossing track's measure: whether and when (s) a hand first fell STALL_ERROR behind (never:
        # the episode's duration)
        "stalled": float(len(behind) > 0),
        "stall_time": float((behind[0] + 1 if len(behind) else len(errors)) * base.control_dt),
        # over the final second: the least key-point distance beyond D (m) and joint margin (rad); a planner
        # that stalls with both near 0 is held by its constraints, not by its tracking
        "final_clearance": float(np.mean(clearance[-FINAL_STEPS:])),
        "final_joint_margin": float(np.mean(margin[-FINAL_STEPS:])),
        **({"frames": frames} if frames_at else {}),
    }


def evaluate_one(key: str, shield: str, make_policy, seeds, residual: bool = False,
                 residual_scale: float = 1.0, task_split: str = TASK_SPLIT) -> list[dict]:
    """The episodes (``rollout``) of ``make_policy(env)`` on ``seeds``, in the env the policy acts in (its
    shield and residual planner), on the tasks of ``task_split`` (default the held-out evaluation tasks);
    ``key``: an env id or an evaluation env's key (``env_key``)."""
    from train.methods import policy_env

    env_id, on = env_of(key)
    env = policy_env(env_id, shield, residual, residual_scale, task_split=task_split, **on)
    policy = make_policy(env)
    episodes = [rollout(env, policy, seed) for seed in seeds]
    env.close()
    return episodes


def task_of(env_id: str) -> str:
    """The task ``env_id``'s evaluation rolls out (an id or an evaluation env's key): the env's default
    (``DualArmEnv.task_name``)."""
    env = make_eval_env(env_id)
    name = env.unwrapped.task_name
    env.close()
    return name


def reach_excess(env_id: str, seeds, task_split: str = TASK_SPLIT) -> list[float]:
    """Per evaluation task: how far (m) its targets go beyond their arm's reach over the episode, at most
    (``ArmChain.reach``: a bound no configuration beats; 0: always within it). A task above 0 cannot be
    tracked to the end by any controller: the planner's misses and an agent's gains are read against it."""
    env = make_eval_env(env_id, task_split=task_split)  # the tasks the rollouts had
    base = env.unwrapped
    axes = list(base.robot.task_axes)
    bounds = [arm.reach() for arm in base.robot.kinematics.arms]
    times = base.control_dt * np.arange(1, env.spec.max_episode_steps + 1)
    excess = []
    for seed in seeds:
        env.reset(seed=int(seed))
        targets = np.array([np.reshape(base.reference(t)[0], (2, -1)) for t in times])  # (T, 2, m)
        beyond = [np.linalg.norm(targets[:, i] - shoulder[axes], axis=1) - radius
                  for i, (shoulder, radius) in enumerate(bounds)]
        excess.append(float(max(0.0, np.max(beyond))))
    env.close()
    return excess
