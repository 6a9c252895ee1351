"""Gymnasium environments for dual-arm robots on PyBullet.

``import dualarm_env`` registers the ids in ``ENV_IDS``; ``gym.make("dualarm_env:dualarm/Baxter-v0")``
works without the import.
"""

from gymnasium.envs.registration import register

from dualarm_env.env import DualArmEnv
from dualarm_env.robots import ROBOTS, get_robot

ENV_IDS = ("dualarm/Modular-v0", "dualarm/Baxter-v0")
MAX_EPISODE_STEPS = 250  # 10 s at the default 25 Hz control rate

for _env_id, _robot in zip(ENV_IDS, ("modular", "baxter")):
    register(id=_env_id, entry_point="dualarm_env.env:DualArmEnv", kwargs={"robot": _robot},
             max_episode_steps=MAX_EPISODE_STEPS)


def __getattr__(name):
    if name == "SafetyShield":  # lazy: the shield lives in planners, which imports this package
        from dualarm_env.wrappers import SafetyShield

        return SafetyShield
    raise AttributeError(name)


__all__ = ["ENV_IDS", "ROBOTS", "DualArmEnv", "SafetyShield", "get_robot"]
