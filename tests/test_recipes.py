"""The recipes (planners/recipes.py): the composed planner QP is eq. (11) as written out by hand."""

import numpy as np
import pytest
from qp_cases import DT, reference_state
from qpsolvers import Problem, solve_problem
from states import ROBOT_NAMES

from dualarm_env import get_robot
from planners import (
    CollisionLimit,
    NearestVelocity,
    ProblemSettings,
    build_problem,
    make_solver,
)
from planners.contributors import escape_velocity_bounds


def _eq11_by_hand(robot, state, x_d, xdot_d, K=200.0, k=8.0, alpha=10.0):
    """Eq. (11) written directly in numpy (paper scale), independent of the contributors."""
    axes = list(robot.task_axes)
    n1 = robot.kinematics.dofs[0]
    J = np.zeros((2 * robot.m, robot.n))
    J[: robot.m, :n1] = state.arms[0].ee_jacobian[axes]
    J[robot.m:, n1:] = state.arms[1].ee_jacobian[axes]
    b = (xdot_d + k * (x_d - state.ee[:, axes])).ravel()
    ql, qu, vm = robot.limits
    lb, ub = np.clip(alpha * (ql - state.q), -vm, vm), np.clip(alpha * (qu - state.q), -vm, vm)
    diff = state.pair_vectors()
    d = np.linalg.norm(diff, axis=-1)
    u = diff / d[..., None]
    left = -np.einsum("abi,aij->abj", u, state.arms[0].key_jacobians)
    right = np.einsum("abi,bij->abj", u, state.arms[1].key_jacobians)
    G = np.concatenate([left, right], -1).reshape(d.size, -1)
    h = K * (d.ravel() - robot.safety_distance)
    return J, b, lb, ub, G, h


def _solve_by_hand(J, b, lb, ub, G, h, L=10.0):
    """min 1/2|qdot|^2 + L |s|_1 s.t. J qdot + s = b, bounds, G qdot <= h (rows unscaled), via qpsolvers."""
    n, me = J.shape[1], J.shape[0]
    scale = np.linalg.norm(J, axis=1)  # the L1 penalty is per unit row
    P = np.diag(np.concatenate([np.ones(n), np.full(2 * me, 1e-6)]))
    c = np.concatenate([np.zeros(n), np.full(2 * me, L)])
    A = np.hstack([J / scale[:, None], np.eye(me), -np.eye(me)])
    Gs = np.hstack([G, np.zeros((G.shape[0], 2 * me))])
    sol = solve_problem(Problem(P, c, Gs, h, A, b / scale, np.concatenate([lb, np.zeros(2 * me)]),
                                np.concatenate([ub, np.full(2 * me, np.inf)])), solver="quadprog")
    assert sol.found
    return sol.x[:n]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_composed_planner_qp_has_the_optimum_of_eq_11(name):
    robot = get_robot(name)
    rng = np.random.default_rng(3)
    binding = 0
    for _ in range(12):
        _, state, x_d, xdot_d = reference_state(robot, rng, window=0.01)
        toward = x_d[1] - x_d[0]
        xdot_d = np.stack([toward, -toward]) / np.linalg.norm(toward)  # the hands head for each other at 1 m/s
        problem = build_problem(robot, state, x_d, xdot_d, ProblemSettings.of(robot), DT)
        J, b, lb, ub, G, h = _eq11_by_hand(robot, state, x_d, xdot_d)
        np.testing.assert_allclose(problem.A * problem.eq_scale[:, None], J, atol=1e-14)
        np.testing.assert_allclose(problem.b * problem.eq_scale, b, rtol=1e-13, atol=1e-14)
        np.testing.assert_array_equal(problem.lb, lb)
        np.testing.assert_allclose(problem.G * problem.ineq_scale[:, None], G[problem.ineq_ids], atol=1e-13)
        np.testing.assert_allclose(problem.h * problem.ineq_scale, h[problem.ineq_ids], rtol=1e-13)
        expected = _solve_by_hand(J, b, lb, ub, G, h)  # every row, unscreened
        solution = make_solver("daqp").solve(problem)
        np.testing.assert_allclose(solution.qdot, expected, atol=1e-9)
        binding += int(np.any(G @ expected >= h - 1e-7))
    assert binding >= 2, "some of the states should have a binding collision row"


def test_the_shield_recipe_is_the_projection_qp():
    """shield_builder: the nearest velocity to a within eq. (10)'s bounds and eq. (7)'s rows over the
    enveloped robot (every pair unscreened); the motors' reach engaged only in dynamic mode."""
    from planners import MotorLimit, shield_builder

    robot = get_robot("baxter")
    settings = ProblemSettings.of(robot, screen=False)
    builder = shield_builder(robot, settings, np.full(robot.n, 20.0))
    a = np.random.default_rng(13).uniform(-1, 1, robot.n)
    builder.get(NearestVelocity).set_target(a)
    q = np.array(robot.nominal_q)
    problem = builder.build(robot.enveloped.kinematics.state(q), DT)
    np.testing.assert_array_equal(problem.H, 1.0)
    np.testing.assert_array_equal(problem.c, -a)
    lb, ub = escape_velocity_bounds(robot, q, settings.params.alpha)
    np.testing.assert_array_equal(problem.lb, lb)
    np.testing.assert_array_equal(problem.ub, ub)
    assert problem.A.shape[0] == 0
    a_cov, b_cov = (len(points) for points in robot.enveloped.key_points)
    assert problem.G.shape[0] == a_cov * b_cov > len(robot.key_points[0]) * len(robot.key_points[1])
    assert not builder.get(MotorLimit).engaged and builder.get(CollisionLimit).K == settings.params.K
