"""The contributors of the QP (planners/contributors.py): rows and bounds against finite differences and
eq. (3, 7, 10), the certified pre-screen, the collision gain, the docs' own contributor."""

import numpy as np
import pytest
from qp_cases import DT, reference_state
from states import ROBOT_NAMES, near_contact

from dualarm_env import get_robot
from planners import (
    CollisionLimit,
    EscapeVelocityLimit,
    NearestVelocity,
    ProblemBuilder,
    QPPlanner,
    SecondaryObjective,
    Shield,
    TrackingTask,
    make_planner,
    planner_builder,
)
from planners.contributors import escape_velocity_bounds


@pytest.mark.parametrize("name", ROBOT_NAMES)
@pytest.mark.parametrize("metric", ["distance", "squared"])
def test_collision_rows_match_finite_differences(name, metric):
    """Row (k, l) of J_ob times qdot is minus the rate of change of d_kl (or d_kl^2), eq. (5-7)."""
    robot = get_robot(name)
    rng = np.random.default_rng(0)
    q = rng.uniform(*robot.limits[:2])
    qdot = rng.normal(size=robot.n)
    builder = ProblemBuilder(robot.n, [NearestVelocity(robot.n), CollisionLimit(robot, 200.0, metric, screen=False)])
    problem = builder.build(robot.kinematics.state(q), DT)
    d = robot.kinematics.state(q).pair_distances().ravel()
    assert problem.G.shape[0] == d.size
    np.testing.assert_array_equal(problem.ineq_ids, np.arange(d.size))
    h = 1e-6
    d_plus = robot.kinematics.state(q + h * qdot).pair_distances().ravel()
    d_minus = robot.kinematics.state(q - h * qdot).pair_distances().ravel()
    if metric == "distance":
        rate = (d_plus - d_minus) / (2 * h)
        np.testing.assert_allclose(problem.h * problem.ineq_scale, 200.0 * (d - robot.safety_distance), rtol=1e-12)
    else:
        rate = (d_plus**2 - d_minus**2) / (2 * h)
        np.testing.assert_allclose(problem.h * problem.ineq_scale, 200.0 * (d**2 - robot.safety_distance**2),
                                   rtol=1e-12)
    np.testing.assert_allclose((problem.G @ qdot) * problem.ineq_scale, -rate, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(problem.G, axis=1), 1.0)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_tracking_rows_match_finite_differences(name):
    """A qdot (paper scale) is the end effectors' task-space velocity; b = xdot_d + k |e|^rho sgn(e)."""
    robot = get_robot(name)
    rng = np.random.default_rng(1)
    q, state, x_d, xdot_d = reference_state(robot, rng)
    task = TrackingTask(robot, k=8.0, rho=0.7)
    task.set_target(x_d, xdot_d)
    problem = ProblemBuilder(robot.n, [NearestVelocity(robot.n), task]).build(state, DT)
    axes = list(robot.task_axes)
    qdot, h = rng.normal(size=robot.n), 1e-6
    rate = (robot.kinematics.state(q + h * qdot).ee[:, axes] - robot.kinematics.state(q - h * qdot).ee[:, axes]) / (2 * h)
    np.testing.assert_allclose((problem.A @ qdot) * problem.eq_scale, rate.ravel(), atol=1e-7)
    e = x_d - state.ee[:, axes]
    np.testing.assert_allclose(problem.error, e, atol=1e-15)
    np.testing.assert_allclose(problem.b * problem.eq_scale, (xdot_d + 8.0 * np.abs(e) ** 0.7 * np.sign(e)).ravel(),
                               rtol=1e-12)


def test_escape_velocity_bounds_follow_eq_10():
    robot = get_robot("modular")
    q = np.array([1.95, 0.0, -1.99, 2.1, 0, 0, 0, -2.05])
    lb, ub = escape_velocity_bounds(robot, q, alpha=10.0)
    np.testing.assert_allclose(ub[0], 0.5)  # alpha (q+ - q) = 10 * 0.05
    np.testing.assert_allclose(lb[2], -0.1)
    np.testing.assert_allclose(lb[1], -2.0)  # far from the limit: the velocity limit
    assert ub[3] < 0 and lb[3] <= ub[3]  # beyond the limit: must move back in
    assert lb[7] > 0
    assert np.all(lb <= ub)
    problem = ProblemBuilder(robot.n, [NearestVelocity(robot.n), EscapeVelocityLimit(robot, 10.0)]).build(
        robot.kinematics.state(q), DT)
    np.testing.assert_array_equal(problem.lb, lb)
    np.testing.assert_array_equal(problem.ub, ub)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_objective_terms_match_finite_differences(name):
    """H qdot + c is the gradient of 1/2|qdot - a|^2 - w grad h^T qdot (NearestVelocity + SecondaryObjective)."""
    robot = get_robot(name)
    rng = np.random.default_rng(2)
    a, g, w = rng.normal(size=robot.n), rng.normal(size=robot.n), 0.7
    parts = [NearestVelocity(robot.n, a, weight=2.0), SecondaryObjective(lambda state: g, weight=w)]
    problem = ProblemBuilder(robot.n, parts).build(robot.kinematics.state(np.array(robot.nominal_q)), DT)

    def f(x):
        return np.sum((x - a) ** 2) - w * g @ x  # weight 2: 2/2 |x - a|^2

    x, h = rng.normal(size=robot.n), 1e-6
    grad = np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(robot.n)])
    np.testing.assert_allclose(problem.H * x + problem.c, grad, atol=1e-6)


@pytest.mark.parametrize("name, tight", [("modular", 0.97), ("baxter", 0.5)])
def test_prescreen_bound_is_sound_and_tight(name, tight):
    """The pre-screen's bound is >= the exact reach sum_j |G_ij| vmax_j of every pair (so it drops only
    rows the exact screen drops), and close to it on some pairs: in the plane it is attained (u normal to
    the lever arms), so a bound scaled down by even 3% fails here; in 3-D it comes within a factor 2."""
    robot = get_robot(name)
    rng = np.random.default_rng(4)
    limit = CollisionLimit(robot, 200.0, screen=False)
    builder = ProblemBuilder(robot.n, [NearestVelocity(robot.n), EscapeVelocityLimit(robot, 10.0), limit])
    tightest = 0.0
    for i in range(60):
        q = near_contact(robot, rng, window=0.05, margin=-0.05 if i % 3 == 0 else 0.1)
        state = robot.kinematics.state(q)
        problem = builder.build(state, DT)
        vmax = np.maximum(np.abs(problem.lb), np.abs(problem.ub))
        reach = (np.abs(problem.G) @ vmax) * problem.ineq_scale  # paper scale, every pair
        bound = limit.pair_bounds(state, problem.lb, problem.ub).ravel()
        assert np.all(bound >= reach - 1e-12), f"bound below the exact reach by {np.max(reach - bound):.3g}"
        tightest = max(tightest, np.max(reach / bound))
    assert tightest > tight


@pytest.mark.parametrize("motors", [False, True], ids=["box", "motor-reach"])
@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_screened_rows_are_exactly_the_rows_that_can_bind(name, motors):
    """With both screens the kept rows are those some velocity of the bounds' box violates,
    max_box G_i qdot = sum_j max(G_ij lb_j, G_ij ub_j) > h_i, no more, no fewer; with the motors' one-step
    reach (dynamic mode's box, a narrow one around the last command) far fewer than the symmetric bound
    sum_j |G_ij| max(|lb_j|, |ub_j|) keeps, and the projection is the same with or without them."""
    from planners.contributors import MotorLimit
    from planners.solvers import DaqpSolver

    robot = get_robot(name)
    rng = np.random.default_rng(5)
    kept_any = dropped_any = symmetric = kept = 0
    for _ in range(200):
        q = near_contact(robot, rng, window=0.1)
        state = robot.kinematics.state(q)
        motor = MotorLimit(robot, 20.0)
        if motors:
            motor.set_velocity(rng.uniform(-1, 1, robot.n) * robot.limits[2])
        parts = [NearestVelocity(robot.n), EscapeVelocityLimit(robot, 10.0), motor]
        full = ProblemBuilder(robot.n, [*parts, CollisionLimit(robot, 200.0, screen=False)]).build(state, DT).copy()
        screened = ProblemBuilder(robot.n, [*parts, CollisionLimit(robot, 200.0)]).build(state, DT).copy()
        can_bind = np.flatnonzero(np.maximum(full.G * full.lb, full.G * full.ub).sum(axis=1) > full.h)
        np.testing.assert_array_equal(screened.ineq_ids, can_bind)
        symmetric += int((np.abs(full.G) @ np.maximum(np.abs(full.lb), np.abs(full.ub)) > full.h).sum())
        kept += can_bind.size
        kept_any += can_bind.size > 0
        dropped_any += can_bind.size < full.h.size
        if motors and can_bind.size:
            a = rng.uniform(-1, 1, robot.n) * robot.limits[2]
            solutions = []
            for problem in (full, screened):
                problem.c[:] = -a  # the nearest velocity to a
                solutions.append(DaqpSolver().solve(problem).qdot)
            np.testing.assert_allclose(solutions[0], solutions[1], atol=1e-8)
    assert kept_any and dropped_any
    if motors:
        assert kept < 0.5 * symmetric


def test_prescreen_keeps_a_row_whose_margin_its_bound_barely_covers():
    """A directed case: the pair whose bound is tightest, with K chosen so that the exact screen keeps
    its row by a hair; the pre-screen must keep it too (a pre-screen even 8% too optimistic drops it)."""
    robot = get_robot("modular")
    rng = np.random.default_rng(11)
    limit = CollisionLimit(robot, 200.0, screen=False)
    full = ProblemBuilder(robot.n, [NearestVelocity(robot.n), EscapeVelocityLimit(robot, 10.0), limit])
    best = (0.0, None)
    for _ in range(200):
        q = near_contact(robot, rng, window=0.05)
        state = robot.kinematics.state(q)
        problem = full.build(state, DT)
        reach = (np.abs(problem.G) @ np.maximum(np.abs(problem.lb), np.abs(problem.ub))) * problem.ineq_scale
        bound = limit.pair_bounds(state, problem.lb, problem.ub).ravel()
        margin = state.pair_distances().ravel() - robot.safety_distance
        ratio = np.where(margin > 0, reach / bound, 0.0)
        i = int(np.argmax(ratio))
        if ratio[i] > best[0]:
            best = (ratio[i], (q, i, reach[i], bound[i], margin[i]))
    assert best[0] > 0.95
    q, pair, reach, bound, margin = best[1]
    K = 0.5 * (reach + 0.92 * bound) / margin  # K D_dis between 0.92 x the bound and the exact reach
    screened = ProblemBuilder(robot.n, [NearestVelocity(robot.n), EscapeVelocityLimit(robot, 10.0),
                                        CollisionLimit(robot, K)]).build(robot.kinematics.state(q), 0.5 / K)
    assert pair in screened.ineq_ids


def test_collision_gain_is_capped_at_one_over_dt():
    robot = get_robot("modular")
    limit = CollisionLimit(robot, 200.0)
    assert limit.gain(1e-3) == 200.0 and limit.gain(0.04) == 25.0
    builder = planner_builder(robot)
    q = near_contact(robot, np.random.default_rng(9), window=0.01)
    state = robot.kinematics.state(q)
    d = state.pair_distances().ravel()
    for dt, K in ((1e-3, 200.0), (0.04, 25.0)):
        problem = builder.build(state, dt)
        np.testing.assert_allclose(problem.h * problem.ineq_scale, K * (d[problem.ineq_ids] - robot.safety_distance))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_secondary_objective_moves_the_optimum_along_its_null_space_gradient(name):
    """With tracking binding and no active bound or row: qdot_w - qdot_0 = w N grad h, N = I - A^+ A."""
    robot = get_robot(name)
    rng = np.random.default_rng(8)
    g = rng.normal(size=robot.n)
    secondary = SecondaryObjective(lambda state: g, weight=0.0)
    planner = QPPlanner(robot, "daqp", extra=[secondary])
    q = np.array(robot.nominal_q)
    ee = robot.kinematics.state(q).ee[:, list(robot.task_axes)]
    x_d = ee + 0.005
    base = planner.plan(q, x_d, np.zeros_like(ee), DT)
    A = planner.last_problem.A.copy()
    secondary.weight = 0.05
    moved = planner.plan(q, x_d, np.zeros_like(ee), DT)
    assert planner.last_problem.G.shape[0] == 0 and np.all(np.abs(moved.qdot) < robot.limits[2] - 0.1)
    null = np.eye(robot.n) - np.linalg.pinv(A) @ A
    np.testing.assert_allclose(moved.qdot - base.qdot, 0.05 * null @ g, atol=1e-9)
    assert g @ (moved.qdot - base.qdot) > 0
    np.testing.assert_allclose(A @ (moved.qdot - base.qdot), 0.0, atol=1e-9)  # tracking untouched


def _readme_contributor():
    """docs/planners.md's 'Adding a constraint' example, executed as written."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "planners.md").read_text()
    block = text.split("<!-- readme-example: contributor -->", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    namespace = {}
    exec(block, namespace)  # noqa: S102  (our own docs, to keep their example honest)
    return namespace["HandsAboveTable"]


def test_the_readme_contributor_joins_planner_and_shield():
    """The README's example: its rows match finite differences of the hands' heights, and a planner and
    a shield told to push the hands through the table keep them above it."""
    HandsAboveTable = _readme_contributor()
    robot = get_robot("baxter")
    q = np.array(robot.scenarios["circles"].q0)
    state = robot.kinematics.state(q)
    height = float(state.ee[:, 2].min()) - 0.01
    planner = make_planner("rnn", robot, extra=[HandsAboveTable(height)])
    x_d = state.ee.copy()
    x_d[:, 2] -= 0.3  # both targets 0.3 m down, through the table
    planner.plan(q, x_d, np.zeros_like(x_d), DT)
    problem = planner.last_problem
    rows = problem.ineq_blocks["table"]
    qdot, h = np.random.default_rng(0).normal(size=robot.n), 1e-6
    rate = (robot.kinematics.state(q + h * qdot).ee[:, 2] - robot.kinematics.state(q - h * qdot).ee[:, 2]) / (2 * h)
    np.testing.assert_allclose((problem.G[rows] @ qdot) * problem.ineq_scale[rows], -rate, atol=1e-7)
    q_run, lowest = q.copy(), np.inf
    for _ in range(1500):
        q_run = q_run + DT * planner.plan(q_run, x_d, np.zeros_like(x_d), DT).qdot
        lowest = min(lowest, robot.kinematics.state(q_run).ee[:, 2].min())
    assert lowest >= height - 1e-3
    from planners import Shield

    shield = Shield(robot, "qp", dt=0.002, extra=[HandsAboveTable(height)])
    down = -np.linalg.pinv(np.vstack([np.hstack([state.arms[0].ee_jacobian[2], np.zeros(7)]),
                                      np.hstack([np.zeros(7), state.arms[1].ee_jacobian[2]])])) @ np.ones(2)
    q_run = q.copy()
    for _ in range(500):
        safe, _ = shield.project(q_run, np.clip(down * 5, -2, 2))
        q_run = q_run + 0.002 * safe
        # the row is linear in qdot, the height is not: a step of 2 ms may overshoot by O(dt^2) (~1e-6 m)
        assert robot.kinematics.state(q_run).ee[:, 2].min() >= height - 1e-4


def test_bad_contributor_input_raises():
    robot = get_robot("modular")
    with pytest.raises(ValueError, match="x_d must have shape"):
        TrackingTask(robot, 8.0, 1.0).set_target(np.zeros(3), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="key points"):  # a state of the shield's envelope, the paper's limit
        ProblemBuilder(robot.n, [NearestVelocity(robot.n), CollisionLimit(robot, 200.0)]).build(
            robot.enveloped.kinematics.state(np.array(robot.nominal_q)), DT)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_collision_limit_names_the_clearance_and_the_safety_distance_apart(name):
    """The paper's key points keep D (clearance = D, radii 0); over the enveloped robot each pair keeps
    its two radii plus delta_d = D - 2 r; ``D``, the old name of the clearance, still reads it (warning)."""
    robot = get_robot(name)
    paper, shield = CollisionLimit(robot, 200.0), CollisionLimit(robot.enveloped, 200.0)
    assert paper.clearance == paper.safety_distance == robot.safety_distance
    assert shield.safety_distance == robot.safety_distance
    assert shield.clearance == pytest.approx(robot.safety_distance - 2 * robot.envelope_radius, abs=1e-15)
    state = robot.enveloped.kinematics.state(np.array(robot.nominal_q))
    keep = shield.clearance + shield.rho1[:, None] + shield.rho2[None, :]
    np.testing.assert_allclose(keep, robot.enveloped.pair_safety_distances(), rtol=0, atol=1e-15)
    with pytest.warns(DeprecationWarning, match="clearance"):
        assert shield.D == shield.clearance
    with pytest.warns(DeprecationWarning, match="clearance"):
        shield.D = 0.5
    assert shield.clearance == 0.5
    assert state.pair_distances().shape == keep.shape


@pytest.mark.parametrize("robot_name", ["modular", "baxter"])
def test_the_batched_screen_keeps_the_full_screens_candidates(robot_name):
    """``_screen_by_reach`` (the batched shield's) against ``_collision_candidates`` on 2,000 random states
    around the nominal pose, many near contact, at full and at reduced velocity bounds; and the chain
    lengths it rests on bound every joint-to-point distance."""
    from planners.contributors import (
        _collision_candidates,
        _escape_bounds,
        _screen_by_reach,
        joint_point_lengths,
    )

    robot = get_robot(robot_name)
    shield = Shield(robot, dt=0.002)
    shield.set_mode("kinematic")
    collision, limit = shield.collision, shield.limit
    kinematics = robot.enveloped.kinematics
    lengths = [joint_point_lengths(arm) for arm in kinematics.arms]
    rng = np.random.default_rng(0)
    lower, upper, _ = robot.limits
    nominal = np.array(robot.nominal_q)
    a, b = collision.a, collision.b
    dist, vmax, s1, s2 = np.zeros((a, b)), np.zeros(robot.n), np.zeros(a), np.zeros(b)
    full, quick = np.zeros(a * b, dtype=np.int64), np.zeros(a * b, dtype=np.int64)
    with_candidates = 0
    for trial in range(2000):
        q = rng.uniform(np.maximum(lower, nominal - 0.9), np.minimum(upper, nominal + 0.9))
        state = kinematics.state(q)
        arm1, arm2 = state.arms
        for arm, bound in zip(state.arms, lengths):
            gaps = np.linalg.norm(arm.key_points[:, None, :] - arm.joint_origins[None, :, :], axis=-1)
            moved = np.arange(arm.joint_origins.shape[0])[None, :] < arm.key_joint_counts[:, None]
            assert np.all(gaps[moved] <= bound[moved] + 1e-12)
        lb, ub = np.full(robot.n, -np.inf), np.full(robot.n, np.inf)
        _escape_bounds(q, limit.q_lower, limit.q_upper, limit.qdot_max, limit.alpha, lb, ub)
        if trial % 2:  # a narrower box (as near a limit, or the motors' reach)
            lb, ub = lb * 0.3, ub * 0.3
        args = (arm1.key_points, arm1.joint_origins, arm1.key_joint_counts, arm2.key_points, arm2.joint_origins,
                arm2.key_joint_counts, lb, ub, collision.clearance, collision.rho1, collision.rho2, collision.gain(0.002))
        n_full = _collision_candidates(*args, False, True, dist, vmax, s1, s2, full)
        n_quick = _screen_by_reach(*args, vmax, s1, s2, quick, *lengths)
        assert n_quick == n_full and np.array_equal(quick[:n_quick], full[:n_full]), trial
        with_candidates += n_full > 0
    assert with_candidates > 100  # the states do reach the boundary the screen decides
