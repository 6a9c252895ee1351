"""Model errors (dualarm_env/model_errors.py): validated, drawn per episode, real in the physics, the same in
the batched env; the shield under them is attacked in test_shield_attack.py."""

import gymnasium as gym
import numpy as np
import pytest
from test_vector import rollout_against_envs

import dualarm_env
from dualarm_env.model_errors import ActionDelay, Draw, ModelErrors

pytest.importorskip("mujoco")


@pytest.mark.parametrize("kwargs, match", [
    ({"control_delay": -1}, "control_delay"), ({"control_delay": 1.5}, "control_delay"),
    ({"control_delay": (3, 1)}, "low <= high"), ({"effort_scale": 0.0}, r"effort_scale.*\(0, 1\]"),
    ({"effort_scale": 1.5}, "effort_scale"), ({"payload": -0.1}, "payload"), ({"payload": (0, 1, 2)}, "payload"),
    ({"payload": True}, "payload")])
def test_bad_values_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ModelErrors.of(**kwargs)


def test_where_an_error_cannot_act_the_env_says_so():
    with pytest.raises(ValueError, match="mode='dynamic'"):
        gym.make("dualarm/Modular-v1", effort_scale=0.5)
    with pytest.raises(ValueError, match="physics='mujoco'"):
        gym.make("dualarm/Modular-v1", mode="dynamic", payload=1.0)
    with pytest.raises(ValueError, match="cannot hold it"):
        gym.make("dualarm/Baxter-v1", mode="dynamic", physics="mujoco", shield="rnn", effort_scale=0.1, payload=5.0)
    env = gym.make("dualarm/Modular-v1", mode="dynamic", physics="mujoco", effort_scale=(0.5, 1.0))
    with pytest.raises(ValueError, match=r"effort_scale must be within the env's declared \[0.5, 1\]"):
        env.reset(seed=0, options={"model_draw": {"effort_scale": 0.2}})
    env.close()


def test_an_action_arrives_delay_steps_late_and_zeros_before():
    delay = ActionDelay(2, 1, 3)
    delay.reset(np.array([0, 1]), [2, 0])
    out = np.array([delay(np.array([[k], [-k]], dtype=float))[:, 0] for k in range(1, 7)])
    np.testing.assert_array_equal(out[:, 0], [0, 0, 1, 2, 3, 4])
    np.testing.assert_array_equal(out[:, 1], [-1, -2, -3, -4, -5, -6])
    held = delay(np.array([[7.0], [-7.0]]), mask=np.array([True, False]))  # a sub-env that does not step
    assert held[0, 0] == 5 and delay.steps.tolist() == [7, 6]


def test_the_observation_holds_the_actions_in_flight_next_to_arrive_first():
    """Kinematic Modular-v1 at a drawn delay of 1-3 steps: the observation's ``actions_in_flight`` are the last
    ``delay`` steps' arrivals, the next first (the actions sent, or zeros before the first arrives), zeros after
    them; the first of them is what moves the joints next."""
    env = gym.make("dualarm/Modular-v1", control_delay=(1, 3))
    rng = np.random.default_rng(3)
    n, layout = 8, env.unwrapped.observation_layout
    assert layout["actions_in_flight"].stop - layout["actions_in_flight"].start == 3 * n
    delays = set()
    for seed in range(4):
        obs, _ = env.reset(seed=seed)
        delay = env.unwrapped.model_draw.control_delay
        delays.add(delay)
        assert not obs[layout["actions_in_flight"]].any()
        sent = []
        for _ in range(6):
            q = env.unwrapped.q.copy()
            action = rng.uniform(-0.05, 0.05, n)
            obs, *_ = env.step(action)
            sent.append(action)
            arrived = (env.unwrapped.q - q) / (env.unwrapped.qdot_max * env.unwrapped.control_dt)
            expected_arrival = sent[-1 - delay] if len(sent) > delay else np.zeros(n)
            np.testing.assert_allclose(arrived, expected_arrival, atol=1e-6)
            flight = obs[layout["actions_in_flight"]].reshape(3, n)
            arriving = [sent[k] if k >= 0 else np.zeros(n) for k in range(len(sent) - delay, len(sent))]
            np.testing.assert_allclose(flight[:delay], arriving, atol=1e-6)  # before any arrives: zeros
            assert not flight[delay:].any()
    assert len(delays) > 1
    env.close()
    assert "actions_in_flight" not in gym.make("dualarm/Modular-v1").unwrapped.observation_layout


def test_nominal_values_change_nothing_and_ranges_are_drawn_per_episode():
    plain = gym.make("dualarm/Modular-v1", mode="dynamic", physics="mujoco")
    nominal = gym.make("dualarm/Modular-v1", mode="dynamic", physics="mujoco", control_delay=0, effort_scale=1.0,
                       payload=0.0)
    for env in (plain, nominal):
        env.reset(seed=4)
    a = np.full(8, 0.7)
    np.testing.assert_array_equal(plain.step(a)[0], nominal.step(a)[0])
    ranged = gym.make("dualarm/Modular-v1", mode="dynamic", physics="mujoco", control_delay=(0, 4),
                      effort_scale=(0.2, 1.0), payload=(0.0, 0.3))
    draws = set()
    for seed in range(6):
        ranged.reset(seed=seed)
        draw = ranged.unwrapped.model_draw
        assert 0 <= draw.control_delay <= 4 and 0.2 <= draw.effort_scale <= 1 and 0 <= draw.payload <= 0.3
        draws.add(draw)
    assert len(draws) == 6
    ranged.reset(seed=0)
    first = ranged.unwrapped.model_draw
    ranged.reset(seed=0)
    assert ranged.unwrapped.model_draw == first  # seeded: the same episode again
    for env in (plain, nominal, ranged):
        env.close()


def test_weaker_motors_and_payloads_act_in_the_physics():
    """Baxter on MuJoCo: from rest under a full command a motor at a tenth of its effort gains a tenth of the
    velocity in one physics step (to 1%: the arm's coupled inertia); a payload adds m |J_p|^2 + (2/5 m r^2) |J_r|^2 to each joint's inertia
    (a sphere at the hand) and its weight to the forces on the hand."""
    import mujoco

    from dualarm_env.mujoco_engine import PAYLOAD_RADIUS, MuJoCoEngine, payload_body

    robot = dualarm_env.get_robot("baxter")
    engine = MuJoCoEngine(robot, 0.002, num_envs=2, dynamic=True, gravity=False, payload=True)
    q0 = np.array(robot.nominal_q, dtype=float)
    for i in range(2):
        engine.reset(i, q0, np.zeros_like(q0))
    engine.set_model(1, 0.1, 0.0)
    _, qdot = engine.advance(np.array([0, 1]), np.full((2, robot.n), 2.0))
    saturated = qdot[0] < 1.99  # joints the full effort could not bring to 2 rad/s in one step
    assert saturated.sum() >= 4
    np.testing.assert_allclose(qdot[1][saturated], 0.1 * qdot[0][saturated], rtol=1e-2)  # coupled inertia
    m = 1.5
    engine.reset(0, q0, np.zeros_like(q0))
    before = engine.data(0).M[engine._diagonal].copy()
    engine.set_model(0, 1.0, m)
    model, data = engine.models(0), engine.data(0)
    assert engine.models(1).body_mass[model.body(payload_body(robot.ee_links[0])).id] == 0.0  # its own model
    mujoco.mj_forward(model, data)
    expected = before.copy()
    for link in robot.ee_links:
        jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        body = model.body(payload_body(link)).id
        mujoco.mj_jacBody(model, data, jacp, jacr, body)
        expected += m * (jacp[:, engine._vadr] ** 2).sum(0) + 0.4 * m * PAYLOAD_RADIUS ** 2 * (
            jacr[:, engine._vadr] ** 2).sum(0)
        assert data.xfrc_applied[body, 2] == pytest.approx(-9.81 * m)
    np.testing.assert_allclose(data.M[engine._diagonal], expected, rtol=1e-9, atol=1e-12)
    engine.close()


def test_the_batched_env_draws_and_delays_as_dual_arm_envs_do():
    seen = rollout_against_envs("modular", "rnn", False, "alternating", steps=30, num_envs=3, max_episode_steps=12,
                                mode="dynamic", physics="mujoco", control_delay=(0, 2), effort_scale=(0.2, 1.0),
                                payload=(0.0, 0.3))
    assert seen["ends"] > 0 and seen["active"] > 0 and seen["cost"] == 0


def test_a_stated_setting_reaches_every_reset_sub_env_of_the_batched_env():
    from dualarm_env.vector import make_vector_env

    vec = make_vector_env(2, robot="modular", mode="dynamic", physics="mujoco", control_delay=(0, 3),
                          effort_scale=(0.2, 1.0))
    vec.reset(seed=0, options={"model_draw": {"control_delay": 3, "effort_scale": 0.2}})
    assert vec.model_draws == [Draw(3, 0.2, 0.0)] * 2 and vec.sub_envs.delay.delay.tolist() == [3, 3]
    np.testing.assert_allclose(vec.engine.kernel_pack[2], np.tile(0.2 * vec.engine._efforts * 0.002, (2, 1)))
    with pytest.raises(ValueError, match="declared"):
        vec.reset(options={"model_draw": {"control_delay": 5}})
    with pytest.raises(ValueError, match="options takes"):
        vec.reset(options={"model": {}})
    vec.close()


def test_draw_is_nominal_by_default():
    assert Draw() == ModelErrors().worst == ModelErrors.of().draw(np.random.default_rng(0))
