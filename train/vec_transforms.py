"""The training transforms on the arrays of a vector step (``train.vec_env.TrainingVecEnv``): what the
per-env wrappers of ``train.methods`` (``ActionPenalty``, ``EndOnDivergence``, ``CostPenalty``) and
``EpisodeSafety`` + SB3's ``Monitor`` did to each sub-env, done once for all of them per step.

Each transform's ``step(actions, step)`` changes the ``VectorStep`` in place (rewards, endings, info
arrays with their ``"_key"`` masks) and ``reset(mask)`` starts the episodes of the sub-envs in ``mask``.
The arithmetic is the wrappers' (float64 rewards, the same order of operations), so a run trains the same
weights and writes the same Monitor CSV rows (columns ``r, l, t`` and ``MONITOR_KEYS``) as the wrappers do.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dualarm_env.safety import COUNT_NAMES, KINDS
from dualarm_env.validation import real

# step info key -> per-episode sum written to the final info (and the Monitor CSV)
EPISODE_SUMS = {
    "cost": "ep_cost",
    **{f"cost_{kind}": f"ep_{COUNT_NAMES[kind]}" for kind in KINDS},  # every violation kind (safety.KINDS)
    "shield_correction": "ep_shield_correction",
    "shield_active": "ep_shield_interventions",
}
MONITOR_KEYS = ("cost", *(f"cost_{kind}" for kind in KINDS), "shield_correction", "termination_reason",
                *EPISODE_SUMS.values())


@dataclass
class VectorStep:
    """One step of every sub-env: observations, float64 rewards, endings and the vector info (a dict of
    arrays, each with its ``"_key"`` mask of the sub-envs that have it)."""

    obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict

    def put(self, key: str, values, mask=None):
        """``info[key] = values`` for the sub-envs in ``mask`` (default: all)."""
        self.info[key] = values
        self.info[f"_{key}"] = np.ones(len(self.rewards), dtype=bool) if mask is None else mask.copy()


class Transform:
    """A training transform (module docstring); ``close()`` releases what it holds (files)."""

    def reset(self, mask):
        pass

    def step(self, actions, step: VectorStep):
        raise NotImplementedError

    def close(self):
        pass


class ActionPenalty(Transform):
    """``reward - weight * mean(action^2)`` of the policy's own action (with the residual: the correction);
    ``info["task_reward"]`` keeps the reward before it unless an earlier transform set it."""

    def __init__(self, weight: float):
        self.weight = real("action_penalty", weight, 0.0, low_open=False)

    def step(self, actions, step):
        if "task_reward" not in step.info:
            step.put("task_reward", step.rewards.copy())
        penalty = np.mean(np.square(actions), axis=-1).astype(np.float64)
        step.rewards = step.rewards - self.weight * penalty


class EndOnDivergence(Transform):
    """``terminated`` once sum(``tracking_error``) > ``max_error`` (m), ``termination_reason`` "tracking";
    not a violation (costs and violation counts untouched)."""

    def __init__(self, max_error: float):
        self.max_error = real("max_tracking_error", max_error, 0.0)

    def step(self, actions, step):
        errors = np.asarray(step.info["tracking_error"])
        errors = np.array([np.sum(e) for e in errors]) if errors.dtype == object else np.sum(errors, axis=-1)
        over = ~step.terminated & (errors > self.max_error)
        if over.any():
            step.terminated = step.terminated | over
            reasons = np.array(step.info.get("termination_reason", np.full(len(over), None, dtype=object)),
                               dtype=object)
            reasons[over] = "tracking"
            mask = step.info.get("_termination_reason", np.zeros(len(over), dtype=bool)) | over
            step.put("termination_reason", reasons, mask)


class CostPenalty(Transform):
    """``reward - cost_weight * info["cost"]``; ``info["task_reward"]`` holds the reward before it."""

    def __init__(self, cost_weight: float = 1.0):
        self.cost_weight = real("cost_weight", cost_weight, 0.0, low_open=False)

    def step(self, actions, step):
        step.put("task_reward", step.rewards.copy())
        step.rewards = step.rewards - self.cost_weight * np.asarray(step.info["cost"], dtype=np.float64)


class EpisodeSafety(Transform):
    """Sums the per-step safety signals of each episode (``EPISODE_SUMS``) into its final info; a sub-env
    without shield keys (unshielded) gets them at 0 so that every run logs the same columns."""

    def __init__(self, n: int):
        self.sums = {key: np.zeros(n) for key in EPISODE_SUMS}

    def reset(self, mask):
        for sums in self.sums.values():
            sums[mask] = 0.0

    def step(self, actions, step):
        n = len(step.rewards)
        for key, default in (("shield_correction", 0.0), ("shield_active", False)):  # a sub-env without: 0
            mask = step.info.get(f"_{key}", np.ones(n, dtype=bool)) if key in step.info else np.zeros(n, dtype=bool)
            if not mask.all():
                values = np.full(n, default, dtype=type(default))
                if mask.any():
                    values[mask] = np.asarray(step.info[key])[mask]
                step.put(key, values)
        for key, sums in self.sums.items():
            if key in step.info:
                mask = step.info.get(f"_{key}", np.ones(n, dtype=bool))
                sums[mask] += np.asarray(step.info[key][mask], dtype=np.float64)
        ended = step.terminated | step.truncated
        if ended.any():
            for key, name in EPISODE_SUMS.items():
                step.put(name, self.sums[key].copy(), ended)


class EpisodeMonitor(Transform):
    """SB3's ``Monitor`` over all sub-envs: at each episode's end ``info["episode"] = {"r", "l", "t", *keys}``
    (the return rounded to 6 digits, its length, the seconds since the start) and, with ``files``, that row
    in sub-env i's CSV ``files[i] + ".monitor.csv"`` (SB3's ``ResultsWriter``: appended to when it exists,
    a resumed run's)."""

    def __init__(self, n: int, files=None, keys=MONITOR_KEYS, env_id: str | None = None):
        from pathlib import Path

        from stable_baselines3.common.monitor import ResultsWriter

        self.t_start, self.keys = time.time(), tuple(keys)
        self.lengths = np.zeros(n, dtype=int)
        self.rewards = np.zeros((n, 64))  # each episode's rewards so far, summed as Monitor's sum(list) sums
        self.writers = [None] * n
        for i, file in enumerate(files or []):
            if file is not None:
                append = Path(file + ".monitor.csv").exists()
                self.writers[i] = ResultsWriter(file, header={"t_start": self.t_start, "env_id": str(env_id)},
                                                extra_keys=self.keys, override_existing=not append)

    def reset(self, mask):
        self.lengths[mask] = 0

    def step(self, actions, step):
        from train.vec_env import SubInfo

        if self.lengths.max() >= self.rewards.shape[1]:
            self.rewards = np.concatenate([self.rewards, np.zeros_like(self.rewards)], axis=1)
        n = len(self.lengths)
        self.rewards[np.arange(n), self.lengths] = step.rewards
        self.lengths += 1
        ended = step.terminated | step.truncated
        if not ended.any():
            return
        episodes = np.full(n, None, dtype=object)
        for i in np.flatnonzero(ended):
            info = SubInfo(step.info, i)
            episode = {"r": round(sum(self.rewards[i, : self.lengths[i]].tolist()), 6), "l": int(self.lengths[i]),
                       "t": round(time.time() - self.t_start, 6), **{key: info[key] for key in self.keys}}
            if self.writers[i] is not None:
                self.writers[i].write_row(episode)
            episodes[i] = episode
        step.put("episode", episodes, ended)

    def close(self):
        for writer in self.writers:
            if writer is not None:
                writer.close()


class Residual:
    """The residual on the planner for every sub-env at once: ``methods.residual_action(expert(obs),
    action, scale)`` with one ``ExpertPolicy`` planning for all; ``info["action_expert"]`` its part."""

    def __init__(self, vector_env, scale: float = 1.0, planner: str = "rnn"):
        from planners.policy import ExpertPolicy

        self.scale = real("residual_scale", scale, 0.0, high=1.0)
        self.expert = ExpertPolicy(vector_env, planner=planner)
        self._obs, self._starts, self._expert = None, np.ones(vector_env.num_envs, dtype=bool), None

    def reset(self, obs, mask):
        self._obs = obs
        self._starts |= mask

    def action(self, actions):
        from train.methods import residual_action

        self._expert, _ = self.expert.predict(self._obs, episode_start=self._starts)
        self._starts[:] = False
        return residual_action(self._expert, actions, self.scale)

    def record(self, step: VectorStep, obs):
        self._obs = obs
        step.put("action_expert", self._expert)
