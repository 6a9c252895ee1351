"""The shield on a robot the library did not write: two KUKA iiwa arms with mesh collision shapes
(examples/dual_iiwa.py), the whole body kept safe and a table under the arms, under every attack of
planners/attacks.py, both simulation modes, both backends.

Contacts are checked by PyBullet's closest points between the two arms' collision shapes at every state the
physics passes through (on an independent client), and by one with the whole body's checked pairs and the table
(tests/body_oracle.py) after every control step, independent of the envelope the shield keeps and of the
env's violation detector.
"""

import gymnasium as gym
import numpy as np
import pytest
from body_oracle import BodyOracle

from dualarm_env.body import collision_model
from planners.attacks import ATTACKS, attack_rollout

# a table top 2 cm below the arms' bases (which stand on it: a base in a table is no contact)
TABLE = {"shape": "box", "position": [0.0, 0.3, -0.07], "half_extents": [1.0, 0.7, 0.05]}


class _ClosestRecorder:
    """Asked in Python before every physics step (a filter without a compiled batch: the env's Python path,
    which tests/test_vector.py holds bit-identical to the compiled one), it records the closest distance
    between the arms' collision shapes at the state it is called in, on an independent client, then hands
    the command to the shield (None: passes it on)."""

    def __init__(self, inner, oracle):
        self.inner, self.oracle, self.record = inner, oracle, []

    def __getattr__(self, name):  # the shield's own attributes (kinematics, counters) for the attacks
        return getattr(self.__dict__["inner"], name)

    def reset(self, state):
        if self.inner is not None:
            self.inner.reset(state)

    def filter(self, state, qdot):
        self.record.append(self.oracle.closest_between_arms(state.q))
        return (qdot, {}) if self.inner is None else self.inner.filter(state, qdot)


def _closest_at_every_physics_step(env):
    """PyBullet's closest distance between the arms at every state the physics passes through: before each
    physics step (the shield's turn) and where each control step ends; returns the list it fills."""
    u = env.unwrapped
    recorder = u.shield = _ClosestRecorder(u.shield, BodyOracle(u.robot))
    step = u.step

    def stepped(action):
        out = step(action)
        recorder.record.append(recorder.oracle.closest_between_arms(u.q))
        return out

    u.step = stepped
    return recorder.record


@pytest.mark.parametrize("steps", [80, pytest.param(1000, marks=pytest.mark.slow, id="long")])
@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
@pytest.mark.parametrize("backend", ["rnn", "qp"])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_no_contact_under_attack(dual_iiwa, attack, backend, mode, steps):
    """80 steps each by default (1,600 physics steps); the slow set, 1,000 steps."""
    env = gym.make(dual_iiwa, shield=backend, mode=mode, terminate_on_violation=False, whole_body=True,
                   obstacles=[TABLE])
    closest = _closest_at_every_physics_step(env)
    u = env.unwrapped
    oracle, contacts, step = BodyOracle(u.robot, collision_model(u.robot).checked, [TABLE]), [], u.step

    def judged(action):
        out = step(action)
        contacts.append(oracle.contacts(u.q))
        return out

    u.step = judged
    out = attack_rollout(env, attack, steps=steps, seed=3)
    env.close()
    oracle.close()
    assert len(closest) == steps * (env.unwrapped.n_substeps + 1)
    assert min(closest) > 0.0, "PyBullet finds the arms' meshes touching"
    assert not any(contacts), f"the independent client finds contacts: {[c for c in contacts if c][:3]}"
    assert out["collisions"] == 0 and out["limit_violations"] == 0
    assert out["body_collisions"] == 0 and out["obstacle_collisions"] == 0
    assert out["worst_gap_m"] >= -1e-3 and out["infeasible_steps"] == 0


@pytest.mark.parametrize("rates", [(0.002, 0.002), (0.005, 0.015)], ids=["every-step", "odd"])
@pytest.mark.parametrize("attack", ["hands_together", "away_from_middle"])
def test_no_contact_under_attack_at_other_rates(dual_iiwa, attack, rates):
    physics_dt, control_dt = rates
    env = gym.make(dual_iiwa, shield="qp", mode="dynamic", terminate_on_violation=False,
                   physics_dt=physics_dt, control_dt=control_dt)
    closest = _closest_at_every_physics_step(env)
    out = attack_rollout(env, attack, steps=round(3.0 / control_dt), seed=5)
    env.close()
    assert min(closest) > 0.0
    assert out["collisions"] == 0 and out["limit_violations"] == 0


def test_the_attacks_bring_the_unshielded_arms_into_contact(dual_iiwa):
    """Without the shield the same attacks do touch: the tests above are not passing for want of trying."""
    touched = {}
    for attack in ("hands_together", "toward_other_arm"):
        env = gym.make(dual_iiwa, terminate_on_violation=False)
        closest = _closest_at_every_physics_step(env)
        env.reset(seed=3)
        u = env.unwrapped
        for _ in range(120):
            if attack == "hands_together":
                action = ATTACKS[attack](env)
            else:  # toward_other_arm reads the shield's envelope: the key points' closest pair instead
                state = u.kinematics.state(u.q)
                k, m = np.unravel_index(np.argmin(state.pair_distances()), state.pair_distances().shape)
                unit = state.arms[0].key_points[k] - state.arms[1].key_points[m]
                unit /= np.linalg.norm(unit)
                grad = np.concatenate([unit @ state.arms[0].key_jacobians[k], -unit @ state.arms[1].key_jacobians[m]])
                action = np.clip(-grad / np.abs(grad).max(), -1, 1)
            env.step(action)
        touched[attack] = min(closest)
        env.close()
    assert all(d < 0 for d in touched.values()), touched
