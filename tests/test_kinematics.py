"""Numpy kinematics against PyBullet (positions, calculateJacobian) and finite differences."""

import numpy as np
import pybullet as p
import pytest

from dualarm_env.robots import ROBOTS
from dualarm_env.sim import BulletSim

# PyBullet 3.2 returns link states and Jacobians rounded through single precision: measured deviations
# from our double-precision FK are up to ~1.5e-7 m, so 1e-9 is out of reach; 1e-6 still catches any
# wrong origin, axis or offset (those are millimetres or more).
BULLET_ATOL = 1e-6


def _random_q(robot, rng):
    lo, hi, _ = robot.limits
    return rng.uniform(lo, hi)


@pytest.fixture(params=sorted(ROBOTS), scope="module")
def robot_and_sim(request):
    robot = ROBOTS[request.param]
    sim = BulletSim(robot, physics_dt=0.001)
    link_of = {}
    for j in range(sim.client.getNumJoints(sim.body)):
        link_of[sim.client.getJointInfo(sim.body, j)[12].decode()] = j
    yield robot, sim, link_of
    sim.close()


def _bullet_point(sim, link, offset):
    """World position of a point given in a link's URDF frame, and the localPosition that PyBullet's
    calculateJacobian wants for it: measured (and bullet3 issue #4668), the point relative to the URDF
    link origin but expressed in the inertial frame's orientation, not relative to the COM."""
    state = sim.client.getLinkState(sim.body, link, computeForwardKinematics=True)
    R = np.array(sim.client.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    R_inertial = np.array(sim.client.getMatrixFromQuaternion(state[3])).reshape(3, 3)
    return np.array(state[4]) + R @ np.asarray(offset), R_inertial.T @ np.asarray(offset)


def test_fk_and_jacobians_match_pybullet(robot_and_sim):
    robot, sim, link_of = robot_and_sim
    rng = np.random.default_rng(0)
    movable = [j for j in range(sim.client.getNumJoints(sim.body)) if sim.client.getJointInfo(sim.body, j)[2] != p.JOINT_FIXED]
    assert movable == sorted(sim.joint_indices)
    column = [movable.index(j) for j in sim.joint_indices]
    for _ in range(5):
        q = _random_q(robot, rng)
        sim.set_state(q, np.zeros_like(q))
        state = robot.kinematics.state(q)
        n1 = robot.kinematics.dofs[0]
        for arm_index, arm in enumerate(state.arms):
            points = [(robot.ee_links[arm_index], (0.0, 0.0, 0.0), arm.ee, arm.ee_jacobian)]
            points += [(kp.link, kp.offset, arm.key_points[k], arm.key_jacobians[k])
                       for k, kp in enumerate(robot.key_points[arm_index])]
            for link, offset, ours, our_jac in points:
                world, local = _bullet_point(sim, link_of[link], offset)
                np.testing.assert_allclose(ours, world, atol=BULLET_ATOL)
                order = [0.0] * len(movable)
                for j, value in zip(sim.joint_indices, q):
                    order[movable.index(j)] = float(value)
                lin, _ = sim.client.calculateJacobian(sim.body, link_of[link], list(local), order,
                                                      [0.0] * len(movable), [0.0] * len(movable))
                bullet_jac = np.array(lin)[:, column]
                cols = slice(0, n1) if arm_index == 0 else slice(n1, None)
                np.testing.assert_allclose(our_jac, bullet_jac[:, cols], atol=BULLET_ATOL)
                other = slice(n1, None) if arm_index == 0 else slice(0, n1)
                np.testing.assert_allclose(bullet_jac[:, other], 0.0, atol=1e-12)


def test_jacobians_match_finite_differences(robot_and_sim):
    robot, _, _ = robot_and_sim
    rng = np.random.default_rng(1)
    q = _random_q(robot, rng)
    state = robot.kinematics.state(q)
    h = 1e-6
    n1 = robot.kinematics.dofs[0]
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = h
        plus, minus = robot.kinematics.state(q + dq), robot.kinematics.state(q - dq)
        arm, col = (0, i) if i < n1 else (1, i - n1)
        fd_ee = (plus.arms[arm].ee - minus.arms[arm].ee) / (2 * h)
        fd_kp = (plus.arms[arm].key_points - minus.arms[arm].key_points) / (2 * h)
        np.testing.assert_allclose(state.arms[arm].ee_jacobian[:, col], fd_ee, atol=1e-8)
        np.testing.assert_allclose(state.arms[arm].key_jacobians[:, :, col], fd_kp, atol=1e-8)


def test_batched_points_equal_single_states(robot_and_sim):
    robot, _, _ = robot_and_sim
    rng = np.random.default_rng(2)
    qs = np.array([_random_q(robot, rng) for _ in range(4)])
    ee, kp = robot.kinematics.points(qs)
    for b, q in enumerate(qs):
        state = robot.kinematics.state(q)
        np.testing.assert_allclose(ee[b], state.ee, atol=1e-14)
        np.testing.assert_allclose(kp[b], np.stack([a.key_points for a in state.arms]), atol=1e-14)


def test_bad_configuration_shape_raises():
    robot = ROBOTS["modular"]
    with pytest.raises(ValueError, match="q must have shape"):
        robot.kinematics.state(np.zeros(3))


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_reach_bounds_the_hand_and_is_tight_when_the_arm_is_straight(name):
    """The shoulder stays put and no configuration takes the hand beyond the radius; the modular arm,
    straight at q = 0, reaches exactly its link lengths' sum (0.6 m)."""
    robot = ROBOTS[name]
    rng = np.random.default_rng(3)
    for i, arm in enumerate(robot.kinematics.arms):
        shoulder, radius = arm.reach()
        for _ in range(200):
            q = _random_q(robot, rng)
            state = robot.kinematics.state(q).arms[i]
            np.testing.assert_allclose(state.joint_origins[0], shoulder, atol=1e-12)
            assert np.linalg.norm(state.ee - shoulder) <= radius + 1e-12
        if name == "modular":
            assert radius == pytest.approx(0.6, abs=1e-12)
            straight = robot.kinematics.state(np.zeros(robot.kinematics.n)).arms[i]
            assert np.linalg.norm(straight.ee - shoulder) == pytest.approx(radius, abs=1e-12)
