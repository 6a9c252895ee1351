"""The QP (eq. 11), the RNN (eq. 14), the exact reference, JMPI, and the paper's scenarios."""

import numpy as np
import pytest

from dualarm_env import get_robot
from evaluate.scenarios import run_scenario
from planners import JMPIPlanner, ProblemSettings, QPPlanner, RNNPlanner, build_problem, make_planner
from planners.problem import collision_rows, escape_velocity_bounds

ROBOTS = ("modular", "baxter")


def _near_contact_configuration(robot, rng, window=0.03):
    """A configuration whose closest key points are between D and D + window apart."""
    lo, hi, _ = robot.limits
    while True:
        q = rng.uniform(lo + 0.2, hi - 0.2)
        if 0 < robot.kinematics.state(q).pair_distances().min() - robot.safety_distance < window:
            return q


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("metric", ["distance", "squared"])
def test_collision_rows_match_finite_differences(name, metric):
    """Row (k, l) of J_ob times qdot is minus the rate of change of d_kl (or d_kl^2), eq. (5-7)."""
    robot = get_robot(name)
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.limits[:2])
    qdot = rng.normal(size=robot.n)
    G, rhs, dist = collision_rows(robot, robot.kinematics.state(q), K=200.0, metric=metric)
    h = 1e-6
    d_plus = robot.kinematics.state(q + h * qdot).pair_distances().ravel()
    d_minus = robot.kinematics.state(q - h * qdot).pair_distances().ravel()
    if metric == "distance":
        rate = (d_plus - d_minus) / (2 * h)
        np.testing.assert_allclose(rhs, 200.0 * (dist.ravel() - robot.safety_distance))
    else:
        rate = (d_plus**2 - d_minus**2) / (2 * h)
    np.testing.assert_allclose(G @ qdot, -rate, atol=1e-6)


def test_escape_velocity_bounds_follow_eq_10():
    robot = get_robot("modular")
    q = np.array([1.95, 0.0, -1.99, 2.1, 0, 0, 0, -2.05])
    lb, ub = escape_velocity_bounds(robot, q, alpha=10.0)
    np.testing.assert_allclose(ub[0], 0.5)  # alpha (q+ - q) = 10 * 0.05
    np.testing.assert_allclose(lb[2], -0.1)
    assert ub[3] < 0 and lb[3] <= ub[3]  # beyond the limit: must move back in
    assert lb[7] > 0
    assert np.all(lb <= ub)


@pytest.mark.parametrize("planner", ["rnn", "qp", "jmpi"])
def test_met_task_gives_zero_velocity(planner):
    robot = get_robot("modular")
    q = np.array(robot.scenarios["tracking"].q0)
    ee = robot.kinematics.state(q).ee[:, list(robot.task_axes)]
    solver = make_planner(planner, robot)
    if planner == "rnn":
        solver = RNNPlanner(robot, mode="converged", tol=1e-10, max_steps=100000)
    result = solver.plan(q, ee, np.zeros_like(ee), 1e-3)
    np.testing.assert_allclose(result.qdot, 0.0, atol=1e-8)


def _random_feasible_problem(robot, rng):
    """A random state close to contact and a random reference, kept if the exact QP needs no slack."""
    settings = ProblemSettings(robot.planner)
    while True:
        q = _near_contact_configuration(robot, rng)
        state = robot.kinematics.state(q)
        ee = state.ee[:, list(robot.task_axes)]
        x_d = ee + rng.normal(scale=0.02, size=ee.shape)
        xdot_d = rng.normal(scale=0.1, size=ee.shape)
        problem = build_problem(robot, state, x_d, xdot_d, settings)
        exact = QPPlanner(robot, settings).solve(problem, 1e-3)
        if exact.feasible and np.abs(exact.slack).max() < 1e-9:
            return problem, exact


@pytest.mark.parametrize("name", ROBOTS)
def test_rnn_converges_to_the_daqp_solution(name):
    robot = get_robot(name)
    rng = np.random.default_rng(4)
    rows_seen = 0
    for _ in range(4):
        problem, exact = _random_feasible_problem(robot, rng)
        rows_seen += problem.G.shape[0]
        rnn = RNNPlanner(robot, mode="converged", tol=1e-10, max_steps=400000)
        result = rnn.solve(problem, 1e-3)
        assert np.abs(result.qdot - exact.qdot).max() <= 1e-6
        assert result.residual <= 1e-9
    assert rows_seen > 0, "the random problems should include collision rows"


def test_quadprog_and_daqp_agree():
    robot = get_robot("baxter")
    problem, exact = _random_feasible_problem(robot, np.random.default_rng(5))
    other = QPPlanner(robot, solver="quadprog").solve(problem, 1e-3)
    np.testing.assert_allclose(other.qdot, exact.qdot, atol=1e-6)


def test_infeasible_targets_keep_the_distance_and_report_the_slack():
    """Both end effectors told to meet in the middle: safety wins, tracking gives way, no exception."""
    robot = get_robot("modular")
    q = np.array(robot.scenarios["tracking"].q0)
    middle = np.array([[0.0, 0.95], [0.0, 0.95]])
    for name in ("rnn", "qp"):
        planner = make_planner(name, robot)
        q_run, min_d, slack = q.copy(), np.inf, 0.0
        for _ in range(3000):
            result = planner.plan(q_run, middle, np.zeros((2, 2)), 1e-3)
            assert np.all(np.isfinite(result.qdot))
            q_run = q_run + 1e-3 * result.qdot
            min_d = min(min_d, robot.kinematics.state(q_run).pair_distances().min())
            slack = max(slack, np.abs(result.slack).max())
        assert min_d >= robot.safety_distance - 1e-3, name
        assert slack > 0.01, f"{name} should report the tracking slack it needed"


def test_bad_settings_raise():
    robot = get_robot("modular")
    with pytest.raises(ValueError, match="collision_metric"):
        ProblemSettings(robot.planner, collision_metric="manhattan")
    with pytest.raises(ValueError, match="rho"):
        ProblemSettings(type(robot.planner)(rho=1.5))
    with pytest.raises(ValueError, match="planner must be one of"):
        make_planner("rrt", robot)
    with pytest.raises(ValueError, match="mode must be one of"):
        RNNPlanner(robot, mode="fast")
    with pytest.raises(ValueError, match="solver must be one of"):
        QPPlanner(robot, solver="osqp")
    with pytest.raises(ValueError, match="influence"):
        JMPIPlanner(robot, influence=0.1)


# The paper's scenarios. Baxter runs 7.5 s: after ~7.5 s its circles make the arms cross, where every
# planner that keeps D and the joint limits stalls (see README); that part is reported, not tested.
SCENARIOS = [("modular", "regulation", 10.0), ("modular", "tracking", 10.0), ("baxter", "circles", 7.5)]


@pytest.mark.parametrize("robot, scenario, duration", SCENARIOS)
@pytest.mark.parametrize("planner", ["rnn", "qp"])
def test_paper_scenarios_are_safe_and_tracked(robot, scenario, duration, planner):
    m = run_scenario(robot, scenario, planner, duration, solution_error=False).metrics
    assert m["min_distance_m"] >= m["safety_distance_m"] - 1e-3
    assert m["joint_limit_violation_rad"] == 0.0
    assert m["velocity_limit_violation_rad_s"] <= 1e-9
    assert max(m["steady_state_error_m"]) < 1e-3


def test_jmpi_violates_a_limit_in_the_comparison_scenario():
    """In the regulation scenario JMPI keeps D but drives a joint past its limit (the RNN does not)."""
    m = run_scenario("modular", "regulation", "jmpi", 10.0, solution_error=False).metrics
    assert m["min_distance_m"] >= m["safety_distance_m"]
    assert m["joint_limit_violation_rad"] > 0.01 or m["velocity_limit_violation_rad_s"] > 0.01
