"""train.bc: behaviour cloning from the RNN planner."""


import numpy as np
import pytest

pytest.importorskip("stable_baselines3")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_bc_moves_the_policy_towards_the_expert(algo):
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC

    from train.bc import collect_expert, pretrain

    obs, actions = collect_expert("dualarm/Modular-v0", 200, seed=1)
    assert obs.shape == (200, 46) and actions.shape == (200, 8) and np.all(np.abs(actions) <= 1)
    model = {"ppo": PPO, "sac": SAC}[algo]("MlpPolicy", gym.make("dualarm/Modular-v0"), seed=0, device="cpu")
    before = np.mean((model.predict(obs, deterministic=True)[0] - actions) ** 2)
    record = pretrain(model, obs, actions, epochs=10)
    after = np.mean((model.predict(obs, deterministic=True)[0] - actions) ** 2)
    assert record["loss_after"] < record["loss_before"] and after < before




def _expert_pairs_of_one_env(env_id, n_steps, seed):
    """The expert's pairs on one env, episode after episode (what collect_expert gives with one sub-env)."""
    import gymnasium as gym

    from planners.policy import ExpertPolicy

    env = gym.make(env_id)
    expert = ExpertPolicy(env)
    obs, _ = env.reset(seed=seed)
    expert.reset()
    observations, actions = [], []
    for _ in range(n_steps):
        action, _ = expert.predict(obs)
        observations.append(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
            expert.reset()
    return np.array(observations), np.array(actions)


def test_expert_data_of_sub_envs_is_each_envs_own():
    """One sub-env gives one env's pairs across an episode's end (time limit 250); three sub-envs, planned
    for in one call per step, give in turn the pairs of three envs seeded 4, 5 and 6."""
    from train.bc import collect_expert

    obs, actions = collect_expert("dualarm/Modular-v0", 260, seed=4)
    ref_obs, ref_actions = _expert_pairs_of_one_env("dualarm/Modular-v0", 260, 4)
    np.testing.assert_array_equal(obs, ref_obs)
    np.testing.assert_array_equal(actions, ref_actions)
    obs, actions = collect_expert("dualarm/Modular-v0", 90, seed=4, n_envs=3)
    assert obs.shape == (90, 46)
    for i in range(3):
        ref_obs, ref_actions = _expert_pairs_of_one_env("dualarm/Modular-v0", 30, 4 + i)
        np.testing.assert_array_equal(obs[i::3], ref_obs)
        np.testing.assert_array_equal(actions[i::3], ref_actions)
