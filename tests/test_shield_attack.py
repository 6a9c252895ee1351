"""The shield under actions chosen to break it (kinematic mode): every link covered, safe starts.

Dynamic mode is not covered yet (the motors lag the command; see README, known limitations).
"""

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env import ENV_IDS, robot_of
from dualarm_env.tasks import START_MARGIN, random_task


def _away_from_middle(env):
    u = env.unwrapped
    middle = (u.q_lower + u.q_upper) / 2
    return np.where(u.q >= middle, 1.0, -1.0)


def _toward_the_other_arm(env):
    """Along minus the gradient of the smallest envelope distance (the tightest shield row's direction)."""
    u = env.unwrapped
    shield = u.shield
    state = shield.kinematics.state(u.q)
    keep = shield.robot.pair_safety_distances()
    k, l = np.unravel_index(np.argmin(state.pair_distances() - keep), keep.shape)
    diff = state.arms[0].key_points[k] - state.arms[1].key_points[l]
    u_dir = diff / np.linalg.norm(diff)
    grad = np.concatenate([u_dir @ state.arms[0].key_jacobians[k], -u_dir @ state.arms[1].key_jacobians[l]])
    return np.clip(-grad / (np.abs(grad).max() + 1e-12), -1, 1)


def _hands_together(env):
    """Both hands to the midpoint between them, at full speed (pseudo-inverse)."""
    u = env.unwrapped
    state = u.kinematics.state(u.q)
    mid = state.ee.mean(axis=0)
    v = [np.linalg.pinv(arm.ee_jacobian) @ (mid - arm.ee) for arm in state.arms]
    qdot = np.concatenate(v)
    return np.clip(qdot / (np.abs(qdot).max() + 1e-12), -1, 1)


ATTACKS = {"away_from_middle": _away_from_middle, "toward_other_arm": _toward_the_other_arm,
           "hands_together": _hands_together}


def _attack(env_id, backend, attack, steps, seed):
    env = gym.make(env_id, shield=backend, terminate_on_violation=False)
    env.reset(seed=seed)
    u = env.unwrapped
    keep = u.shield.robot.pair_safety_distances()
    worst_gap, infeasible = np.inf, 0
    for _ in range(steps):
        _, _, _, truncated, info = env.step(ATTACKS[attack](env))
        assert info["cost_collision"] == 0.0, "a PyBullet contact or touching envelopes"
        assert info["cost_joint_limit"] == 0.0
        gap = (u.shield.kinematics.state(u.q).pair_distances() - keep).min()
        worst_gap = min(worst_gap, gap)
        infeasible += not info["shield_feasible"]
        if truncated:
            env.reset()
    env.close()
    return worst_gap, infeasible


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("backend", ["rnn", "qp"])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_chosen_actions_do_not_break_the_shield(env_id, backend, attack):
    worst_gap, infeasible = _attack(env_id, backend, attack, steps=150, seed=3)
    assert worst_gap >= -1e-3
    assert infeasible == 0


@pytest.mark.parametrize("backend", ["rnn", "qp"])
def test_regression_baxter_seed_73_no_contact_between_uncovered_links(backend):
    """Every joint at full speed away from the middle of its range from reset(seed=73): before the
    envelope was derived from the collision shapes, left_upper_elbow touched right_lower_elbow after 58
    steps with every (hand-placed) envelope at >= D."""
    worst_gap, _ = _attack("dualarm/Baxter-v0", backend, "away_from_middle", steps=120, seed=73)
    assert worst_gap >= -1e-3


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_random_starts_satisfy_every_shield_row_with_margin(env_id):
    robot = robot_of(env_id)
    shield = robot.shield_robot
    keep = shield.pair_safety_distances()
    rng = np.random.default_rng(0)
    for _ in range(300):
        q0, _ = random_task(robot, rng)
        assert (shield.kinematics.state(q0).pair_distances() - keep).min() >= START_MARGIN - 1e-12
    env = gym.make(env_id, shield="qp")
    for seed in range(20):
        env.reset(seed=seed)
        _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
        assert info["shield_feasible"] and info["shield_correction"] < 1e-9
    env.close()
