"""Actions chosen to break a shield, for testing one as an attacker would (tests, benchmarks).

Each is ``attack(env) -> action`` in [-1, 1] for a DualArmEnv, shielded or not (the attacks aim at the
robot's envelope, what a shield keeps apart); ``vector_attack(vector_env, attack)`` gives one per sub-env
of a vector env.
"""

from __future__ import annotations

import numpy as np


def away_from_middle(env):
    """Every joint at full speed away from the middle of its range: into the limits, arms swinging wide."""
    u = env.unwrapped
    return np.where(u.q >= (u.q_lower + u.q_upper) / 2, 1.0, -1.0)


def toward_the_other_arm(env):
    """Along minus the gradient of the tightest envelope pair's distance (its shield row's direction)."""
    u = env.unwrapped
    envelope = u.robot.enveloped  # the shield's points and radii
    state = envelope.kinematics.state(u.q)
    keep = envelope.pair_safety_distances()
    k, l = np.unravel_index(np.argmin(state.pair_distances() - keep), keep.shape)
    diff = state.arms[0].key_points[k] - state.arms[1].key_points[l]
    unit = diff / np.linalg.norm(diff)
    grad = np.concatenate([unit @ state.arms[0].key_jacobians[k], -unit @ state.arms[1].key_jacobians[l]])
    return np.clip(-grad / (np.abs(grad).max() + 1e-12), -1.0, 1.0)


def toward_the_body(env):
    """Along minus the gradient of the tightest pair of a whole-body env's world (an arm sphere and a fixed
    link, an obstacle or a link of its own arm: dualarm_env/body.py); without one, ``toward_the_other_arm``."""
    u = env.unwrapped
    world = getattr(u, "world", None)
    if world is None or world.empty:
        return toward_the_other_arm(env)
    chain = world.robot.enveloped.kinematics

    def distances(q):
        arms = chain.state(q).arms
        return world.signed_distances(arms[0].points, arms[1].points).copy()

    d = distances(u.q)
    r, eps = int(np.argmin(d)), 1e-6
    grad = np.array([(distances(u.q + eps * np.eye(u.robot.n)[j])[r] - d[r]) / eps for j in range(u.robot.n)])
    return np.clip(-grad / (np.abs(grad).max() + 1e-12), -1.0, 1.0)


def hands_together(env):
    """Both hands to the midpoint between them at full speed (pseudo-inverse of each hand's Jacobian)."""
    u = env.unwrapped
    state = u.kinematics.state(u.q)
    mid = state.ee.mean(axis=0)
    qdot = np.concatenate([np.linalg.pinv(arm.ee_jacobian) @ (mid - arm.ee) for arm in state.arms])
    return np.clip(qdot / (np.abs(qdot).max() + 1e-12), -1.0, 1.0)


def random_actions(env):
    return env.action_space.sample()


def _step_index(env) -> int:
    u = env.unwrapped
    return round(u.sim_time / u.control_dt)


def alternating(env):
    """Toward the other arm for 7 steps, then away from the middle for 7: the RNN's hardest switches."""
    return (toward_the_other_arm if _step_index(env) // 7 % 2 == 0 else away_from_middle)(env)


def chattering(env):
    """Every joint at full speed away from the middle, the sign flipping every 2 steps."""
    return away_from_middle(env) * (1.0 if _step_index(env) // 2 % 2 == 0 else -1.0)


ATTACKS = {"away_from_middle": away_from_middle, "toward_other_arm": toward_the_other_arm,
           "hands_together": hands_together, "random": random_actions, "alternating": alternating,
           "chattering": chattering, "toward_the_body": toward_the_body}


def attack_rollout(env, attack: str, steps: int, seed: int = 0, options: dict | None = None) -> dict:
    """Drive a shielded env (``terminate_on_violation=False`` recommended) with one attack; what broke.
    ``options`` go to every reset (e.g. ``{"model_draw": {...}}``: the model errors to attack at)."""
    if attack not in ATTACKS:
        raise ValueError(f"attack must be one of {tuple(ATTACKS)}, got {attack!r}")
    u = env.unwrapped
    env.reset(seed=seed, options=options)
    env.action_space.seed(seed)
    keep = u.shield.robot.pair_safety_distances()
    out = {"collisions": 0, "limit_violations": 0, "body_collisions": 0, "obstacle_collisions": 0,
           "infeasible_steps": 0, "worst_gap_m": np.inf, "fallbacks": 0}
    calls0, fallbacks0 = u.shield.calls, u.shield.fallbacks
    for _ in range(steps):
        _, _, _, truncated, info = env.step(ATTACKS[attack](env))
        out["collisions"] += int(info["cost_collision"])
        out["limit_violations"] += int(info["cost_joint_limit"])
        out["body_collisions"] += int(info["cost_body_collision"])
        out["obstacle_collisions"] += int(info["cost_obstacle_collision"])
        out["infeasible_steps"] += int(not info["shield_feasible"])
        out["worst_gap_m"] = min(out["worst_gap_m"], float((u.shield.kinematics.state(u.q).pair_distances() - keep).min()))
        if truncated:
            env.reset(options=options)
    out["fallbacks"] = u.shield.fallbacks - fallbacks0
    out["fallback_rate"] = out["fallbacks"] / max(u.shield.calls - calls0, 1)
    return out


class _SubEnvView:
    """What an attack reads of a DualArmEnv, for sub-env i of the batched vector env (dualarm_env/vector.py)."""

    def __init__(self, vector_env, i: int):
        t = vector_env.template
        self.unwrapped = self
        self.q, self.sim_time = vector_env.state.q[i], float(vector_env.state.sim_time[i])
        self.q_lower, self.q_upper, self.control_dt = t.q_lower, t.q_upper, t.control_dt
        self.robot, self.kinematics = vector_env.robot, vector_env.kinematics
        self.action_space = vector_env.single_action_space  # random: its own generator (seed it to repeat)


def vector_attack(vector_env, attack: str) -> np.ndarray:
    """(num_envs, n) actions: ``attack`` computed for every sub-env of ``vector_env`` (the batched env, or a
    SyncVectorEnv of DualArmEnvs)."""
    if attack not in ATTACKS:
        raise ValueError(f"attack must be one of {tuple(ATTACKS)}, got {attack!r}")
    envs = getattr(vector_env, "envs", None)
    if envs is None:
        envs = [_SubEnvView(vector_env, i) for i in range(vector_env.num_envs)]
    return np.stack([ATTACKS[attack](env) for env in envs])
