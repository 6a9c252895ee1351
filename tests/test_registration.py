"""The v1 ids: v0's random circles drawn until both stay REACH_MARGIN inside their arm's reach for the whole
circle; everything else as v0 (which stays registered, unchanged)."""

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env import ENV_IDS, ENV_ROBOTS, TRACK_IDS, get_robot, register_robot, robot_of
from dualarm_env.tasks import REACH_MARGIN
from planners import ExpertPolicy

V1 = ("dualarm/Modular-v1", "dualarm/Baxter-v1")
EVAL_SEEDS = range(100_000, 100_050)
FINAL_STEPS = 25  # the final second at 25 Hz
ANGLES = np.linspace(0.0, 2 * np.pi, 721)  # every half degree of the whole circle, not only the episode's arc


def circle_distances(env) -> np.ndarray:
    """(2, len(ANGLES)): each arm's distance from its shoulder (task space) at points all round its circle."""
    base = env.unwrapped
    axes = list(base.robot.task_axes)
    out = []
    for arm, chain in zip(base.reference.arms, base.robot.kinematics.arms):
        shoulder, _ = chain.reach()
        points = arm.centre + np.outer(np.cos(ANGLES), arm.a) + np.outer(np.sin(ANGLES), arm.b)
        out.append(np.linalg.norm(points - shoulder[axes], axis=1))
    return np.array(out)


@pytest.mark.parametrize("env_id", V1)
def test_500_tasks_of_each_v1_id_stay_inside_the_reach_with_the_margin(env_id):
    """250 training and 250 evaluation tasks; the bound is ArmChain.reach's radius minus REACH_MARGIN."""
    bounds = np.array([chain.reach()[1] for chain in robot_of(env_id).kinematics.arms])
    worst = []
    for split, seeds in (("train", range(250)), ("eval", range(100_000, 100_250))):
        env = gym.make(env_id, task_split=split)
        for seed in seeds:
            env.reset(seed=seed)
            d = circle_distances(env)
            assert np.all(d <= (bounds - REACH_MARGIN)[:, None] + 1e-9), (split, seed, bounds[:, None] - d)
            worst.append(np.min(bounds[:, None] - d))
        env.close()
    assert len(worst) == 500 and min(worst) >= REACH_MARGIN - 1e-9


def test_v0_still_draws_tasks_beyond_the_reach_and_v1_none():
    """The contrast v1 fixes (reach_excess: how far a task's targets leave the reach over the episode)."""
    from evaluate.agents import reach_excess

    v0 = np.array(reach_excess("dualarm/Modular-v0", EVAL_SEEDS))
    v1 = np.array(reach_excess("dualarm/Modular-v1", EVAL_SEEDS))
    assert (v0 > 0).sum() >= 10 and np.all(v1 == 0)


@pytest.mark.parametrize("v0, v1", [("dualarm/Modular-v0", "dualarm/Modular-v1"), ("dualarm/Baxter-v0", "dualarm/Baxter-v1")])
def test_v1_is_v0_but_for_the_random_task_and_the_whole_body(v0, v1):
    """Same robot, spaces, limits, reward and episode length; the task is v0's conditioned on the reach and on
    a whole-body-safe start, so a seed whose first v0 draw fits has the very same task in v1, and a scenario
    is the same in both."""
    a, b = gym.make(v0), gym.make(v1)
    assert b.spec.kwargs == {**a.spec.kwargs, "task": "random_within_reach", "whole_body": True}
    assert not a.unwrapped.whole_body and b.unwrapped.whole_body
    assert a.unwrapped.task_name == "random" and b.unwrapped.task_name == "random_within_reach"
    assert robot_of(v0) is robot_of(v1) and a.spec.max_episode_steps == b.spec.max_episode_steps
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    same = 0
    for seed in range(40):
        a.reset(seed=seed)
        b.reset(seed=seed)
        if np.array_equal(a.unwrapped.q, b.unwrapped.q):
            same += 1
            np.testing.assert_array_equal(a.unwrapped.target()[0], b.unwrapped.target()[0])
    assert same >= 1
    scenario = next(iter(robot_of(v0).scenarios))
    a, b = gym.make(v0, task=scenario), gym.make(v1, task=scenario)
    a.reset(seed=0)
    b.reset(seed=0)
    np.testing.assert_array_equal(a.unwrapped.q, b.unwrapped.q)


def _rnn_final_errors(seeds) -> np.ndarray:
    """The RNN planner (ExpertPolicy, as python -m evaluate agents rolls it out) on Modular-v1's evaluation
    tasks: per task, the largest error of either arm over the final second (NaN if the episode ended early)."""
    env = gym.make("dualarm/Modular-v1", task_split="eval")
    policy = ExpertPolicy(env, planner="rnn")
    out = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset()
        errors, terminated, truncated = [], False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
            errors.append(info["tracking_error"])
        out.append(np.nan if terminated else float(np.max(errors[-FINAL_STEPS:])))
    env.close()
    return np.array(out)


def test_the_rnn_planner_tracks_modular_v1s_evaluation_tasks():
    """At least 48 of the 50 evaluation tasks (reset seeds 100000-100049, task_split="eval") to < 5 mm over
    the final second, both arms (measured: 50 of 50; ~8 s). On v0's evaluation tasks it is 36 of 50."""
    final = _rnn_final_errors(EVAL_SEEDS)
    assert np.sum(final < 0.005) >= 48, np.round(final * 1e3, 1)


def test_v1_ids_make_vector_envs_with_their_task():
    from stable_baselines3.common.env_util import make_vec_env

    vec = gym.make_vec("dualarm/Modular-v1", num_envs=2, vectorization_mode="sync")
    vec.reset(seed=0)
    assert [env.unwrapped.task_name for env in vec.envs] == ["random_within_reach"] * 2
    vec.close()
    venv = make_vec_env("dualarm_env:dualarm/Baxter-v1", n_envs=2, seed=0)
    venv.reset()
    assert venv.get_attr("task_name") == ["random_within_reach"] * 2
    venv.close()


def test_register_robot_checks_the_ids_env_kwargs():
    modular = get_robot("modular")
    with pytest.raises(TypeError, match="env_kwargs must be a dict"):
        register_robot(modular, env_id="dualarm/Modular-v1", env_kwargs=[("task", "random")])
    with pytest.raises(ValueError, match="must not name the robot"):
        register_robot(modular, env_id="dualarm/Modular-v1", env_kwargs={"robot": "baxter"})
    with pytest.raises(ValueError, match="need an env_id"):
        register_robot(modular, env_kwargs={"task": "random"})
    assert gym.spec("dualarm/Modular-v1").kwargs["task"] == "random_within_reach"  # nothing was changed


def test_the_readme_lists_every_id():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## Environments", 1)[1].split("\n## ", 1)[0]
    assert set(re.findall(r"^\| `(dualarm/[^`]+)` \|", section, flags=re.MULTILINE)) == set(ENV_IDS + TRACK_IDS)


@pytest.mark.parametrize("page", ["README.md", "docs/environments.md"])
def test_the_id_tables_give_each_ids_tasks_default_and_observation_size(page):
    """Each row of the page's id table: its default task is the id's, a robot's own id lists exactly the
    tasks it accepts (a track lists its default only), and its obs dim is the env's."""
    text = (Path(__file__).resolve().parents[1] / page).read_text()
    rows = re.findall(r"^\| `(dualarm/[^`]+)` \|(.*)\|$", text, flags=re.MULTILINE)
    assert {env_id for env_id, _ in rows} == set(ENV_IDS + TRACK_IDS), page
    for env_id, rest in rows:
        cells = [c.strip() for c in rest.split("|")]
        tasks, obs_dim = re.findall(r"`([a-z_]+)`", cells[-3]), int(cells[-1].split()[0])
        default = re.search(r"`([a-z_]+)` \(default\)", cells[-3]).group(1)
        env = gym.make(env_id)
        assert default == env.unwrapped.task_name, (page, env_id)
        if env_id in ENV_IDS:
            with pytest.raises(ValueError, match="task must be one of") as allowed:
                gym.make(env_id, task="no such task")
            assert set(tasks) == set(re.search(r"one of \((.*?)\)", str(allowed.value)).group(1)
                                     .replace("'", "").replace(" ", "").split(",")), (page, env_id)
        assert env.observation_space.shape == (obs_dim,), (page, env_id)
        env.close()


def test_env_ids_are_registered():
    assert set(ENV_IDS + TRACK_IDS) <= set(gym.registry)
    assert set(ENV_IDS + TRACK_IDS) <= ENV_ROBOTS.keys()
    assert not set(ENV_IDS) & set(TRACK_IDS)


def test_a_track_is_its_base_id_with_its_own_defaults():
    from dualarm_env.robots.registry import register_variant
    from dualarm_env.tracks import TRACKS

    for track, (base, kwargs) in TRACKS.items():
        assert gym.spec(track).kwargs == {**gym.spec(base).kwargs, **kwargs}
        assert gym.spec(track).max_episode_steps == gym.spec(base).max_episode_steps
        assert robot_of(track) is robot_of(base)
    with pytest.raises(ValueError, match="base_id must be one of"):
        register_variant("dualarm/Nothing-v1", "dualarm/Nothing-v0", {})


def test_make_without_explicit_import():
    import subprocess
    import sys

    code = "import gymnasium as gym; env = gym.make('dualarm_env:dualarm/Modular-v0'); env.reset(seed=0); env.close()"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
