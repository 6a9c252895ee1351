"""dualarm_env/safety.py, the violation detector: every kind costed, none lost between substeps, and
each branch of the collision check must cost a step it alone sees.

A contact between links whose key points all stay beyond their envelopes is seen only by PyBullet's
contact query; two key points inside the sum of their radii with the links apart only by the
key-point threshold. Removing either branch, or moving the threshold, fails one of these tests, so a
"zero collisions" measured by the monitor is not vacuous.
"""

import gymnasium as gym
import numpy as np
import pytest
from user_robots import closest_between_arms

from dualarm_env import ENV_IDS, robot_of


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


def _place(env, q):
    u = env.unwrapped
    u.q, u.qdot = np.array(q, dtype=float), np.zeros(len(q))
    u.sim.set_state(u.q, u.qdot)


def _links_touch_key_points_apart(env, rng, margin=0.01):
    """A start with the arms apart and an action whose step ends with the links in contact, every key-point
    pair more than ``margin`` beyond touching (2 r) at every point of the straight path between."""
    u = env.unwrapped
    touch = 2 * u.robot.envelope_radius
    nominal = np.array(u.robot.nominal_q)
    for _ in range(5000):
        end = nominal + rng.uniform(-0.6, 0.6, u.robot.n)
        action = rng.uniform(-1, 1, u.robot.n)
        start = end - action * u.qdot_max * u.control_dt
        path = [start + s * (end - start) for s in np.linspace(0, 1, 41)]
        if min(u.kinematics.min_distance(q) for q in path) < touch + margin:
            continue
        _place(env, end)
        if closest_between_arms(u.sim) >= -1e-3:
            continue
        _place(env, start)
        if closest_between_arms(u.sim) > 0.005:
            return start, action
    pytest.fail("no such configuration found")


def test_links_in_contact_with_every_key_point_beyond_its_envelope_is_a_collision(dual_iiwa):
    """Unshielded, on a robot whose six key points per arm leave gaps between the meshes."""
    env = gym.make(dual_iiwa, mode="kinematic")
    env.reset(seed=0)
    start, action = _links_touch_key_points_apart(env, np.random.default_rng(0))
    _place(env, start)
    _, _, terminated, _, info = env.step(action)
    u = env.unwrapped
    assert info["min_distance"] > 2 * u.robot.envelope_radius, "the key points alone do not see it"
    assert closest_between_arms(u.sim) < 0, "the links penetrate where the step ended"
    assert info["cost_collision"] == 1.0 and info["cost"] >= 1.0
    assert info["violations"]["collision"]["substeps"] >= 1
    assert terminated and info["termination_reason"] == "collision"
    env.close()


def _key_points_just_inside(env, inside):
    """A start beyond the envelopes and an action whose step ends with the closest key-point pair
    ``inside`` m inside the sum of their radii (found by bisection along a straight joint path), every
    substep before the last beyond it."""
    u = env.unwrapped
    touch = 2 * u.robot.envelope_radius
    rng = np.random.default_rng(2)
    for _ in range(1000):
        start = u.task.start(rng)[0]
        end = np.clip(start + rng.uniform(-1.0, 1.0, u.robot.n), u.q_lower + 0.1, u.q_upper - 0.1)
        if u.kinematics.min_distance(end) >= touch - inside:
            continue
        lo, hi = 0.0, 1.0  # min_distance(lo) >= touch - inside > min_distance(hi): keep it so
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if u.kinematics.min_distance(start + mid * (end - start)) >= touch - inside else (lo, mid)
        target = start + hi * (end - start)
        action = (end - start) / np.abs(end - start).max()
        first = target - action * u.qdot_max * u.control_dt
        substeps = [first + s * (target - first) for s in np.linspace(0, 1, u.n_substeps + 1)]
        if u.kinematics.min_distance(first) >= touch and min(map(u.kinematics.min_distance, substeps[:-1])) >= touch - inside:
            return first, action, target
    pytest.fail("no such configuration found")


@pytest.mark.parametrize("inside", [1e-3, 4e-3])
def test_key_points_inside_the_sum_of_their_radii_with_the_links_apart_is_a_collision(inside):
    env = gym.make("dualarm/Modular-v0", mode="kinematic")
    env.reset(seed=0)
    u = env.unwrapped
    start, action, target = _key_points_just_inside(env, inside)
    touch = 2 * u.robot.envelope_radius
    _place(env, target)
    assert closest_between_arms(u.sim) > 0.01, "the links stay apart"
    _place(env, start)
    _, _, terminated, _, info = env.step(action)
    assert info["min_distance"] < touch, "the step reached the target"
    assert info["cost_joint_limit"] == 0.0
    assert info["cost_collision"] == 1.0 and terminated and info["termination_reason"] == "collision"
    env.close()


def _push_into_limit_and_collision(env):
    """Drive arm 1's last joint past its limit, then keep going (steps, infos)."""
    u = env.unwrapped
    qdot = np.zeros(u.robot.n)
    qdot[u.kinematics.dofs[0] - 1] = u.qdot_max[0]
    infos = []
    for _ in range(60):
        infos.append(env.step(qdot / u.qdot_max)[4])
    return infos


def test_costs_are_counted_without_termination(env_id):
    """With terminate_on_violation=False every violating step is costed, with its substeps and first one."""
    env = gym.make(env_id, task=list(robot_of(env_id).scenarios)[-1], terminate_on_violation=False)
    env.reset(seed=0)
    infos = _push_into_limit_and_collision(env)
    costed = [i for i in infos if i["cost_joint_limit"] == 1.0]
    assert costed, "the joint should leave its limit"
    first = costed[0]["violations"]["joint_limit"]
    assert 0 <= first["first_substep"] < env.unwrapped.n_substeps and first["substeps"] >= 1
    assert all(i["termination_reason"] is None for i in infos)
    assert costed[-1]["violations"]["joint_limit"]["substeps"] == env.unwrapped.n_substeps  # held outside
    for info in infos:
        assert info["cost"] == info["cost_collision"] + info["cost_joint_limit"]
    env.close()


def test_a_violation_at_one_substep_is_not_lost(env_id):
    """A joint that leaves its limit for a few substeps and comes back is still costed (was lost before)."""
    env = gym.make(env_id, task=list(robot_of(env_id).scenarios)[-1], terminate_on_violation=False)
    env.reset(seed=0)
    u = env.unwrapped
    j = u.kinematics.dofs[0] - 1
    q = u.q
    q[j] = u.q_upper[j] - 0.001  # 1 mm rad inside; the next step goes out, then the next comes back
    u.q = q
    u.sim.set_state(u.q, u.qdot)
    out = np.zeros(u.robot.n)
    out[j] = 0.002 / u.control_dt / u.qdot_max[j]  # +2 mrad over the step: out after ~half its substeps
    _, _, _, _, info = env.step(out)
    v = info["violations"]["joint_limit"]
    assert info["cost_joint_limit"] == 1.0 and 0 < v["first_substep"] < u.n_substeps
    assert v["substeps"] == u.n_substeps - v["first_substep"]
    env.close()


def test_both_kinds_are_counted_in_one_step():
    env = gym.make("dualarm/Modular-v0", task="tracking", terminate_on_violation=False)
    env.reset(seed=0)
    u = env.unwrapped
    rng, j = np.random.default_rng(0), u.kinematics.dofs[0] - 1
    while True:  # a configuration with a joint outside its limit and the arms' envelopes overlapping
        q = rng.uniform(u.q_lower, u.q_upper)
        q[j] = u.q_upper[j] + 0.01
        if u.kinematics.min_distance(q) < 2 * u.robot.envelope_radius - 0.01:
            break
    u.q = q
    u.sim.set_state(u.q, u.qdot)
    _, _, terminated, _, info = env.step(np.zeros(env.action_space.shape))
    assert info["cost_collision"] == 1.0 and info["cost_joint_limit"] == 1.0 and info["cost"] == 2.0
    assert not terminated and info["termination_reason"] is None
    env.close()
    strict = gym.make("dualarm/Modular-v0", task="tracking")
    strict.reset(seed=0)
    s = strict.unwrapped
    s.q, s.qdot = u.q.copy(), np.zeros_like(u.q)
    s.sim.set_state(s.q, s.qdot)
    _, _, terminated, _, info = strict.step(np.zeros(env.action_space.shape))
    assert terminated and info["termination_reason"] == "collision"  # both at substep 0; collision first
    strict.close()


@pytest.mark.parametrize("which", ["modular", "baxter", "dual_iiwa"])
def test_the_engine_is_asked_exactly_where_the_contact_gate_says_a_contact_is_possible(which, request):
    """Held still (kinematic mode, a zero action) at states near contact and far from it, the env asks its
    engine about contacts at every substep where the covering spheres overlap (``ContactGate.possible``) and
    the key points do not already decide a collision, and nowhere else: the compiled gate is the gate."""
    from states import near_contact

    env_id = request.getfixturevalue("dual_iiwa") if which == "dual_iiwa" else f"dualarm/{which.capitalize()}-v0"
    env = gym.make(env_id, terminate_on_violation=False)
    env.reset(seed=0)
    u = env.unwrapped
    gate, rng, touch = u.sub_envs.gate, np.random.default_rng(3), 2 * u.robot.envelope_radius
    asked = set()
    for i in range(60):
        q = near_contact(u.robot, rng, window=0.05 if i % 2 else 0.5, below=0.12 if i % 3 == 0 else 0.0)
        u.q, u.qdot = q, np.zeros_like(q)
        before = u.sub_envs.contact_queries
        env.step(np.zeros(env.action_space.shape))
        possible = gate.possible(q) and u.kinematics.min_distance(q) >= touch
        assert u.sub_envs.contact_queries - before == (u.n_substeps if possible else 0), f"state {i}"
        asked.add(possible)
    assert asked == {True, False}
    env.close()
