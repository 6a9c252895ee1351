"""Robot descriptions, one module each, registered by name: ``get_robot(name)`` for name in ``ROBOTS``."""

from dualarm_env.robots import baxter, modular  # noqa: F401  (each registers itself)
from dualarm_env.robots.registry import ENV_ROBOTS, ROBOTS, env_ids, get_robot, register_robot, robot_of
from dualarm_env.robots.spec import PlannerParameters, RobotSpec, Scenario

__all__ = ["ENV_ROBOTS", "ROBOTS", "PlannerParameters", "RobotSpec", "Scenario", "env_ids", "get_robot",
           "register_robot", "robot_of"]
