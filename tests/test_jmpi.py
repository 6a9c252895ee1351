"""The pseudo-inverse baseline (planners/jmpi.py, Section III-A-3)."""

import numpy as np
import pytest

from dualarm_env import DualArmEnv, get_robot
from evaluate.scenarios import run_scenario
from planners import (
    JMPIPlanner,
)


def test_jmpi_violates_a_limit_in_the_comparison_scenario():
    """In the regulation scenario JMPI keeps D but drives a joint past its limit (the RNN does not)."""
    m = run_scenario("modular", "regulation", "jmpi", 10.0, solution_error=False).metrics
    assert m["min_distance_m"] >= m["safety_distance_m"]
    assert m["joint_limit_violation_rad"] > 0.01 or m["velocity_limit_violation_rad_s"] > 0.01


def _closest_approach(scenario: str, gain: float, control_dt: float = 4e-3) -> float:
    """The smallest key-point distance over the scenario's 10 s with JMPI at ``gain`` (kinematic mode)."""
    spec = get_robot("modular")
    env = DualArmEnv(robot="modular", task=scenario, mode="kinematic", control_dt=control_dt,
                     physics_dt=control_dt, terminate_on_violation=False)
    env.reset(seed=0)
    planner = JMPIPlanner(spec, gain=gain)
    planner.reset()
    closest = np.inf
    for _ in range(round(10.0 / control_dt)):
        x_d, xdot_d = env.reference(env.sim_time)
        qdot = planner.plan(env.q, x_d, xdot_d, control_dt).qdot
        closest = min(closest, env.step(np.clip(qdot / spec.limits[2], -1.0, 1.0))[4]["min_distance"])
    env.close()
    return closest


@pytest.mark.parametrize("scenario", ["regulation", "tracking"])
def test_both_paper_scenarios_exercise_the_collision_constraint(scenario):
    """docs/robot-models.md: the geometry makes both scenarios need avoidance. Without it (JMPI's null-space
    gain 0) the key points come closer than D (measured: 0.083 m regulation, 0.108 m tracking); with the
    default gain they keep D."""
    D = get_robot("modular").safety_distance
    assert _closest_approach(scenario, gain=0.0) < D - 0.03
    assert _closest_approach(scenario, gain=5.0) >= D - 1e-3


def test_bad_jmpi_settings_raise():
    with pytest.raises(ValueError, match="influence"):
        JMPIPlanner(get_robot("modular"), influence=0.1)
