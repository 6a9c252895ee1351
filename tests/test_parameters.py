"""The planners' and the shield's parameters per robot (planners/parameters.py): the built-in robots'
values, a user robot's own, the checks, and what the Shield takes from them."""

from dataclasses import replace

import numpy as np
import pytest

from dualarm_env import get_robot
from planners import (
    DynamicSettings,
    PlannerParameters,
    RobotParameters,
    Shield,
    parameters_of,
    register_robot_parameters,
)
from planners.parameters import ROBOT_PARAMETERS


@pytest.fixture
def user_robot():
    robot = replace(get_robot("modular"), name="test_param_robot")
    yield robot
    ROBOT_PARAMETERS.pop(robot.name, None)


def test_the_built_in_robots_values():
    """Baxter's shoulder joints (s0, s1) get half the others' motor rate; the modular robot the defaults."""
    baxter, modular = parameters_of(get_robot("baxter")), parameters_of(get_robot("modular"))
    assert baxter.planner == modular.planner == PlannerParameters(k=8.0, rho=1.0, K=200.0, alpha=10.0, epsilon=1e-3)
    np.testing.assert_array_equal(baxter.dynamic.accelerations(14), [10, 10, 20, 20, 20, 20, 20] * 2)
    np.testing.assert_array_equal(modular.dynamic.accelerations(8), np.full(8, 20.0))
    assert modular.dynamic == DynamicSettings(20.0, joint_margin=1e-3, clearance_margin=2e-3, safe_within=1e-4)


def test_a_user_robot_gives_its_own(user_robot):
    assert parameters_of(user_robot) == RobotParameters()  # no entry: the defaults
    register_robot_parameters(user_robot.name, PlannerParameters(K=50.0), motor_acceleration=5.0)
    assert parameters_of(user_robot).planner.K == 50.0
    shield = Shield(user_robot, "qp", dt=2e-3, mode="dynamic")
    np.testing.assert_array_equal(shield.motor.acceleration, np.full(8, 5.0))
    assert shield.collision.K == 50.0 and shield.collision.max_gain == pytest.approx(5.0 / 2.0)
    with pytest.raises(ValueError, match="has parameters already"):
        register_robot_parameters(user_robot.name)
    register_robot_parameters(user_robot.name, dynamic=DynamicSettings(joint_margin=0.01), overwrite=True)
    assert parameters_of(user_robot).planner == PlannerParameters()


def test_the_shield_takes_its_dynamic_settings(user_robot):
    """``Shield(dynamic=)`` (default: the robot's) sets the dynamic mode's margins, gains and motor limits."""
    lower, upper, _ = user_robot.limits
    settings = DynamicSettings(motor_acceleration=8.0, joint_margin=0.01, clearance_margin=0.005, safe_within=1e-3)
    shield = Shield(user_robot, "qp", dt=2e-3, mode="dynamic", dynamic=settings)
    np.testing.assert_array_equal(shield.limit.q_lower, lower + 0.01)
    np.testing.assert_array_equal(shield.limit.q_upper, upper - 0.01)
    default = Shield(user_robot, "qp", dt=2e-3, mode="dynamic")
    assert shield.collision.clearance == pytest.approx(default.collision.clearance + 0.005 - 0.002, abs=1e-15)
    np.testing.assert_array_equal(shield.limit.alpha, np.minimum(10.0, 8.0 / user_robot.limits[2]))
    shield.set_mode("kinematic")  # back to the paper's bounds and gains
    np.testing.assert_array_equal(shield.limit.q_lower, lower)
    assert shield.collision.max_gain == np.inf and shield.collision.clearance == default.collision.clearance - 0.002
    with pytest.raises(TypeError, match="dynamic must be None or a DynamicSettings"):
        Shield(user_robot, "qp", dynamic={"motor_acceleration": 8.0})


def test_a_mode_is_a_value_its_contributors_made_once_and_never_changed(user_robot):
    """Switching modes selects the mode's projection QP, made with its values once: neither mode's
    contributors change when the other is in use."""
    lower = user_robot.limits[0]
    shield = Shield(user_robot, "qp", dt=2e-3, mode="dynamic")
    dynamic = shield.builder
    limit, collision = shield.limit, shield.collision
    q_lower, clearance, gain = limit.q_lower.copy(), collision.clearance, collision.max_gain
    shield.set_mode("kinematic")
    kinematic = shield.builder
    assert kinematic is not dynamic and shield.limit is not limit
    np.testing.assert_array_equal(limit.q_lower, q_lower)  # the dynamic mode's, untouched
    assert collision.clearance == clearance and collision.max_gain == gain < np.inf
    np.testing.assert_array_equal(shield.limit.q_lower, lower)
    shield.set_mode("dynamic")
    assert shield.builder is dynamic and shield.limit is limit and shield.mode_values.name == "dynamic"


@pytest.mark.parametrize("kwargs, error, match", [
    ({"motor_acceleration": 0.0}, ValueError, r"^motor_acceleration must be > 0"),
    ({"motor_acceleration": (20.0, -1.0)}, ValueError, r"^motor_acceleration\[1\] must be > 0"),
    ({"motor_acceleration": "fast"}, TypeError, r"^motor_acceleration must be a sequence"),
    ({"joint_margin": -1e-3}, ValueError, r"^joint_margin must be >= 0"),
    ({"clearance_margin": float("nan")}, ValueError, r"^clearance_margin must be >= 0"),
    ({"safe_within": 0.0}, ValueError, r"^safe_within must be > 0"),
])
def test_bad_dynamic_settings_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        DynamicSettings(**kwargs)


def test_bad_entries_raise(user_robot):
    with pytest.raises(ValueError, match="motor_acceleration must have length 8"):
        DynamicSettings((20.0,) * 7).accelerations(8)
    with pytest.raises(TypeError, match="planner must be a PlannerParameters"):
        register_robot_parameters(user_robot.name, {"k": 8.0})
    with pytest.raises(ValueError, match="not both"):
        register_robot_parameters(user_robot.name, motor_acceleration=5.0, dynamic=DynamicSettings())
    with pytest.raises(ValueError, match="name must be a robot's name"):
        register_robot_parameters("")


def test_the_idioms_of_the_deprecated_fields_still_give_the_robots_values():
    """Code written when RobotSpec carried the planner's parameters: ProblemSettings(robot.planner) and
    MotorLimit(robot, robot.motor_acceleration), the fields now None, give the robot's values."""
    from planners import MotorLimit, ProblemSettings, parameters_of

    baxter = get_robot("baxter")
    assert baxter.planner is None and baxter.motor_acceleration is None
    assert ProblemSettings(baxter.planner).params == parameters_of(baxter).planner
    np.testing.assert_array_equal(MotorLimit(baxter, baxter.motor_acceleration).acceleration,
                                  parameters_of(baxter).dynamic.accelerations(baxter.n))
    assert MotorLimit(baxter, None).acceleration[0] == 10.0  # Baxter's s0, not the default 20
