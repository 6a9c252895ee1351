"""SB3's VecEnv over a Gymnasium vector env of DualArmEnvs, with the training transforms on its arrays.

``TrainingVecEnv(vector_env, transforms, residual)`` steps every sub-env in one call of ``vector_env`` (the
batched, compiled one of dualarm_env.vector, or a ``SyncVectorEnv`` of single envs for ``--vec-env dummy``,
both made with autoreset disabled) and applies the training transforms of ``train/vec_transforms.py``
(action penalty, early termination, cost penalty, episode safety sums, the Monitor and its CSVs) to the
step's arrays: no per-sub-env Python wrapper, no stand-in env. With ``residual``, one ``ExpertPolicy`` plans
for every sub-env and the policy's action adds to it (``methods.residual_action``, ``ResidualOnExpert``'s
rule). SB3's conventions follow (a done sub-env resets in the same step, ``infos[i]["terminal_observation"]``,
``"TimeLimit.truncated"``; rewards float32); each ``infos[i]`` is a ``SubInfo``, sub-env i's view of the
step's info arrays in a single env's types, read when a key is read.
"""

from __future__ import annotations

from collections.abc import MutableMapping

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from train.vec_transforms import Residual, VectorStep


class SubInfo(MutableMapping):
    """Sub-env ``i``'s info out of a vector env's (one dict of arrays with ``"_key"`` masks), in a single
    env's types (Python numbers, a copy for an array entry, nested dicts), each key converted when first
    read; what is set on it stays on it."""

    __slots__ = ("_gone", "_i", "_info", "_own")

    def __init__(self, info: dict, i: int):
        self._info, self._i, self._own, self._gone = info, i, {}, set()

    def _has(self, key) -> bool:
        if key in self._gone or not isinstance(key, str) or key.startswith("_") or key not in self._info:
            return False
        mask = self._info.get(f"_{key}")
        return mask is None or bool(mask[self._i])

    def __getitem__(self, key):
        if key in self._own:
            return self._own[key]
        if not self._has(key):
            raise KeyError(key)
        value = self._info[key]
        if isinstance(value, dict):
            item = sub_info(value, self._i)
        else:
            item = value[self._i]
            item = item.item() if isinstance(item, np.generic) else np.array(item) if isinstance(item, np.ndarray) else item
        self._own[key] = item
        return item

    def __setitem__(self, key, value):
        self._own[key] = value
        self._gone.discard(key)

    def __delitem__(self, key):
        if key not in self._own and not self._has(key):
            raise KeyError(key)
        self._own.pop(key, None)
        self._gone.add(key)

    def __iter__(self):
        shared = [key for key in self._info if self._has(key)]
        yield from shared
        yield from (key for key in self._own if key not in shared)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __repr__(self) -> str:
        return f"SubInfo({dict(self)!r})"


def sub_info(info: dict, i: int) -> dict:
    """Sub-env i's info as a plain dict (``SubInfo``'s types)."""
    return dict(SubInfo(info, i))


class TrainingVecEnv(VecEnv):
    """SB3's VecEnv of the sub-envs of ``vector_env`` (autoreset disabled) with ``transforms`` applied in
    order to each step (``train.vec_transforms``) and, with ``residual``, the policy's action added to the
    expert's (module docstring)."""

    def __init__(self, vector_env, transforms=(), residual: Residual | None = None):
        from gymnasium.vector import AutoresetMode

        if vector_env.metadata.get("autoreset_mode") != AutoresetMode.DISABLED:
            raise ValueError("vector_env must be made with autoreset_mode=AutoresetMode.DISABLED (this adapter resets "
                             "sub-envs itself)")
        self.vector_env, self.transforms, self.residual = vector_env, list(transforms), residual
        super().__init__(vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space)
        self._actions = None

    def reset(self):
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, info = self.vector_env.reset(seed=seeds)
        everyone = np.ones(self.num_envs, dtype=bool)
        self._started(obs, everyone)
        self.reset_infos = [SubInfo(info, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return self._observations(obs)

    def _started(self, obs, mask):
        if self.residual is not None:
            self.residual.reset(obs, mask)
        for transform in self.transforms:
            transform.reset(mask)

    def _observations(self, obs) -> np.ndarray:
        return np.asarray(obs, dtype=self.observation_space.dtype).reshape(self.num_envs, *self.observation_space.shape)

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        actions = self._actions
        applied = actions if self.residual is None else self.residual.action(actions)
        obs, rewards, terminated, truncated, info = self.vector_env.step(applied)
        step = VectorStep(self._observations(obs), np.asarray(rewards, dtype=np.float64),
                          np.array(terminated, dtype=bool), np.array(truncated, dtype=bool), dict(info))
        if self.residual is not None:
            self.residual.record(step, obs)
        for transform in self.transforms:
            transform.step(actions, step)
        dones = step.terminated | step.truncated
        step.put("TimeLimit.truncated", step.truncated & ~step.terminated)
        infos = [SubInfo(step.info, i) for i in range(self.num_envs)]
        out = step.obs
        if dones.any():  # SB3's convention: reset now, the last observation in the info
            reset_obs, reset_info = self.vector_env.reset(options={"reset_mask": dones})
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = out[i].copy()
                self.reset_infos[i] = SubInfo(reset_info, i)
            out = out.copy()
            out[dones] = self._observations(reset_obs)[dones]
            self._started(reset_obs, dones)
        return out, step.rewards.astype(np.float32), dones, infos

    def close(self):
        for transform in self.transforms:
            transform.close()
        self.vector_env.close()

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices

    def _sub_env(self, i):
        envs = getattr(self.vector_env, "envs", None)  # a SyncVectorEnv's; the batched env has none
        return envs[i] if envs is not None else self.vector_env

    def get_attr(self, attr_name, indices=None):
        return [getattr(self._sub_env(i), attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        for i in self._indices(indices):
            setattr(self._sub_env(i), attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [getattr(self._sub_env(i), method_name)(*method_args, **method_kwargs) for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        """True for SB3's ``Monitor`` when the array Monitor runs (``evaluate_policy`` then reads its
        ``info["episode"]``, as it does a Monitor's), and for a transform's class that runs."""
        from stable_baselines3.common.monitor import Monitor

        from train.vec_transforms import EpisodeMonitor

        classes = {type(t) for t in self.transforms} | ({Monitor} if any(isinstance(t, EpisodeMonitor)
                                                                        for t in self.transforms) else set())
        return [wrapper_class in classes for _ in self._indices(indices)]
