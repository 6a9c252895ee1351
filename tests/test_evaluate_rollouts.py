"""evaluate/agents/rollouts.py: one episode's metrics from scripted steps, the shield's relative correction,
and the evaluation tasks' reach excess against a planner's tracking."""

import math

import numpy as np
import pytest

from evaluate.agents import metrics, rollouts


def test_relative_correction_of_a_step():
    info = {"action_nominal": np.array([1.0, 0.0], np.float32), "action_safe": np.array([0.5, 0.0], np.float32)}
    assert rollouts.relative_correction(info) == pytest.approx(0.5)
    info = {"action_nominal": np.array([0.6, 0.8]), "action_safe": np.array([0.0, 0.0])}
    assert rollouts.relative_correction(info) == pytest.approx(1.0)
    assert math.isnan(rollouts.relative_correction({}))  # no shield
    assert math.isnan(rollouts.relative_correction({"action_nominal": np.zeros(2), "action_safe": np.zeros(2)}))


class _Scripted:
    """An env whose steps return scripted infos (a shield halving the action on every other step, a cost
    on step 3), and a policy acting 1 on every joint."""

    control_dt = 0.04

    def __init__(self, steps: int = 4, errors=(0.001, 0.002)):
        self.steps, self.t, self.errors = steps, 0, errors
        self.q, self.q_lower, self.q_upper = np.zeros(2), -np.ones(2), np.ones(2)

    @property
    def unwrapped(self):
        return self

    def reset(self, seed=None):
        self.t = 0
        return np.zeros(2), {}

    def step(self, action):
        self.t += 1
        active = self.t % 2 == 0
        info = {"tracking_error": np.array(self.errors if self.t >= 3 else (0.001, 0.002)), "min_distance": 0.5, "safety_distance": 0.1,
                "termination_reason": None, "cost": 1.0 if self.t == 3 else 0.0, "shield_active": active,
                "action_nominal": np.asarray(action, np.float32),
                "action_safe": np.asarray(action, np.float32) * (0.5 if active else 1.0)}
        return np.zeros(2), 1.0, False, self.t == self.steps, info

    def predict(self, obs, deterministic=True):
        return np.ones(2), None


def test_rollout_records_the_cost_and_the_shields_interventions_and_correction():
    env = _Scripted()
    episode = rollouts.rollout(env, env, seed=0)
    assert episode["cost"] == 1.0 and episode["length"] == 4
    assert episode["shield_interventions"] == pytest.approx(0.5)
    assert episode["shield_relative_correction"] == pytest.approx(0.25)  # (0 + 0.5 + 0 + 0.5) / 4
    assert set(metrics.METRICS) <= set(episode)
    assert episode["stalled"] == 0.0 and episode["stall_time"] == pytest.approx(0.16)  # never: the episode's 4 steps


def test_a_stall_is_the_first_step_a_hand_falls_5_cm_behind():
    env = _Scripted(steps=5, errors=(0.001, 0.06))  # from step 3 on
    episode = rollouts.rollout(env, env, seed=0)
    assert episode["stalled"] == 1.0 and episode["stall_time"] == pytest.approx(3 * 0.04)


def test_reach_excess_is_a_floor_under_any_controllers_tracking_error():
    """Task 100035 of the training stream (the committed benchmark's tasks, drawn before the split) takes arm
    1's target ~0.12 m beyond its reach: the RNN planner's largest error there is at least that; tasks whose
    targets stay inside the reach score 0."""
    import gymnasium as gym

    from evaluate.agents.rollouts import reach_excess
    from planners import ExpertPolicy

    seeds = [100035, 100001]
    excess = reach_excess("dualarm/Modular-v0", seeds, task_split="train")  # the tasks of the env below
    assert excess[0] > 0.05 and excess[1] == 0.0
    env = gym.make("dualarm/Modular-v0")
    policy = ExpertPolicy(env)
    obs, _ = env.reset(seed=seeds[0])
    worst, done = 0.0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        worst, done = max(worst, float(np.max(info["tracking_error"]))), terminated or truncated
    assert excess[0] - 0.002 <= worst  # the planner tracks to ~0.1 mm where it can: the floor is near-tight
    assert worst < excess[0] + 0.1
