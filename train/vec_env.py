"""SB3's VecEnv over a Gymnasium vector env of DualArmEnvs (the batched, compiled one of dualarm_env.vector).

``BatchedVecEnv(vector_env, wrap)`` steps all sub-envs in one call (dualarm_env/vector.py) and gives SB3
what its DummyVecEnv of single envs gives: each sub-env's training wrappers (Monitor with its CSV,
EpisodeSafety, CostPenalty, ...; ``wrap(env, rank)``) run unchanged on a ``SubEnvResult``, a stand-in env
that returns that sub-env's part of the vector step; SB3's conventions follow (a done sub-env resets in
the same step, ``infos[i]["terminal_observation"]``, ``"TimeLimit.truncated"``; rewards float32). The
vector env runs with autoreset disabled, so an episode a wrapper ends (``EndOnDivergence``) resets too.
With ``residual``, one ``ExpertPolicy`` plans for every sub-env and the policy's action adds to it
(``ResidualOnExpert``'s rule, its ``info["action_expert"]``). For the same seeds and actions the
observations, rewards, dones and infos equal those of the DummyVecEnv path (tests/test_train_vec_env.py).
"""

from __future__ import annotations

from collections.abc import Callable
from copy import deepcopy

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class SubEnvResult(gym.Env):
    """One sub-env as its wrappers see it: ``reset`` and ``step`` return what the vector env gave it; the
    planning interface (``robot``, ``control_dt``, ``observation_layout``) is the vector env's."""

    def __init__(self, vector_env, index: int):
        self.index = index
        self.observation_space, self.action_space = vector_env.single_observation_space, vector_env.single_action_space
        self.render_mode = None
        template = getattr(vector_env, "template", None) or vector_env.envs[0].unwrapped
        self.robot, self.control_dt = template.robot, template.control_dt
        self.observation_layout = template.observation_layout
        self.reset_result = self.step_result = None

    def reset(self, *, seed=None, options=None):
        return self.reset_result

    def step(self, action):
        return self.step_result


def sub_info(info: dict, i: int) -> dict:
    """Sub-env i's info out of a vector env's (one dict of arrays with ``"_key"`` masks), in a single env's
    types (Python numbers, arrays for array entries, nested dicts)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or not info.get(f"_{key}", np.ones(i + 1, dtype=bool))[i]:
            continue
        if isinstance(value, dict):
            out[key] = sub_info(value, i)
            continue
        item = value[i]
        out[key] = item.item() if isinstance(item, np.generic) else item
    return out


class BatchedVecEnv(VecEnv):
    """SB3's VecEnv of the sub-envs of ``vector_env`` (a Gymnasium VectorEnv made with
    ``autoreset_mode=DISABLED``), each with its wrappers ``wrap(SubEnvResult, rank)`` (module docstring)."""

    def __init__(self, vector_env, wrap: Callable[[gym.Env, int], gym.Env], residual: dict | None = None):
        from gymnasium.vector import AutoresetMode

        if vector_env.metadata.get("autoreset_mode") != AutoresetMode.DISABLED:
            raise ValueError("vector_env must be made with autoreset_mode=AutoresetMode.DISABLED (this adapter resets "
                             "sub-envs itself)")
        self.vector_env = vector_env
        n = vector_env.num_envs
        self.stand_ins = [SubEnvResult(vector_env, i) for i in range(n)]
        self.envs = [wrap(env, i) for i, env in enumerate(self.stand_ins)]
        super().__init__(n, self.envs[0].observation_space, self.envs[0].action_space)
        self.expert, self.residual_scale = None, 1.0
        if residual is not None:
            from planners.policy import ExpertPolicy

            self.expert = ExpertPolicy(self.stand_ins[0], planner=residual.get("planner", "rnn"))
            self.residual_scale = float(residual.get("scale", 1.0))
        self._obs = None  # the vector env's last observations (the expert reads them)
        self._starts = np.ones(n, dtype=bool)  # sub-envs reset since the expert's last plan
        self._actions = None

    def reset(self):
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, info = self.vector_env.reset(seed=seeds)
        self._obs, self._starts[:] = obs, True
        out = np.zeros((self.num_envs, *self.observation_space.shape), dtype=self.observation_space.dtype)
        for i, env in enumerate(self.envs):
            self.stand_ins[i].reset_result = (obs[i], sub_info(info, i))
            out[i], self.reset_infos[i] = env.reset(seed=self._seeds[i])
        self._reset_seeds()
        self._reset_options()
        return out

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        actions = self._actions
        applied, expert = actions, None
        if self.expert is not None:  # ResidualOnExpert: clip(expert(obs) + scale a, -1, 1)
            expert, _ = self.expert.predict(self._obs, episode_start=self._starts)
            self._starts[:] = False
            applied = np.clip(expert + self.residual_scale * np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        obs, rewards, terminated, truncated, info = self.vector_env.step(applied)
        n = self.num_envs
        out = np.zeros((n, *self.observation_space.shape), dtype=self.observation_space.dtype)
        out_rewards, dones, infos = np.zeros(n, dtype=np.float32), np.zeros(n, dtype=bool), [None] * n
        for i, env in enumerate(self.envs):
            step_info = sub_info(info, i)
            if expert is not None:
                step_info["action_expert"] = expert[i]
            self.stand_ins[i].step_result = (obs[i], float(rewards[i]), bool(terminated[i]), bool(truncated[i]),
                                             step_info)
            out[i], out_rewards[i], ended, cut, infos[i] = env.step(actions[i])
            dones[i] = ended or cut
            infos[i]["TimeLimit.truncated"] = cut and not ended
        if dones.any():  # SB3's convention: reset now, the last observation in the info
            reset_obs, reset_info = self.vector_env.reset(options={"reset_mask": dones})
            self._starts |= dones
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = out[i].copy()
                self.stand_ins[i].reset_result = (reset_obs[i], sub_info(reset_info, i))
                out[i], self.reset_infos[i] = self.envs[i].reset()
            obs = reset_obs
        self._obs = obs
        return out, out_rewards, dones, deepcopy(infos)

    def close(self):
        self.vector_env.close()

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.envs[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        for i in self._indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [getattr(self.envs[i], method_name)(*method_args, **method_kwargs) for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        from stable_baselines3.common import env_util

        return [env_util.is_wrapped(self.envs[i], wrapper_class) for i in self._indices(indices)]
