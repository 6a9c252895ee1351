"""The shield under actions chosen to break it (kinematic mode): every link covered, safe starts.

Dynamic mode is not covered yet (the motors lag the command; see README, known limitations).
"""

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env import ENV_IDS, robot_of
from dualarm_env.tasks import START_MARGIN, random_task
from planners.attacks import ATTACKS, attack_rollout


def _attack(env_id, backend, attack, steps, seed):
    env = gym.make(env_id, shield=backend, terminate_on_violation=False)
    out = attack_rollout(env, attack, steps, seed)
    env.close()
    assert out["collisions"] == 0, "a PyBullet contact or touching envelopes"
    assert out["limit_violations"] == 0
    return out["worst_gap_m"], out["infeasible_steps"]


@pytest.mark.parametrize("steps, seed", [(150, 3), pytest.param(5000, 11, marks=pytest.mark.slow, id="long")])
@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("backend", ["rnn", "qp"])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_chosen_actions_do_not_break_the_shield(env_id, backend, attack, steps, seed):
    """150 steps each by default; the slow set, 5,000 steps (100,000 physics steps) per combination."""
    worst_gap, infeasible = _attack(env_id, backend, attack, steps=steps, seed=seed)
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
