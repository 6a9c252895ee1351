"""The safety shield (planners/shield.py)."""

import gymnasium as gym
import numpy as np
import pytest
from states import near_contact

import dualarm_env
from dualarm_env import ENV_IDS, get_robot
from dualarm_env import ENV_ROBOTS as ROBOT_OF
from planners import make_solver, solver_names
from planners.shield import Shield

# one id per robot: a -v1 id differs from its -v0 in the random task's draw and in the whole body's rows, which
# tests/test_registration.py, test_whole_body.py and test_shield_attack.py test (running these twice would
# add ~2 min)
V0_IDS = tuple(env_id for env_id in ENV_IDS if env_id.endswith("-v0"))


def _random_state(robot, rng):
    """A configuration near contact of the shield's envelope (the paper's key points plus the coverage
    points) within 6 mm outside to 4 mm inside D, joints up to 0.02 rad beyond their limits."""
    return near_contact(robot, rng, window=0.006, below=0.004, margin=-0.02, shield=True)


@pytest.mark.parametrize("name", ["modular", "baxter"])
@pytest.mark.parametrize("backend", solver_names())
def test_every_backend_as_shield_meets_every_row(name, backend):
    """Whatever the backend, the output meets every bound and row to 1e-9, or is flagged infeasible
    (and then the exact solver confirms that no velocity meets them)."""
    robot = get_robot(name)
    rng = np.random.default_rng(0)
    shield = Shield(robot, backend=backend, dt=0.002)
    exact = make_solver("daqp")
    _, _, qdot_max = robot.limits
    feasible = rows_seen = 0
    for _ in range(40):
        q = _random_state(robot, rng)
        a = rng.uniform(-qdot_max, qdot_max)
        qdot, info = shield.project(q, a)
        problem = shield.problem(q, a)
        rows_seen += problem.G.shape[0] > 0
        if info["feasible"]:
            feasible += 1
            assert np.all(qdot >= problem.lb - 1e-9) and np.all(qdot <= problem.ub + 1e-9)
            assert np.all(problem.G @ qdot <= problem.h + 1e-9)
        else:
            assert not exact.solve(problem).feasible
        assert np.isclose(info["correction"], np.linalg.norm(qdot - a))
    assert feasible >= 25 and rows_seen >= 20


@pytest.mark.parametrize("name", ["modular", "baxter"])
def test_converged_rnn_shield_equals_the_exact_projection(name):
    robot = get_robot(name)
    rng = np.random.default_rng(1)
    rnn = Shield(robot, backend="rnn", dt=0.002, tol=1e-10, max_steps=200000)
    assert rnn.solver.mode == "converged" and rnn.solver.safety_priority == 1.0  # the registry's shield defaults
    exact = Shield(robot, backend="qp", dt=0.002)
    _, _, qdot_max = robot.limits
    compared = 0
    for _ in range(10):
        q = _random_state(robot, rng)
        a = rng.uniform(-qdot_max, qdot_max)
        rnn.reset()
        q_rnn, info = rnn.project(q, a)
        q_qp, exact_info = exact.project(q, a)
        if exact_info["feasible"]:
            assert not info["fallback"], "a converged RNN meets the constraints by itself"
            np.testing.assert_allclose(q_rnn, q_qp, atol=1e-6)
            compared += 1
    assert compared >= 3


def _random_rollout(env_id, steps, shield, seed=0):
    env = gym.make(env_id, shield=shield)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    collisions = limits = 0
    min_distance = np.inf
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        collisions += info["cost_collision"]
        limits += info["cost_joint_limit"]
        min_distance = min(min_distance, info["min_distance"])
        if terminated or truncated:
            env.reset()
    env.close()
    return collisions, limits, min_distance


@pytest.mark.parametrize("env_id", V0_IDS)
def test_shield_prevents_every_collision_of_random_actions(env_id):
    D = get_robot(ROBOT_OF[env_id]).safety_distance
    collisions, limits, _ = _random_rollout(env_id, 3000, shield=None)
    assert collisions > 0 and limits > 0, "unshielded random actions should collide and break limits"
    collisions, limits, min_distance = _random_rollout(env_id, 10_000, shield="rnn")
    assert collisions == 0 and limits == 0
    assert min_distance >= D - 1e-3


@pytest.mark.parametrize("env_id", V0_IDS)
def test_exact_shield_backend_and_wrapper(env_id):
    env = dualarm_env.SafetyShield(gym.make(env_id), backend="qp")
    env.reset(seed=3)
    env.action_space.seed(3)
    D = get_robot(ROBOT_OF[env_id]).safety_distance
    for _ in range(1000):
        action = env.action_space.sample()
        _, _, terminated, truncated, info = env.step(action)
        assert not terminated
        assert info["min_distance"] >= D - 1e-3
        np.testing.assert_array_equal(info["action_nominal"], action)
        assert info["action_safe"].shape == action.shape
        assert info["shield_correction"] >= 0 and isinstance(info["shield_active"], bool)
        if truncated:
            env.reset()
    env.close()


def test_wrapper_refuses_double_shield_and_bad_backend():
    env = gym.make("dualarm/Modular-v0", shield="rnn")
    with pytest.raises(ValueError, match="already has a shield"):
        dualarm_env.SafetyShield(env)
    with pytest.raises(ValueError, match="shield must be None, one of"):
        dualarm_env.SafetyShield(gym.make("dualarm/Modular-v0"), backend="cbf")


def test_unknown_shield_backend_names_the_choices():
    with pytest.raises(ValueError, match="shield must be None, one of"):
        gym.make("dualarm/Modular-v0", shield="cbf")
    with pytest.raises(ValueError, match="dt must be"):
        Shield(get_robot("modular"), dt=-1.0)
    with pytest.raises(ValueError, match="dt is unknown"):
        Shield(get_robot("modular")).project(np.zeros(8), np.zeros(8))


class _Row:
    """One inequality row e_0^T qdot <= h over the joint box [-1, 1] (a test contributor)."""

    phase, eq_capacity, ineq_capacity = 1, 0, 1

    def __init__(self, h):
        self.h = h

    def apply(self, builder, state, dt):
        G, h, scale, ids = builder.ineq_space(1)
        G[0] = 0.0
        G[0, 0], h[0], scale[0], ids[0] = 1.0, self.h, 1.0, 0
        builder.commit_ineq("row", 1, 1)


@pytest.mark.parametrize("name", solver_names())
@pytest.mark.parametrize("excess, feasible", [(5e-7, True), (1e-3, False), (0.0, True)])
def test_feasibility_is_honest(name, excess, feasible):
    """A row that no velocity in the box meets by ``excess``: up to SAFE_WITHIN it counts as met (the
    least-violating velocity is returned), beyond it the result says infeasible."""
    from planners import NearestVelocity, ProblemBuilder
    from planners.shield import SAFE_WITHIN

    robot = get_robot("modular")
    lo = np.full(robot.n, -1.0)

    class Box:
        phase, eq_capacity, ineq_capacity = 0, 0, 0

        def apply(self, builder, state, dt):
            builder.lb[:], builder.ub[:] = lo, -lo

    problem = ProblemBuilder(robot.n, [NearestVelocity(robot.n), Box(), _Row(-1.0 - excess)]).build(
        robot.kinematics.state(np.array(robot.nominal_q)), 0.002)
    solution = make_solver(name, role="shield").solve(problem)
    exact = make_solver("daqp").solve(problem)
    assert exact.feasible == feasible
    assert excess <= SAFE_WITHIN or problem.violation(exact.qdot) == pytest.approx(excess, rel=1e-3)
    if solution.feasible and excess <= SAFE_WITHIN:
        assert problem.violation(solution.qdot) <= SAFE_WITHIN


class Recorded:
    """A shield's decisions, one per call (a filter without a compiled batch: called in Python)."""

    def __init__(self, shield):
        self.shield, self.decisions = shield, []

    def reset(self, state):
        self.shield.reset(state)

    def filter(self, state, qdot):
        out = self.shield.filter(state, qdot)
        self.decisions.append(out[1])
        return out


def _attacked(shield, steps=120, seed=44009):
    """Baxter (dynamic mode) under the attacks that make the RNN work hardest, alternating every 7 steps;
    the shield's decisions per call, and how many steps violated anything."""
    from planners.attacks import ATTACKS

    env = gym.make("dualarm/Baxter-v0", shield=shield, mode="dynamic", terminate_on_violation=False)
    u = env.unwrapped
    u.shield = recorder = Recorded(shield)  # asked in Python at each substep, its decisions kept
    env.reset(seed=seed)
    decisions = recorder.decisions
    violations = 0
    for k in range(steps):
        _, _, _, _, info = env.step(ATTACKS["toward_other_arm" if (k // 7) % 2 == 0 else "away_from_middle"](env))
        violations += info["cost"] > 0
    env.close()
    return decisions, violations


def test_the_rnn_shield_runs_a_bounded_number_of_iterations():
    """At most the shield's RNN budget per call (``max_steps``), the exact projection taking over when it
    does not converge within it; no deadline: no call is a deadline fallback."""
    shield = Shield(get_robot("baxter"), backend="rnn")
    decisions, violations = _attacked(shield)
    iterations = [d["iterations"] for d in decisions]
    assert shield.solver.max_steps == 400 and max(iterations) <= 400
    assert any(d["fallback"] for d in decisions) and not any(d["deadline_fallback"] for d in decisions)
    assert violations == 0


def test_a_deadline_too_short_for_the_rnn_gives_every_binding_call_to_the_exact_projection():
    shield = Shield(get_robot("baxter"), backend="rnn", deadline=1e-9)
    decisions, violations = _attacked(shield)
    with_rows = [d for d in decisions if d["rows"] > 0]
    assert len(with_rows) > 50
    assert all(d["fallback"] and d["deadline_fallback"] and d["iterations"] == 0 for d in with_rows)
    assert shield.deadline_fallbacks == len(with_rows) == shield.fallbacks
    assert violations == 0 and all(d["feasible"] for d in decisions)


def test_a_deadline_the_rnn_meets_changes_nothing():
    """With an ample deadline the decisions are those of the shield without one."""
    robot = get_robot("baxter")
    plain, _ = _attacked(Shield(robot, backend="rnn"), steps=40)
    ample, _ = _attacked(Shield(robot, backend="rnn", deadline=10.0), steps=40)
    assert [d["iterations"] for d in plain] == [d["iterations"] for d in ample]
    np.testing.assert_allclose([d["qdot_safe"] for d in plain], [d["qdot_safe"] for d in ample], atol=1e-12)


@pytest.mark.parametrize("deadline", [0, -1e-3, float("nan"), float("inf"), True, "1ms"])
def test_a_bad_deadline_is_refused(deadline):
    with pytest.raises(ValueError, match="deadline must be None or a positive number of seconds"):
        Shield(get_robot("modular"), backend="rnn", deadline=deadline)


def test_the_warm_up_leaves_no_trace():
    """reset(env) runs every path once (so first calls are not slow) and leaves counters and state as new."""
    env = gym.make("dualarm/Baxter-v0", shield="rnn", mode="dynamic")
    env.reset(seed=0)
    shield = env.unwrapped.shield
    assert shield._warmed and shield.calls == shield.fallbacks == shield.infeasible == 0
    assert shield._warm is None and shield._last_command is None and shield.collision.screen
    env.step(np.zeros(env.action_space.shape))
    assert shield.calls == env.unwrapped.n_substeps
    env.close()


def test_reset_takes_a_filter_state_and_the_env_of_the_protocol_before_it():
    from dualarm_env.filters import FilterState

    robot = get_robot("modular")
    q, zeros = np.array(robot.nominal_q), np.zeros(robot.n)
    shield = Shield(robot, backend="qp")
    shield.reset(FilterState(q, zeros, np.array(robot.qdot_max), 0.004, "dynamic"))
    assert shield.dt == 0.004 and shield.mode == "dynamic"
    env = gym.make("dualarm/Modular-v0", physics_dt=0.005)
    old = Shield(robot, backend="qp")
    old.reset(env.unwrapped)  # an env: physics_dt and mode read from it
    assert old.dt == 0.005 and old.mode == "kinematic"


def test_the_daqp_alias_is_accepted_wherever_qp_is():
    from evaluate.paper import RunSpec
    from train.core import resolve_config

    assert resolve_config({"shield": "daqp"})["shield"] == "daqp"
    assert RunSpec("modular", "tracking", "daqp", 0.1).planner == "daqp"
    assert gym.make("dualarm/Modular-v0", shield="daqp").unwrapped.shield.backend == "daqp"
