"""The built-in Baxter model against the official Rethink URDF (optional package example-robot-data)."""

import numpy as np
import pybullet as p
import pytest
from pybullet_utils import bullet_client

from dualarm_env import get_robot
from dualarm_env.robots import baxter_official

pytestmark = pytest.mark.skipif(not baxter_official.is_available(),
                                reason='needs the official meshes: pip install "dualarm[meshes]"')


def test_builtin_fk_equals_the_official_urdf():
    robot = get_robot("baxter")
    client = bullet_client.BulletClient(connection_mode=p.DIRECT)
    body = client.loadURDF(str(baxter_official.official_urdf_path()), useFixedBase=True)
    joint, link = {}, {}
    for j in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, j)
        joint[info[1].decode()] = j
        link[info[12].decode()] = j
    names = [name for arm in robot.arm_joints for name in arm]
    rng = np.random.default_rng(0)
    lo, hi, _ = robot.limits
    worst = 0.0
    for _ in range(20):
        q = rng.uniform(lo, hi)
        for name, value in zip(names, q):
            client.resetJointState(body, joint[name], value)
        state = robot.kinematics.state(q)
        for arm_index, arm in enumerate(state.arms):
            ee = client.getLinkState(body, link[robot.ee_links[arm_index]], computeForwardKinematics=True)[4]
            worst = max(worst, np.abs(arm.ee - ee).max())
            for kp, ours in zip(robot.key_points[arm_index], arm.key_points):
                frame = client.getLinkState(body, link[kp.link], computeForwardKinematics=True)
                R = np.array(client.getMatrixFromQuaternion(frame[5])).reshape(3, 3)
                worst = max(worst, np.abs(ours - (np.array(frame[4]) + R @ np.array(kp.offset))).max())
    client.disconnect()
    assert worst < 1e-6, worst


def test_missing_package_message(monkeypatch):
    monkeypatch.setattr(baxter_official, "DISTRIBUTION", "no-such-distribution")
    baxter_official._source_urdf.cache_clear()
    try:
        with pytest.raises(ModuleNotFoundError, match=r"pip install \"dualarm\[meshes\]\""):
            baxter_official.official_urdf_path()
    finally:
        baxter_official._source_urdf.cache_clear()
