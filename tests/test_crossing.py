"""The crossing task family (dualarm_env/crossing.py): the hands on target at the start, the circle's
diameter apart all along, swapping sides within 6.3 s, inside the reach; refused for a planar robot."""

import gymnasium as gym
import numpy as np
import pytest

import dualarm_env
from dualarm_env.crossing import MIN_CLEARANCE, REACH_MARGIN
from dualarm_env.tasks import make_task


def test_crossing_tasks_make_the_hands_swap_sides_apart_and_in_reach():
    robot = dualarm_env.get_robot("baxter")
    env = gym.make("dualarm/Baxter-v1", task="crossing")
    u = env.unwrapped
    (s1, r1), (s2, r2) = (arm.reach() for arm in robot.kinematics.arms)
    lateral = (s2 - s1) / np.linalg.norm(s2 - s1)
    t = np.linspace(0.0, 6.3, 400)
    for seed in range(12):
        _, info = env.reset(seed=seed)
        assert max(info["tracking_error"]) < 1e-9  # the hands start on their targets
        assert info["min_distance"] >= robot.safety_distance  # a collision-free start
        x = np.array([u.reference(ti)[0] for ti in t])  # (T, 2, 3)
        apart = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
        assert apart.min() >= robot.safety_distance + MIN_CLEARANCE - 1e-9
        np.testing.assert_allclose(apart, apart[0], rtol=1e-9)  # diametrically opposite on one circle
        side = (x[:, 1] - x[:, 0]) @ lateral
        assert side[0] > 0 and side.min() < 0  # arm 2's hand ends up on arm 1's side: they swap
        for i, (shoulder, reach) in enumerate(((s1, r1), (s2, r2))):
            assert np.linalg.norm(x[:, i] - shoulder, axis=1).max() <= reach - REACH_MARGIN + 1e-9
    env.close()


def test_the_crossing_family_is_seeded_and_split():
    env = gym.make("dualarm/Baxter-v1", task="crossing")
    first = env.reset(seed=3)[0]
    np.testing.assert_array_equal(env.reset(seed=3)[0], first)
    other = gym.make("dualarm/Baxter-v1", task="crossing", task_split="eval")
    assert not np.array_equal(other.reset(seed=3)[0], first)
    env.close()
    other.close()


def test_a_planar_robot_has_no_crossing_task():
    with pytest.raises(ValueError, match="crossing"):
        make_task("crossing", dualarm_env.get_robot("modular"))
