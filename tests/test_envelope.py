"""The covering spheres contain every collision shape of both robots; the contact gate never hides a
contact PyBullet reports."""

import numpy as np
import pybullet as p
import pytest

from dualarm_env import DualArmEnv, get_robot
from dualarm_env.envelope import ContactGate


def _surface_samples(sim, rng, per_shape=400):
    """World points sampled on the surface of every collision shape of each arm (from PyBullet's own poses)."""
    samples = ([], [])
    arm_of = {}
    for arm, links in enumerate(sim.arm_links):
        for link in links:
            arm_of[link] = arm
    for link, arm in arm_of.items():
        state = p.getLinkState(sim.body, link, computeForwardKinematics=True, physicsClientId=sim._id)
        com_pos, R_com = np.array(state[0]), np.array(p.getMatrixFromQuaternion(state[1])).reshape(3, 3)
        for shape in p.getCollisionShapeData(sim.body, link, physicsClientId=sim._id):
            # PyBullet gives each shape's frame relative to the link's inertial (centre-of-mass) frame
            geom, dims, local_pos, local_orn = shape[2], shape[3], np.array(shape[5]), shape[6]
            centre = com_pos + R_com @ local_pos
            R = R_com @ np.array(p.getMatrixFromQuaternion(local_orn)).reshape(3, 3)
            u = rng.normal(size=(per_shape, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            if geom in (p.GEOM_CAPSULE, p.GEOM_CYLINDER):
                length, radius = dims[0], dims[1]
                z = rng.uniform(-length / 2, length / 2, per_shape)
                ring = u[:, :2] / np.linalg.norm(u[:, :2], axis=1, keepdims=True) * radius
                local = np.column_stack([ring, z])
                if geom == p.GEOM_CAPSULE:  # and the caps
                    caps = u * radius + np.array([0, 0, length / 2]) * np.sign(u[:, 2:3])
                    local = np.vstack([local, caps])
                else:
                    local = np.vstack([local, np.column_stack([ring * np.sqrt(rng.uniform(0, 1, (per_shape, 1))),
                                                               np.sign(u[:, 2]) * length / 2])])
            elif geom == p.GEOM_BOX:
                local = rng.uniform(-0.5, 0.5, (per_shape, 3)) * np.array(dims)
                face = rng.integers(0, 3, per_shape)
                local[np.arange(per_shape), face] = np.sign(u[np.arange(per_shape), face]) * np.array(dims)[face] / 2
            elif geom == p.GEOM_SPHERE:
                local = u * dims[0]
            else:
                pytest.fail(f"unexpected collision shape {geom}")
            samples[arm].append(centre + local @ R.T)
    return [np.vstack(s) for s in samples]


def _worst_outside(name, drop=None, configurations=5):
    """Largest distance (m) of a sampled surface point outside every covering sphere of its arm;
    ``drop`` = (arm, index) removes one sphere first."""
    robot = get_robot(name)
    env = DualArmEnv(robot=name)
    gate = ContactGate(robot, margin=0.0)
    radii = [gate.r1.copy(), gate.r2.copy()]
    if drop is not None:
        radii[drop[0]][drop[1]] = -np.inf  # a sphere that contains nothing
    rng = np.random.default_rng(0)
    lo, hi, _ = robot.limits
    n1, worst = gate.kinematics.dofs[0], -np.inf
    for _ in range(configurations):
        q = rng.uniform(lo, hi)
        env.sim.set_state(q, np.zeros_like(q))
        samples = _surface_samples(env.sim, rng)
        centres = (gate.kinematics.arms[0].positions(q[:n1])[1:], gate.kinematics.arms[1].positions(q[n1:])[1:])
        for arm in range(2):
            d = np.linalg.norm(samples[arm][:, None] - centres[arm][None], axis=-1) - radii[arm]
            worst = max(worst, d.min(axis=1).max())
    env.close()
    return worst


@pytest.mark.parametrize("name", ["modular", "baxter"])
def test_every_collision_shape_point_is_inside_a_sphere_of_its_arm(name):
    assert _worst_outside(name) <= 1e-6


@pytest.mark.parametrize("name, drop", [("modular", (0, 0)), ("baxter", (1, 5))])
def test_removing_a_sphere_leaves_points_uncovered(name, drop):
    assert _worst_outside(name, drop, configurations=1) > 1e-3


@pytest.mark.parametrize("name", ["modular", "baxter"])
def test_the_gate_never_hides_a_contact(name):
    robot = get_robot(name)
    env = DualArmEnv(robot=name)
    gate = ContactGate(robot)
    rng = np.random.default_rng(1)
    lo, hi, _ = robot.limits
    contacts = skipped = 0
    for _ in range(400):
        q = rng.uniform(lo, hi)
        env.sim.set_state(q, np.zeros_like(q))
        touching = env.sim.arms_in_contact()
        contacts += touching
        if not gate.possible(q):
            skipped += 1
            assert not touching
    env.close()
    assert contacts > 5 and skipped > 50
