"""dualarm_env/tasks.py: the reward's formula, and held-out evaluation tasks: ``task_split="train"`` (v0's draws, unchanged) and ``"eval"`` (a stream keyed by
the split) never share a task, whatever the seed; training (resumed or not, its evaluations, BC) draws
training tasks only, ``python -m evaluate agents`` evaluation tasks only."""

import gymnasium as gym
import numpy as np
import pytest

from dualarm_env import ENV_IDS, DualArmEnv
from dualarm_env.tasks import task_generator

MODULAR = "dualarm/Modular-v0"


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param
EVAL_SEEDS = range(100_000, 100_050)  # docs/results/rl_benchmark.json's evaluation_seeds


def task_of(env) -> np.ndarray:
    """The task an env drew at its last reset: the start q0 and each arm's circle (centre, a, b, omega)."""
    base = env.unwrapped
    return np.concatenate([base.q, *[np.concatenate([arm.centre, arm.a, arm.b, [arm.omega]])
                                     for arm in base.reference.arms]])


def tasks(env_id, split, seeds, continued=0) -> np.ndarray:
    """The tasks of reset(seed=s) for each seed, each followed by ``continued`` unseeded resets."""
    env = gym.make(env_id, task_split=split)
    out = []
    for seed in seeds:
        env.reset(seed=int(seed))
        out.append(task_of(env))
        for _ in range(continued):
            env.reset()
            out.append(task_of(env))
    env.close()
    return np.array(out)


def shared(a, b) -> int:
    """How many tasks of ``a`` equal (to 1e-9) a task of ``b``."""
    return int(sum(np.any(np.all(np.abs(b - row) < 1e-9, axis=1)) for row in a))


EVAL_TASKS = {}


def eval_tasks(env_id=MODULAR):
    if env_id not in EVAL_TASKS:
        EVAL_TASKS[env_id] = tasks(env_id, "eval", EVAL_SEEDS)
    return EVAL_TASKS[env_id]


@pytest.mark.parametrize("env_id, n_seeds", [("dualarm/Modular-v0", 300), ("dualarm/Baxter-v0", 100),
                                             ("dualarm/Modular-v1", 50)])
def test_the_two_splits_never_share_a_task_and_each_seed_and_split_gives_one_task(env_id, n_seeds):
    """Training seeds 0 to n_seeds - 1 and the evaluation seeds themselves (each seeded reset and the two
    resets that continue its stream) against the evaluation tasks of the same seeds (continued too)."""
    seeds = [*range(n_seeds), *EVAL_SEEDS]
    train = tasks(env_id, "train", seeds, continued=2)
    held_out = tasks(env_id, "eval", seeds, continued=2)
    assert shared(train, held_out) == 0
    assert len(np.unique(np.round(held_out, 9), axis=0)) == len(held_out)  # and no two evaluation draws agree
    np.testing.assert_array_equal(tasks(env_id, "eval", seeds, continued=2), held_out)
    np.testing.assert_array_equal(tasks(env_id, "train", seeds, continued=2), train)


def test_no_integer_seed_reaches_the_evaluation_stream():
    """SeedSequence(s, spawn_key=(k,)) is SeedSequence(s + k * 2**128) (the same words): with the key alone a
    huge training seed would draw evaluation task s. The key's trailing 0 word is no integer's."""
    from dualarm_env.tasks import EVAL_SPAWN_KEY

    for seed in (0, 100_000, 2**40 + 3):
        collider = seed + (EVAL_SPAWN_KEY[0] << 128)  # its words: the seed's padded to 4, then the key
        assert np.all(np.random.SeedSequence(seed, spawn_key=EVAL_SPAWN_KEY[:1]).generate_state(4)
                      == np.random.SeedSequence(collider).generate_state(4))  # the collision the 0 avoids
        eval_env = gym.make(MODULAR, task_split="eval")
        eval_env.reset(seed=seed)
        train_env = gym.make(MODULAR)
        train_env.reset(seed=collider)
        assert shared(task_of(train_env)[None], task_of(eval_env)[None]) == 0


def test_train_draws_the_tasks_v0_drew_before_the_split():
    """The committed training runs were made on these tasks: np_random itself, unchanged (values from the
    code before task_split existed)."""
    env = gym.make(MODULAR)  # the default split
    assert env.unwrapped.task_split == "train"
    env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.q[:3], [1.6534230445145488, -0.6847480759635896, -0.8449173088429626],
                               rtol=1e-13)
    env.reset()  # the stream continued
    np.testing.assert_allclose(env.unwrapped.q[:3], [1.3052099847113658, -0.4041616853127576, -0.4205661174963238],
                               rtol=1e-13)
    env.reset(seed=100_035)  # the benchmark's task 35: arm 1's target leaves the reach
    assert env.unwrapped.reference.arms[0].omega == pytest.approx(0.42614413289104225, rel=1e-13)


def test_the_eval_stream_is_keyed_by_the_seed_and_continued_by_unseeded_resets():
    env = gym.make(MODULAR, task_split="eval")
    env.reset(seed=5)
    first = task_of(env)
    env.reset()
    second = task_of(env)
    env.reset(seed=5)
    np.testing.assert_array_equal(task_of(env), first)  # a seeded reset starts the stream again
    env.reset()
    np.testing.assert_array_equal(task_of(env), second)
    assert not np.allclose(first, second)
    unseeded = gym.make(MODULAR, task_split="eval")
    unseeded.reset()  # no seed ever: a random stream, still keyed by the split
    assert np.all(np.isfinite(task_of(unseeded)))
    rng = np.random.default_rng(3)
    assert task_generator(rng, "train") is rng
    child = task_generator(np.random.Generator(np.random.MT19937(3)), "eval")  # no SeedSequence: drawn from it
    assert isinstance(child, np.random.Generator)


@pytest.mark.parametrize("value", ["test", "Eval", None, 1])
def test_a_bad_task_split_names_the_argument_and_the_allowed_values(value):
    with pytest.raises(ValueError, match=r"task_split must be one of \('train', 'eval'\)"):
        DualArmEnv(task_split=value)
    with pytest.raises(ValueError, match="task_split"):
        task_generator(np.random.default_rng(0), value)


def test_evaluate_agents_rolls_out_and_measures_the_evaluation_tasks():
    """Every run and planner row goes through evaluate_one, and reach_excess reads the same tasks."""
    from evaluate.agents import evaluate_one, reach_excess

    drawn = []

    class Still:  # holds the arms still: the rollout's first task is what matters
        def __init__(self, env):
            self.env = env

        def reset(self):
            drawn.append((self.env.unwrapped.task_split, task_of(self.env)))

        def predict(self, obs, deterministic=True):
            return np.zeros(self.env.action_space.shape, dtype=np.float32), None

    evaluate_one(MODULAR, "none", Still, [100_000, 100_035])
    assert [split for split, _ in drawn] == ["eval", "eval"]
    np.testing.assert_array_equal([task for _, task in drawn], eval_tasks()[[0, 35]])
    seeds = list(EVAL_SEEDS[:10])
    held_out = reach_excess(MODULAR, seeds)
    assert held_out == reach_excess(MODULAR, seeds, task_split="eval") != reach_excess(MODULAR, seeds, task_split="train")
    assert reach_excess(MODULAR, [100_035], task_split="train")[0] > 0.05  # the committed benchmark's task 35


def test_training_refuses_the_evaluation_split_and_records_its_own(tmp_path):
    from train.config import command_of
    from train.core import resolve_config

    cfg = resolve_config({"log_dir": str(tmp_path)})
    assert cfg["env_kwargs"]["task_split"] == "train"
    assert "task_split" not in command_of(cfg)  # the default: the command lines stay as they were
    with pytest.raises(ValueError, match="task_split must be 'train'"):
        resolve_config({"log_dir": str(tmp_path), "env_kwargs": {"task_split": "eval"}})


def test_bc_collects_its_expert_data_on_training_tasks(monkeypatch):
    from train.bc import collect_expert

    drawn = record_resets(monkeypatch)
    collect_expert(MODULAR, 260, seed=100_000)  # even on an evaluation seed: a training task
    assert {split for split, _, _ in drawn} == {"train"} and len(drawn) == 2
    assert shared(np.array([task for _, _, task in drawn]), eval_tasks()) == 0


def record_resets(monkeypatch) -> list:
    """Every DualArmEnv reset from now on, and every reset of a sub-env of the batched vector env, as
    (task_split, seed, task)."""
    from dualarm_env.vector import DualArmVectorEnv

    drawn = []
    reset, reset_envs = DualArmEnv.reset, DualArmVectorEnv._reset_envs

    def recording(self, *, seed=None, options=None):
        out = reset(self, seed=seed, options=options)
        drawn.append((self.task_split, seed, task_of(self)))
        return out

    def recording_sub_envs(self, mask, seeds, *chosen):
        reset_envs(self, mask, seeds, *chosen)
        r = self.references
        for i in np.flatnonzero(mask):
            task = np.concatenate([self.state.q[i], *[np.concatenate([r.centre[i, arm], r.a[i, arm], r.b[i, arm],
                                                                      r.omega[i, arm]]) for arm in range(2)]])
            drawn.append((self.template.task_split, seeds[i], task))

    monkeypatch.setattr(DualArmEnv, "reset", recording)
    monkeypatch.setattr(DualArmVectorEnv, "_reset_envs", recording_sub_envs)
    return drawn


def test_a_resumed_run_on_the_evaluation_seeds_still_trains_on_training_tasks(tmp_path, monkeypatch):
    """Seed 99744, checkpointed at 256 steps, killed at 384 and resumed: its envs are reseeded with seed +
    256 = 100000 and 100001 (the first evaluation seeds: before the split, their tasks were evaluation tasks
    0 and 1); every task any env of the run drew (training envs, the training-time evaluation, both chunks)
    is a training task and none is an evaluation task."""
    from train import run
    from train.callbacks import SafetyCallback

    config = {"env": "dualarm/Modular-v0", "algo": "ppo", "shield": "none", "n_envs": 2, "seed": 100_000 - 256, "log_dir": str(tmp_path),
              "eval_freq": 256, "eval_episodes": 1, "checkpoint_freq": 256, "progress_bar": False, "timesteps": 512,
              "env_kwargs": {"terminate_on_violation": False},
              "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 1}}
    drawn = record_resets(monkeypatch)
    count_episodes = SafetyCallback._on_step

    def killed_at_384(self):
        if self.num_timesteps >= 384:
            raise KeyboardInterrupt("the session ends")
        return count_episodes(self)

    monkeypatch.setattr(SafetyCallback, "_on_step", killed_at_384)
    with pytest.raises(KeyboardInterrupt):
        run(config)
    monkeypatch.setattr(SafetyCallback, "_on_step", count_episodes)
    killed = len(drawn)
    results = run({**config, "resume": True})
    assert results["timesteps"] == 512
    seeds = {seed for _, seed, _ in drawn[killed:]}
    assert {100_000, 100_001} <= seeds  # the resumed chunk's training envs got the evaluation seeds
    assert {split for split, _, _ in drawn} == {"train"}
    assert shared(np.array([task for _, _, task in drawn]), eval_tasks()) == 0
    import yaml

    stored = yaml.safe_load((tmp_path / "ppo" / "Modular-v0_none_s99744" / "config.yml").read_text())
    assert stored["env_kwargs"]["task_split"] == "train"


def test_reward_is_the_documented_formula(env_id):
    env = gym.make(env_id)
    u = env.unwrapped
    env.reset(seed=4)
    rng, last = np.random.default_rng(0), np.zeros(env.action_space.shape)
    for _ in range(30):
        action = rng.uniform(-0.5, 0.5, env.action_space.shape)
        _, reward, terminated, _, info = env.step(action)
        x_d, _ = u.reference(u.sim_time)
        errors = np.linalg.norm(x_d - u.kinematics.state(u.q).ee[:, list(u.robot.task_axes)], axis=1)
        expected = 1 - np.tanh(errors.sum() / 0.1) - 0.01 * np.mean((action - last) ** 2)
        assert reward == pytest.approx(expected, abs=1e-12)
        np.testing.assert_allclose(info["tracking_error"], errors, atol=1e-12)
        last = action
        if terminated:
            break
    env.close()
