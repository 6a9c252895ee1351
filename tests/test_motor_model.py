"""The motor model behind the shield's dynamic mode (planners/shield.py): PyBullet's velocity motors, with
the URDF's efforts and gravity compensated, follow a command whose change per physics step is at most
a_j dt (``planners.DynamicSettings.motor_acceleration``) to within a small tracking error, which the shield's margins
absorb. Measured here on the commands the shield itself issues under chosen actions."""

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env import ENV_IDS
from planners import parameters_of
from planners.attacks import ATTACKS

# one id per robot: a -v1 id differs from its -v0 in the random task's draw and in the whole body's rows, which
# tests/test_registration.py, test_whole_body.py and test_shield_attack.py test (running these twice would
# add ~2 min)
V0_IDS = tuple(env_id for env_id in ENV_IDS if env_id.endswith("-v0"))


class TrackingRecorder:
    """A shield in front of a shield: after each physics step, |qdot - last command| per joint."""

    def __init__(self, shield):
        self.inner, self.errors, self.steps, self._last = shield, [], [], None

    def __getattr__(self, name):  # kinematics, robot, ...: the inner shield's (the attacks read them)
        return getattr(self.inner, name)

    def reset(self, state):
        self._last = None
        self.inner.reset(state)

    def filter(self, state, qdot):
        if self._last is not None:
            self.errors.append(np.abs(state.qdot - self._last))
        out, info = self.inner.filter(state, qdot)
        if self._last is not None:
            self.steps.append(np.abs(out - self._last))
        self._last = out.copy()
        return out, info


def _record(env_id, attack, steps=150, seed=3, **kwargs):
    env = gym.make(env_id, shield="qp", mode="dynamic", terminate_on_violation=False, **kwargs)
    u = env.unwrapped
    recorder = u.shield = TrackingRecorder(u.shield)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(steps):
        env.step(ATTACKS[attack](env))
    acceleration = parameters_of(u.robot).dynamic.accelerations(u.robot.n)
    margins = parameters_of(u.robot).dynamic
    env.close()
    return np.array(recorder.errors), np.array(recorder.steps), acceleration, u.physics_dt, margins


@pytest.mark.parametrize("physics", ["pybullet", "mujoco"])
@pytest.mark.parametrize("env_id", V0_IDS)
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_motors_follow_the_shields_commands(env_id, attack, physics):
    """Both engines' motors (MuJoCo's, measured: p99 <= 0.0012, max <= 0.0012 rad/s: its servos reach their
    command within a step where the effort allows)."""
    if physics == "mujoco":
        pytest.importorskip("mujoco")
    errors, steps, acceleration, dt, margins = _record(env_id, attack, physics=physics)
    # the shield keeps every command within a_j dt of the previous one (MotorLimit)
    assert (steps <= acceleration * dt + 1e-9).all()
    # and the motors follow (measured: p99 <= 0.04, max <= 0.055 rad/s, Baxter's s0 under hands_together)
    assert np.percentile(errors.max(axis=1), 99) < 0.05  # rad/s
    assert errors.max() < 0.08
    # an error held for one physics step moves a joint e dt: a small part of the margin the shield keeps
    assert errors.max() * dt < 0.2 * min(margins.joint_margin, margins.clearance_margin)


def test_without_gravity_compensation_an_outstretched_baxter_arm_falls():
    """Why the model compensates gravity: the URDF's 50 Nm at s1 cannot hold an arm stretched out
    horizontally, whatever the motor is told (Baxter's own controllers compensate gravity)."""
    drops = {}
    for compensated in (True, False):
        env = gym.make("dualarm/Baxter-v0", mode="dynamic", gravity_compensation=compensated)
        u = env.unwrapped
        env.reset(seed=0)
        q = np.array(u.robot.nominal_q)
        q[[1, 3, 5]] = 0.0  # arm 1: shoulder, elbow and wrist pitch level
        u.sim.set_state(q, np.zeros(u.robot.n))
        for _ in range(250):  # 0.5 s holding still
            u.sim.command_velocity(np.zeros(u.robot.n))
            q_now, _ = u.sim.step()
        drops[compensated] = abs(q_now[1] - q[1])
        env.close()
    assert drops[True] < 1e-3
    assert drops[False] > 0.05
