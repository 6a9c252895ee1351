"""The QP as data (planners/problem.py): settings, the builder's checks, and its fast path
``box_if_free`` (the shield's common case), which must be the full projection wherever it answers."""

import numpy as np
import pytest
from states import ROBOT_NAMES, near_contact

from dualarm_env import get_robot
from planners import (
    DaqpSolver,
    EscapeVelocityLimit,
    PlannerParameters,
    ProblemBuilder,
    ProblemSettings,
    Shield,
)


def test_bad_settings_raise():
    robot = get_robot("modular")
    with pytest.raises(ValueError, match="collision_metric must be one of"):
        ProblemSettings.of(robot, collision_metric="manhattan")
    with pytest.raises(ValueError, match="rho must be in"):
        ProblemSettings(PlannerParameters(rho=1.5))
    with pytest.raises(ValueError, match="tracking_penalty must be positive"):
        ProblemSettings.of(robot, tracking_penalty=0.0)
    with pytest.raises(ValueError, match="objective"):
        ProblemBuilder(robot.n, [EscapeVelocityLimit(robot, 10.0)])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "contributors"])
@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_fast_path_is_the_full_projection(name, mode, compiled):
    """``box_if_free`` answers exactly where the screened problem has no row, and its answer is that
    problem's clip bit for bit, which the exact projection with every row kept (unscreened) matches to
    1e-12; it answers on most states and declines near contact (random states, actions and, in dynamic
    mode, last commands). Both the shield's compiled fast path and the contributors' generic one."""
    robot = get_robot(name)
    rng = np.random.default_rng(14)
    shield = Shield(robot, "qp", dt=2e-3, mode=mode)
    assert shield._lengths is not None  # the built-in recipe: compiled whole
    if not compiled:
        shield._lengths = None  # ProblemBuilder.box_if_free: each contributor's narrow_box
    vmax = robot.limits[2]
    answered = declined = 0
    for i in range(120):
        q = near_contact(robot, rng, window=0.02 if i % 2 else 0.4, margin=-0.05 if i % 4 == 0 else 0.05, shield=True)
        a = rng.uniform(-1.2, 1.2, robot.n) * vmax
        if mode == "dynamic":  # the last command, which the motors' reach is centred on
            shield._last_command = None
            shield._set_velocity(rng.uniform(-1, 1, robot.n) * vmax * (0.2 if i % 3 else 1.0))
        out = np.full(robot.n, np.nan)
        free = shield._box_if_free(q, a, out)
        problem = _with_motor(shield, q, a)
        assert free == (problem.G.shape[0] == 0)
        if not free:
            declined += 1
            continue
        answered += 1
        np.testing.assert_array_equal(out, np.clip(a, problem.lb, problem.ub))
        shield.collision.screen = False
        try:
            every_row = _with_motor(shield, q, a)
        finally:
            shield.collision.screen = True
        assert every_row.G.shape[0] > 0
        np.testing.assert_allclose(DaqpSolver().solve(every_row).qdot, out, rtol=0, atol=1e-12)
    assert answered > 10 and declined > 5


def _with_motor(shield, q, a):
    """The projection QP with the shield's current motor state (``problem`` would reset it)."""
    shield.objective.target[:] = a
    return shield.builder.build(shield.kinematics.state(q), shield.dt).copy()
