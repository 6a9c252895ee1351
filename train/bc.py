"""Behaviour cloning from the RNN planner to initialise a PPO or SAC actor.

A few dozen lines instead of the ``imitation`` package: imitation 1.0.1 pins gymnasium~=0.29 and
stable-baselines3~=2.2.1 (we run gymnasium 1.x and SB3 2.9) and its BC trains ActorCriticPolicy (PPO)
only. Here the policy's deterministic action (PPO: the Gaussian mean; SAC: tanh of the actor's mean) is
regressed onto the expert's action with MSE.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def collect_expert(env_id: str, n_steps: int, seed: int = 0, solver: str = "rnn", task_split: str = "train",
                   n_envs: int = 1):
    """``n_steps`` (obs, action) pairs of ``ExpertPolicy(solver)`` on unshielded envs (the expert is safe), on
    training tasks (``task_split``: the evaluation tasks stay held out): ``n_envs`` sub-envs of the vector env
    (``gym.make_vec``; sub-env i seeded ``seed + i``), the expert planning for all of them in one call per
    step; the pairs in step order, sub-envs in turn. With one sub-env, the pairs of one env from ``seed``."""
    from gymnasium.vector import AutoresetMode

    from planners.policy import ExpertPolicy

    envs = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, task_split=task_split)
    expert = ExpertPolicy(envs, planner=solver)
    obs, _ = envs.reset(seed=seed)
    starts = np.ones(n_envs, dtype=bool)
    observations, actions = [], []
    while len(observations) * n_envs < n_steps:
        action, _ = expert.predict(obs, episode_start=starts)
        observations.append(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = envs.step(action)
        starts = terminated | truncated  # these sub-envs start a new episode (reset in the same step)
    envs.close()
    return (np.concatenate(observations)[:n_steps].astype(np.float32),
            np.concatenate(actions)[:n_steps].astype(np.float32))


def _deterministic_action(model, obs):
    if hasattr(model.policy, "actor"):  # SAC: squashed mean
        return model.policy.actor(obs, deterministic=True)
    return model.policy.get_distribution(obs).distribution.mean  # PPO: Gaussian mean


def pretrain(model, observations, actions, epochs: int = 20, batch_size: int = 256, lr: float = 1e-3,
             seed: int = 0) -> dict:
    """Fit ``model``'s actor to (observations, actions) in place; return the MSE before and after.

    With VecNormalize, its running statistics are first seeded with the expert observations, so the
    cloned policy sees the same normalised inputs when RL starts.
    """
    import torch

    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        vec_normalize.obs_rms.update(observations)
        observations = vec_normalize.normalize_obs(observations)
    obs = torch.as_tensor(observations, dtype=torch.float32, device=model.device)
    target = torch.as_tensor(actions, dtype=torch.float32, device=model.device)
    params = model.policy.actor.parameters() if hasattr(model.policy, "actor") else model.policy.parameters()
    optimizer = torch.optim.Adam(params, lr=lr)
    generator = torch.Generator().manual_seed(seed)

    def loss_of(o, a):
        return torch.mean((_deterministic_action(model, o) - a) ** 2)

    with torch.no_grad():
        before = float(loss_of(obs, target))
    model.policy.set_training_mode(True)
    for _ in range(epochs):
        for idx in torch.randperm(len(obs), generator=generator).split(batch_size):
            loss = loss_of(obs[idx], target[idx])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    model.policy.set_training_mode(False)
    with torch.no_grad():
        after = float(loss_of(obs, target))
    return {"samples": len(obs), "epochs": epochs, "loss_before": before, "loss_after": after}
