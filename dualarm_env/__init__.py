"""Gymnasium environments for dual-arm robots on PyBullet, on a robot-model core of their own.

The core (``robots``: RobotSpec and the robot registry; ``kinematics``; ``envelope``; ``filters``: the
action-filter interface) needs only numpy and numba: ``planners`` builds on it without gymnasium or
pybullet. ``import dualarm_env`` registers every robot's Gymnasium ids (``env_ids()``; ``ENV_IDS`` holds
the built-in robots' ids) when gymnasium is installed; ``gym.make("dualarm_env:dualarm/Baxter-v0")`` works
without the import. ``DualArmEnv`` and the wrappers load gymnasium and pybullet when first used.
"""

import importlib

from dualarm_env.robots import (
    ENV_ROBOTS,
    ROBOTS,
    RobotSpec,
    Scenario,
    env_ids,
    get_robot,
    register_robot,
    robot_of,
)

ENV_IDS = env_ids()  # the built-in robots' ids (env_ids() also lists robots registered later)
from dualarm_env.tracks import TRACK_IDS

_ENV_LAYER = {"DualArmEnv": "dualarm_env.env", "SafetyShield": "dualarm_env.wrappers",
              "SafetyGymnasiumStep": "dualarm_env.wrappers", "PlannerParameters": "dualarm_env.robots.spec"}


def __getattr__(name):
    if name in _ENV_LAYER:  # gymnasium and pybullet load here, not with the core
        return getattr(importlib.import_module(_ENV_LAYER[name]), name)
    raise AttributeError(f"module 'dualarm_env' has no attribute {name!r}")


__all__ = ["ENV_IDS", "ENV_ROBOTS", "ROBOTS", "TRACK_IDS", "DualArmEnv", "RobotSpec", "SafetyGymnasiumStep",
           "SafetyShield", "Scenario", "env_ids", "get_robot", "register_robot", "robot_of"]

try:
    importlib.import_module("gymnasium")
except ImportError:  # the core alone: nothing to register the ids with
    pass
else:
    importlib.import_module("dualarm_env.registration").register_env_ids()

importlib.import_module("dualarm_env.plugins").load_entry_points()  # "dualarm.robots" plugins (last: they import us)
