"""A planner as a policy (planners/policy.py): ExpertPolicy reproduces the planner, runs on vector envs,
refuses another env's observations; ``solver=`` is the deprecated name of ``planner=``."""

import gymnasium as gym
import numpy as np
import pytest

from evaluate.scenarios import run_scenario
from planners import ExpertPolicy


@pytest.mark.parametrize("scenario", ["regulation", "tracking"])
def test_expert_policy_reproduces_the_planner_scenario(scenario):
    reference = run_scenario("modular", scenario, "rnn", duration=3.0, solution_error=False)
    env = gym.make("dualarm/Modular-v0", task=scenario, control_dt=1e-3, physics_dt=1e-3,
                   terminate_on_violation=False, max_episode_steps=10_000)
    policy = ExpertPolicy(env, planner="rnn")
    obs, _ = env.reset(seed=0)
    errors, distances = [], []
    for _ in range(3000):
        action, _ = policy.predict(obs)
        obs, _, _, _, info = env.step(action)
        errors.append(info["tracking_error"])
        distances.append(info["min_distance"])
    # the policy reads q from the float32 observation: differences of ~1e-9 m, nothing more
    np.testing.assert_allclose(np.array(errors), reference.traces["error"], atol=1e-6)
    np.testing.assert_allclose(distances, reference.traces["min_distance"], atol=1e-6)
    env.close()


@pytest.mark.parametrize("planner", ["rnn", "qp", "jmpi"])
def test_expert_policy_on_vector_env(planner):
    vec = gym.make_vec("dualarm/Modular-v0", num_envs=2, vectorization_mode="sync")
    policy = ExpertPolicy(vec.envs[0], planner=planner)
    obs, _ = vec.reset(seed=0)
    total = np.zeros(2)
    for _ in range(50):
        actions, _ = policy.predict(obs)
        assert actions.shape == (2,) + vec.single_action_space.shape
        obs, reward, *_ = vec.step(actions)
        total += reward
    assert np.all(total > 40), "the expert should track a random task well from the start"
    vec.close()


def test_expert_policy_refuses_another_envs_observation():
    modular = gym.make("dualarm/Modular-v0")
    policy = ExpertPolicy(modular, planner="rnn")
    baxter = gym.make("dualarm/Baxter-v0")
    obs, _ = baxter.reset(seed=0)
    with pytest.raises(ValueError, match="observation must have shape"):
        policy.predict(obs)
    modular.close()
    baxter.close()



def test_solver_is_a_deprecated_name_of_planner():
    env = gym.make("dualarm/Modular-v0")
    with pytest.warns(DeprecationWarning, match="planner="):
        old = ExpertPolicy(env, solver="jmpi")
    assert old.planner == "jmpi" and ExpertPolicy(env, "jmpi").planner == "jmpi"
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(old.predict(obs)[0], ExpertPolicy(env, planner="jmpi").predict(obs)[0])
    assert ExpertPolicy(env, planner="daqp").planner == "daqp"  # an alias of "qp" (old run configs)
    with pytest.raises(ValueError, match="planner must be one of"):
        ExpertPolicy(env, planner="rrt")
    env.close()


def test_solver_is_the_deprecated_name_of_planner():
    env = gym.make("dualarm/Modular-v0")
    with pytest.warns(DeprecationWarning, match="planner="):
        old = ExpertPolicy(env, solver="jmpi")
    with pytest.warns(DeprecationWarning, match=r"\.planner"):
        assert old.solver == "jmpi" == old.planner
    with pytest.raises(ValueError, match="planner= only"):
        ExpertPolicy(env, planner="qp", solver="jmpi")


def _limit_keeping_planners():
    from dualarm_env.robots import get_robot
    from planners import make_planner
    from planners.planner_registry import planner_names

    return [name for name in planner_names() if make_planner(name, get_robot("modular")).keeps_limits]


def _run_expert(env_id, task, planner, control_dt, steps=None):
    """(steps run, termination reason, worst joint excess over every substep's q) of the expert, unshielded."""
    env = gym.make(env_id, task=task, control_dt=control_dt, max_episode_steps=10_000)
    base = env.unwrapped
    policy = ExpertPolicy(env, planner=planner)
    obs, _ = env.reset(seed=0)
    steps = steps or round(15.0 / control_dt)
    worst, reason = -np.inf, None
    for step in range(steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, _, info = env.step(action)
        worst = max(worst, float(np.max(np.maximum(base.q - base.q_upper, base.q_lower - base.q))))
        if terminated:
            reason = info["termination_reason"]
            break
    env.close()
    return step + 1, reason, worst


@pytest.mark.parametrize("control_dt", [pytest.param(0.02, marks=pytest.mark.slow), 0.04, 0.05])
@pytest.mark.parametrize("planner", ["rnn", "qp"])
def test_expert_runs_the_papers_baxter_circles_without_a_limit_violation(planner, control_dt):
    """The float32 observation and action round q and the command by ~1e-7: without the box that holds for
    every q within the rounding, and the action rounded inwards, the rnn and qp experts end this task on a
    3e-8 rad "joint_limit" at 1.5 s (0.05), 6.8 s (0.04). The full 15 s, no substep past a limit."""
    steps, reason, worst = _run_expert("dualarm/Baxter-v0", "circles", planner, control_dt)
    assert reason is None and steps == round(15.0 / control_dt)
    assert worst <= 0.0


@pytest.mark.slow
@pytest.mark.parametrize("control_dt", [0.02, 0.04, 0.05])
@pytest.mark.parametrize("env_id, task", [("dualarm/Modular-v0", t) for t in ("random", "random_within_reach",
                                                                             "regulation", "tracking")]
                         + [("dualarm/Baxter-v0", t) for t in ("random", "random_within_reach", "circles")])
def test_every_limit_keeping_planner_runs_every_named_task_without_a_violation(env_id, task, control_dt):
    for planner in _limit_keeping_planners():
        steps, reason, worst = _run_expert(env_id, task, planner, control_dt)
        assert reason is None, (planner, steps, reason, worst)


def test_action_within_rounds_towards_the_inside_of_the_box():
    from planners.policy import action_within

    qdot_max = np.array([2.0, 1.5, 3.0])
    lb = np.array([-4.0618290730876083e-07, -1.5, 0.3])
    ub = np.array([2.0, 1e-9, 0.3 + 1e-7])
    action = action_within(lb, qdot_max, lb, ub)
    assert action.dtype == np.float32
    command = action.astype(float) * qdot_max
    assert np.all(command >= lb) and np.all(command <= ub)  # exact, no tolerance
    plain = np.clip(lb / qdot_max, -1, 1).astype(np.float32).astype(float) * qdot_max
    assert np.any((plain < lb) | (plain > ub)), "the case must need the inward rounding"
