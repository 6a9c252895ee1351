"""A third robot is one module plus its URDF: two 2-link planar arms, defined here and nowhere else,
run through the env, a planner and the shield without editing any file of the library."""

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env import ROBOTS, RobotSpec, Scenario, env_ids, get_robot, register_robot
from dualarm_env.kinematics import KeyPoint
from dualarm_env.references import DualReference, ellipse, fixed_point
from dualarm_env.robots.registry import ENV_ROBOTS
from planners import make_planner

ENV_ID = "dualarm/TinyPlanar-v0"
L1, L2 = 0.3, 0.25


def _link(name, length):
    inertia = f'<inertial><origin xyz="{length / 2} 0 0"/><mass value="0.5"/><inertia ixx="1e-4" iyy="1e-3" izz="1e-3" ' \
              'ixy="0" ixz="0" iyz="0"/></inertial>'
    shape = f'<origin xyz="{length / 2} 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.02" length="{length}"/></geometry>'
    return f'<link name="{name}">{inertia}<visual>{shape}</visual><collision>{shape}</collision></link>'


def _urdf(path):
    point_mass = ('<inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" '
                  'iyz="0"/></inertial>')
    parts = ['<?xml version="1.0"?><robot name="tiny">', f'<link name="world">{point_mass}</link>']
    for arm, x, yaw in (("a", -0.35, 0.0), ("b", 0.35, 3.14159265)):
        mount = (f'<joint name="{arm}_mount" type="fixed"><parent link="world"/><child link="{arm}_base"/>'
                 f'<origin xyz="{x} 0 0.5" rpy="0 0 {yaw}"/></joint>')
        parts += [f'<link name="{arm}_base">{point_mass}</link>', mount, _link(f"{arm}_l1", L1), _link(f"{arm}_l2", L2),
                  f'<link name="{arm}_ee">{point_mass}</link>']
        for j, (parent, child, offset) in enumerate(((f"{arm}_base", f"{arm}_l1", 0.0), (f"{arm}_l1", f"{arm}_l2", L1))):
            joint = (f'<joint name="{arm}_j{j + 1}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                     f'<origin xyz="{offset} 0 0"/><axis xyz="0 -1 0"/>'
                     f'<limit lower="-2.5" upper="2.5" velocity="2.0" effort="20"/></joint>')
            parts.append(joint)
        tip = (f'<joint name="{arm}_tip" type="fixed"><parent link="{arm}_l2"/><child link="{arm}_ee"/>'
               f'<origin xyz="{L2} 0 0"/></joint>')
        parts.append(tip)
    path.write_text("".join(parts) + "</robot>")


def _key_points(arm):
    return (KeyPoint(f"{arm}_l1", (L1 / 2, 0, 0)), KeyPoint(f"{arm}_l2"), KeyPoint(f"{arm}_l2", (L2 / 2, 0, 0)),
            KeyPoint(f"{arm}_ee"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny") / "tiny.urdf"
    _urdf(path)
    q0 = (0.6, -0.9, -0.6, 0.9)  # arm b is mounted turned by pi about z: mirrored angles
    spec = RobotSpec(
        name="tiny", urdf=path, arm_joints=(("a_j1", "a_j2"), ("b_j1", "b_j2")), ee_links=("a_ee", "b_ee"),
        key_points=(_key_points("a"), _key_points("b")), envelope_radius=0.03, safety_distance=0.08,
        task_axes=(0, 2), q_lower=(-2.5,) * 4, q_upper=(2.5,) * 4, qdot_max=(2.0,) * 4,
        scenarios={"reach": Scenario(q0, lambda ee0: DualReference((ellipse(ee0[0] - (0.05, 0), (0.05, 0), (0, 0.05), 1.0),
                                                                   fixed_point(ee0[1]))), 3.0, "arm a circles")},
        nominal_q=q0, random_spread=0.2, workspace=((-1, -0.1, -0.2), (1, 0.1, 1.2)),
        camera={"target": (0, 0, 0.5), "distance": 1.4, "yaw": 0.0, "pitch": -5.0})
    register_robot(spec, env_id=ENV_ID)
    yield spec
    ROBOTS.pop("tiny", None)
    ENV_ROBOTS.pop(ENV_ID, None)
    gym.registry.pop(ENV_ID, None)


def test_a_third_robot_runs_env_planner_and_shield(tiny):
    assert get_robot("tiny") is tiny and ENV_ID in env_ids()
    env = gym.make(ENV_ID, shield="rnn")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.action_space.seed(0)
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated, "the shield keeps the tiny arms apart and inside their limits"
        assert info["min_distance"] >= tiny.safety_distance - 1e-3
        if truncated:
            env.reset()
    env.close()
    scenario = gym.make(ENV_ID, task="reach", control_dt=1e-3, physics_dt=1e-3, max_episode_steps=5000)
    scenario.reset(seed=0)
    planner = make_planner("rnn", tiny)
    u = scenario.unwrapped
    for _ in range(3000):
        result = planner.plan(u.q, *u.target(), 1e-3)
        _, _, terminated, _, info = scenario.step(np.clip(result.qdot / u.qdot_max, -1, 1))
        assert not terminated
    assert max(info["tracking_error"]) < 1e-3
    scenario.close()
