"""Robot descriptions: ``get_robot(name)`` for name in ``ROBOTS``."""

from dualarm_env.robots.baxter import BAXTER
from dualarm_env.robots.modular import MODULAR
from dualarm_env.robots.spec import PlannerParameters, RobotSpec, Scenario

ROBOTS = {"modular": MODULAR, "baxter": BAXTER}


def get_robot(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise ValueError(f"robot must be one of {tuple(ROBOTS)}, got {name!r}")
    return ROBOTS[name]


__all__ = ["ROBOTS", "PlannerParameters", "RobotSpec", "Scenario", "get_robot"]
