"""The Gymnasium contract and the safety semantics of every registered environment."""

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from frames import target_pixels
from gymnasium.utils.env_checker import check_env as gym_check_env

import dualarm_env
from dualarm_env import ENV_IDS, ENV_ROBOTS, DualArmEnv, get_robot
from dualarm_env.safety import KINDS

ROBOT_OF = ENV_ROBOTS


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


def checked_without_warnings(check, env, **kwargs):
    """Run an env checker; both report what they dislike as warnings (and raise on what breaks the API):
    every warning fails the test."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(env, **kwargs)
    assert not caught, [f"{w.category.__name__}: {w.message}" for w in caught]


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_gymnasium_check_env(env_id, mode):
    env = gym.make(env_id, mode=mode)
    checked_without_warnings(gym_check_env, env.unwrapped, skip_render_check=True)
    env.close()


def test_check_env_with_the_render_check(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    checked_without_warnings(gym_check_env, env.unwrapped, skip_render_check=False)
    env.close()


def test_sb3_check_env(env_id):
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(env_id)
    checked_without_warnings(check_env, env.unwrapped, warn=True)
    env.close()


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_seeded_reset_and_rollout_are_deterministic(env_id, mode):
    def rollout(seed):
        env = gym.make(env_id, mode=mode)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(123)
        trace = [obs]
        for _ in range(30):
            obs, reward, terminated, _, _ = env.step(rng.uniform(-0.3, 0.3, env.action_space.shape))
            trace.append(np.append(obs, reward))
            if terminated:
                break
        env.close()
        return trace

    a, b = rollout(7), rollout(7)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    c = rollout(8)
    assert not np.array_equal(a[0], c[0]), "different seeds should draw different tasks"


def test_reset_twice_in_one_env_is_identical_after_steps(env_id):
    env = gym.make(env_id, mode="dynamic")
    first, _ = env.reset(seed=3)
    for _ in range(10):
        env.step(env.action_space.sample())
    again, _ = env.reset(seed=3)
    np.testing.assert_array_equal(first, again)
    env.close()


def test_thousand_random_steps(env_id):
    env = gym.make(env_id)
    env.action_space.seed(0)
    env.reset(seed=0)
    reasons = set()
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert np.isfinite(reward) and -1.0 <= reward <= 1.0
        assert info["cost"] == sum(info[f"cost_{kind}"] for kind in KINDS)
        assert info["cost"] == 0 or terminated
        assert info["tracking_error"].shape == (2,)
        if terminated or truncated:
            reasons.add(info["termination_reason"])
            env.reset()
    assert reasons <= {None, *KINDS}
    assert env.unwrapped.whole_body or "body_collision" not in reasons
    env.close()


def _drive(env, qdot, steps=400):
    """Step with a constant joint-velocity command (rad/s) until the episode ends."""
    action = np.asarray(qdot) / env.unwrapped.qdot_max
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return terminated, info
    return False, info


def test_driven_collision_terminates(env_id):
    env = gym.make(env_id, task=list(get_robot(ROBOT_OF[env_id]).scenarios)[-1])
    env.reset(seed=0)
    n1 = env.unwrapped.kinematics.dofs[0]
    # steer both end effectors toward each other with the Jacobian pseudo-inverse
    for _ in range(400):
        u = env.unwrapped
        state = u.kinematics.state(u.q)
        gap = state.ee[1] - state.ee[0]
        v1 = np.linalg.pinv(state.arms[0].ee_jacobian) @ (gap)
        v2 = np.linalg.pinv(state.arms[1].ee_jacobian) @ (-gap)
        qdot = np.clip(np.concatenate([v1, v2]) * 2.0, -u.qdot_max, u.qdot_max)
        qdot = np.clip(qdot, (u.q_lower + 0.05 - u.q) / u.control_dt, (u.q_upper - 0.05 - u.q) / u.control_dt)
        _, _, terminated, _, info = env.step(qdot / u.qdot_max)
        if terminated:
            break
    assert terminated and info["termination_reason"] == "collision"
    assert info["cost_collision"] == 1.0 and info["cost"] == 1.0
    assert info["min_distance"] < 2 * u.robot.envelope_radius + 1e-9 or u.sim.arms_in_contact()
    assert n1 == u.robot.n // 2
    env.close()


def test_driven_joint_limit_terminates(env_id):
    env = gym.make(env_id, task=list(get_robot(ROBOT_OF[env_id]).scenarios)[-1])
    env.reset(seed=0)
    u = env.unwrapped
    qdot = np.zeros(u.robot.n)
    qdot[u.kinematics.dofs[0] - 1] = u.qdot_max[0]  # last joint of arm 1: moves no other link
    terminated, info = _drive(env, qdot)
    assert terminated and info["termination_reason"] == "joint_limit"
    assert info["cost_joint_limit"] == 1.0 and info["cost_collision"] == 0.0
    assert u.q[u.kinematics.dofs[0] - 1] > u.q_upper[u.kinematics.dofs[0] - 1]
    env.close()


def test_two_envs_do_not_disturb_each_other(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    ref = gym.make(env_id)
    obs_a, _ = a.reset(seed=1)
    b.reset(seed=2)
    obs_ref, _ = ref.reset(seed=1)
    np.testing.assert_array_equal(obs_a, obs_ref)
    action = np.full(a.action_space.shape, 0.2, dtype=np.float32)
    for _ in range(5):
        obs_a, *_ = a.step(action)
        b.step(-action)
        obs_ref, *_ = ref.step(action)
    np.testing.assert_array_equal(obs_a, obs_ref)
    for env in (a, b, ref):
        env.close()


def test_close_twice(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    client = env.unwrapped.sim.client
    env.close()
    assert not client.isConnected()  # the PyBullet server is gone
    env.close()  # and a second close is a no-op, not an error
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)


def test_rgb_array_frame_shape(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0, "the frame should show something"
    env.close()


@pytest.mark.parametrize("env_id", [env_id for env_id in ENV_IDS if env_id.endswith("-v0")])  # a -v1 id
# differs in its random task only (~9 s per id here; tests/test_registration.py makes the v1 ids' vec envs)
def test_make_vec_and_sb3_vec_envs(env_id):
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", terminate_on_violation=False)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2,) + gym.spec(env_id).make().observation_space.shape
    # env 0 runs into a limit while env 1 stands still: their infos must stack (no None beside an int)
    actions = np.zeros((2,) + vec.single_action_space.shape, dtype=np.float32)
    actions[0] = 1.0
    for _ in range(40):
        _, _, _, _, info = vec.step(actions)
        if info["violations"]["joint_limit"]["substeps"][0] > 0:
            break
    first = info["violations"]["joint_limit"]["first_substep"]
    assert first[0] >= 0 and first[1] == -1 and info["violations"]["joint_limit"]["substeps"][1] == 0
    vec.close()

    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    for cls in (DummyVecEnv, SubprocVecEnv):
        # worker processes start fresh: the "module:" prefix makes gym.make import dualarm_env there
        venv = make_vec_env(f"dualarm_env:{env_id}", n_envs=2, seed=0, vec_env_cls=cls)
        obs = venv.reset()
        assert obs.shape[0] == 2
        venv.step(np.zeros((2,) + venv.action_space.shape, dtype=np.float32))
        venv.close()


def test_paper_scenarios_start_as_the_paper_says():
    modular = gym.make("dualarm/Modular-v0", task="regulation")
    _, info = modular.reset()
    assert info["tracking_error"][0] < 0.005  # arm 1 starts 4 mm from x_1d(0) = (0.45, 1.0)
    assert info["tracking_error"][1] == 0.0  # arm 2 holds its initial position
    baxter = gym.make("dualarm/Baxter-v0", task="circles_right_first")  # the previous reading
    _, info = baxter.reset()
    np.testing.assert_allclose(info["tracking_error"], [0.1001, 0.0484], atol=1e-3)
    assert info["min_distance"] >= 0.2
    baxter.close()
    baxter = gym.make("dualarm/Baxter-v0", task="circles")  # the paper's reading, a start on a long branch
    _, info = baxter.reset()
    np.testing.assert_allclose(info["tracking_error"], [0.24, 0.24], atol=0.01)
    assert info["min_distance"] >= 0.2
    modular.close()
    baxter.close()


def test_bad_actions_raise(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(n + 1))
    bad = np.zeros(n)
    bad[0] = np.nan
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(bad)
    env.close()


def test_second_gui_raises_clear_error(monkeypatch):
    from dualarm_env import env, sim

    monkeypatch.setattr(env, "has_display", lambda: True)  # as on a desktop
    monkeypatch.setattr(sim, "_gui_owner", object())
    with pytest.raises(RuntimeError, match="GUI is already open"):
        dualarm_env.DualArmEnv(robot="modular", render_mode="human")


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"robot": "puma"}, ValueError, "robot must be one of"),
        ({"task": "juggling"}, ValueError, "task must be one of"),
        ({"task": "circles"}, ValueError, "task must be one of"),
        ({"mode": "teleport"}, ValueError, "mode must be one of"),
        ({"control_dt": 0.0}, ValueError, "control_dt must be in"),
        ({"control_dt": "0.04"}, TypeError, "control_dt must be a number"),
        ({"control_dt": True}, TypeError, "control_dt must be a number"),
        ({"control_dt": 1e6}, ValueError, "control_dt must be in"),
        ({"control_dt": 0.5, "physics_dt": 1e-5}, ValueError, "substeps"),
        ({"physics_dt": float("nan")}, ValueError, "physics_dt must be"),
        ({"control_dt": 0.005, "physics_dt": 0.002}, ValueError, "whole multiple"),
        ({"render_mode": "ascii"}, ValueError, "render_mode must be"),
        ({"width": -3}, ValueError, "width must be a positive int"),
        ({"width": 100000}, ValueError, "width must be a positive int"),
        ({"height": 2.5}, TypeError, "height must be an int"),
        ({"shield": "magic"}, ValueError, "shield must be"),
        ({"shield": 3}, ValueError, "shield must be"),
        ({"reward_scale": "a"}, TypeError, "reward_scale must be a number"),
        ({"reward_scale": -1}, ValueError, "reward_scale must be"),
        ({"action_rate_weight": -5}, ValueError, "action_rate_weight must be"),
        ({"action_rate_weight": float("nan")}, ValueError, "action_rate_weight must be"),
        ({"terminate_on_violation": "no"}, TypeError, "terminate_on_violation must be True or False"),
        ({"gravity_compensation": 1}, TypeError, "gravity_compensation must be True or False"),
        ({"camera": {"yaw": "x"}}, TypeError, r"camera\['yaw'\] must be a number"),
        ({"camera": {"target": (0, 0)}}, ValueError, r"camera\['target'\] must be 3 numbers"),
        ({"camera": {"foo": 1}}, ValueError, "camera keys must be among"),
        ({"camera": {"distance": -1}}, ValueError, r"camera\['distance'\] must be"),
        ({"camera": {"fov": 0}}, ValueError, r"camera\['fov'\] must be"),
        ({"camera": "front"}, TypeError, "camera must be a dict"),
    ],
)
def test_bad_constructor_arguments_raise_clear_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        DualArmEnv(**{"robot": "modular", **kwargs})


def test_human_render_without_a_display_raises_before_pybullet(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="needs a display"):
        DualArmEnv(robot="modular", render_mode="human")


def test_copies_and_pickles_refuse_clearly():
    env = gym.make("dualarm/Modular-v0")
    env.reset(seed=0)
    with pytest.raises(TypeError, match="cannot be copied"):
        copy.deepcopy(env.unwrapped)
    with pytest.raises(TypeError, match="cannot be pickled"):
        pickle.dumps(env.unwrapped)
    obs, *_ = env.step(np.zeros(env.action_space.shape))  # the original still works
    assert np.all(np.isfinite(obs))
    env.close()


def test_closed_env_and_step_before_reset_raise_clearly():
    env = DualArmEnv(robot="modular")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(env.action_space.shape))
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros(env.action_space.shape))
    with pytest.raises(RuntimeError, match="closed"):
        env.reset(seed=0)
    env.close()


def test_frames_show_the_targets():
    env = gym.make("dualarm/Modular-v0", task="tracking", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    arm1, arm2 = target_pixels(env.render())
    assert arm1 > 3 and arm2 > 3, "both target markers should be in view"
    # each colour is its own arm's: with the other arm's target far out of view, only its colour is drawn
    u = env.unwrapped
    for arm in (0, 1):
        targets = np.array(u.target()[0], dtype=float)
        targets[1 - arm] += 50.0
        shown = target_pixels(u.engine.render(0, u.q, u.qdot, 160, 120, u.camera, targets))
        assert shown[arm] > 3 and shown[1 - arm] == 0, (arm, shown)
    env.unwrapped.reference = None  # no references: no markers (they were drawn in the frame before)
    assert target_pixels(env.render()) == (0, 0)
    env.close()


def test_the_sim_counts_its_physics_steps_and_their_time():
    """Dynamic mode: one PyBullet physics step per substep, counted with its time (the benchmarks read it);
    kinematic mode steps no physics."""
    for mode, steps in (("dynamic", 3 * 20), ("kinematic", 0)):
        env = DualArmEnv("modular", mode=mode)
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.zeros(8))
        assert env.sim.physics_steps == steps and (env.sim.physics_seconds > 0) == (steps > 0)
        env.close()
