"""train/vec_transforms.py: the training transforms on a vector step's arrays give, sub-env by sub-env,
what the per-env wrappers they replaced gave (kept below as the oracle: ActionPenalty, EndOnDivergence,
CostPenalty, EpisodeSafety and SB3's Monitor around ResidualOnExpert, in a DummyVecEnv)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from train.core import MONITOR_KEYS, _vec_env
from train.methods import ResidualOnExpert
from train.resolved import resolve
from train.vec_transforms import EPISODE_SUMS


class OldCostPenalty(gym.Wrapper):
    def __init__(self, env, cost_weight):
        super().__init__(env)
        self.cost_weight = cost_weight

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["task_reward"] = reward
        return obs, reward - self.cost_weight * float(info["cost"]), terminated, truncated, info


class OldActionPenalty(gym.Wrapper):
    def __init__(self, env, weight):
        super().__init__(env)
        self.weight = weight

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info.setdefault("task_reward", reward)
        return obs, reward - self.weight * float(np.mean(np.square(action))), terminated, truncated, info


class OldEndOnDivergence(gym.Wrapper):
    def __init__(self, env, max_error):
        super().__init__(env)
        self.max_error = max_error

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not terminated and float(np.sum(info["tracking_error"])) > self.max_error:
            terminated, info = True, {**info, "termination_reason": "tracking"}
        return obs, reward, terminated, truncated, info


class OldEpisodeSafety(gym.Wrapper):
    def reset(self, **kwargs):
        self._sums = dict.fromkeys(EPISODE_SUMS, 0.0)
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {"shield_correction": 0.0, "shield_active": False, **info}
        for key in EPISODE_SUMS:
            self._sums[key] += float(info.get(key, 0.0))
        if terminated or truncated:
            info.update({EPISODE_SUMS[key]: value for key, value in self._sums.items()})
        return obs, reward, terminated, truncated, info


def _old_env(env_id, shield, monitor_file, scale, weight, penalty, max_error, **env_kwargs):
    env = ResidualOnExpert(gym.make(env_id, shield=shield, **env_kwargs), scale=scale)
    env = OldCostPenalty(OldEndOnDivergence(OldActionPenalty(env, penalty), max_error), weight)
    return Monitor(OldEpisodeSafety(env), filename=monitor_file, info_keywords=MONITOR_KEYS)


def _rows(path):
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    return [line.split(",")[:2] + line.split(",")[3:] for line in lines]  # without t (wall-clock)


@pytest.mark.parametrize("vec_env", ["dummy", "batched"])
@pytest.mark.parametrize("shield", ["none", "rnn"])
def test_the_transforms_give_what_the_per_env_wrappers_gave(vec_env, shield, tmp_path):
    """Residual, action penalty, early termination, cost penalty, episode sums and the Monitor (its CSVs,
    its info["episode"]): the same observations, float32 rewards, dones and infos, step by step, over
    episodes ended by a violation, by the bound and by the time limit."""
    n, kwargs = 3, {"terminate_on_violation": True, "max_episode_steps": 40, "task_split": "train"}
    cfg = resolve({"env": "dualarm/Modular-v1", "shield": shield, "residual": True, "residual_scale": 1.0,
                   "action_penalty": 0.1, "max_tracking_error": 0.3, "constraint": "penalty", "cost_weight": 2.0,
                   "env_kwargs": kwargs, "vec_env": vec_env, "log_dir": str(tmp_path)})
    (tmp_path / "new").mkdir()
    new = _vec_env(cfg, n, type("Folder", (), {"monitor_file": lambda self, i: str(tmp_path / "new" / str(i))})())
    old_shield = None if shield == "none" else shield
    old = DummyVecEnv([lambda i=i: _old_env("dualarm/Modular-v1", old_shield, str(tmp_path / f"old{i}"), 1.0, 2.0, 0.1,
                                            0.3, **kwargs) for i in range(n)])
    for venv in (new, old):
        venv.seed(7)
    np.testing.assert_array_equal(new.reset(), old.reset())
    rng, ended = np.random.default_rng(0), {"env": 0, "bound": 0, "time": 0}
    for _ in range(150):
        actions = rng.uniform(-1, 1, (n, *new.action_space.shape)).astype(np.float32)
        actions[0] = 1.0  # every joint one way: off the targets, past the bound
        actions[1] *= 0.01  # near the planner: to the time limit
        actions[2] = np.resize([1.0, -1.0], actions.shape[1])  # into a joint limit (unshielded)
        obs, rewards, dones, infos = new.step(actions)
        obs_ref, rewards_ref, dones_ref, infos_ref = old.step(actions)
        np.testing.assert_array_equal(obs, obs_ref)
        np.testing.assert_array_equal(rewards, rewards_ref)
        np.testing.assert_array_equal(dones, dones_ref)
        for info, ref in zip(infos, infos_ref):
            assert set(info) == set(ref)
            for key in ref:
                if isinstance(ref[key], np.ndarray):
                    np.testing.assert_array_equal(info[key], ref[key])
                elif key == "episode":
                    assert {**info[key], "t": 0} == {**ref[key], "t": 0}
                else:
                    assert info[key] == ref[key], key
            if "episode" in ref:
                reason = ref["termination_reason"]
                ended["time" if ref["TimeLimit.truncated"] else "bound" if reason == "tracking" else "env"] += 1
    assert ended["bound"] and ended["time"] and (ended["env"] or shield != "none"), ended
    new.close()
    old.close()
    for i in range(n):
        assert _rows(tmp_path / "new" / f"{i}.monitor.csv") == _rows(tmp_path / f"old{i}.monitor.csv")
