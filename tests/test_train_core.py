"""train.core: train.run end to end with tiny budgets (PPO and SAC, shielded and not, BC): the run folder it writes,
resuming (after a kill, too) and bad configs."""

import csv
import json

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from train_runs import COST_COLUMNS, RUNS, run_dir


@pytest.mark.parametrize("algo, shield", list(RUNS))
def test_run_folder_contents(runs, algo, shield):
    d = run_dir(runs, algo, shield)
    for name in ("model.zip", "config.yml", "command.txt", "evaluations.npz", "safety.csv", "results.json",
                 "vecnormalize.pkl", "checkpoints/model_last.zip"):
        assert (d / name).exists(), name
    assert "python -m train" in (d / "command.txt").read_text()
    monitors = sorted((d / "monitor").glob("*.monitor.csv"))
    assert len(monitors) == int(RUNS[algo, shield][1])
    with open(monitors[0]) as f:
        assert f.readline().startswith("#")
        assert COST_COLUMNS <= set(csv.DictReader(f).fieldnames)
    with open(d / "safety.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"timesteps", "episodes", "total_collisions", "total_joint_limit_violations"} <= set(rows[0])
    results = json.loads((d / "results.json").read_text())
    assert results["timesteps"] >= 300 and int(rows[-1]["timesteps"]) == results["timesteps"]
    assert results["train_collisions"] == int(rows[-1]["total_collisions"])
    assert np.isfinite(results["final_eval_return"])
    assert results["provenance"]["commit"] and results["provenance"]["versions"]["stable-baselines3"]
    if algo == "sac":
        assert (d / "checkpoints" / "model_replay_buffer_last.pkl").exists()
    if "--pretrain" in RUNS[algo, shield]:
        assert results["bc"]["loss_after"] < results["bc"]["loss_before"]


@pytest.mark.parametrize("legacy", [False, True], ids=["with record", "checkpoint without record"])
def test_a_run_killed_after_its_checkpoint_resumes_without_counting_the_lost_steps_twice(tmp_path, monkeypatch,
                                                                                         legacy):
    """Two envs, killed at 1024 steps, checkpointed at 768: the resumed run drops the episodes (1000) and
    the evaluation (1024) the killed chunk logged after 768, so its logs read as one uninterrupted run; its
    wall-clock adds the chunk's time up to the checkpoint (from the Monitor's clock for an older one)."""
    from train import run
    from train.callbacks import SafetyCallback

    config = {"env": "dualarm/Modular-v0", "algo": "ppo", "shield": "none", "n_envs": 2, "log_dir": str(tmp_path),
              "eval_freq": 512, "eval_episodes": 1, "checkpoint_freq": 768, "progress_bar": False, "timesteps": 1536,
              "env_kwargs": {"terminate_on_violation": False},  # every episode 250 steps long
              "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 1}}
    def killed_at_1024(self):
        if self.num_timesteps >= 1024:
            raise KeyboardInterrupt("the session ends")

    monkeypatch.setattr(SafetyCallback, "_on_rollout_end", killed_at_1024, raising=False)
    with pytest.raises(KeyboardInterrupt):
        run(config)
    monkeypatch.undo()
    d = tmp_path / "ppo" / "Modular-v0_none_s0"
    record = d / "checkpoints" / "model_progress_last.json"
    progress = json.loads(record.read_text())
    assert progress["timesteps"] == 768 and progress["wall_time"] > 0
    if legacy:
        record.unlink()
        clock = max(float(path.read_text().splitlines()[2].split(",")[2])  # each env's first episode
                    for path in (d / "monitor").glob("*.csv"))
    with open(d / "safety.csv") as f:
        assert [int(r["timesteps"]) for r in csv.DictReader(f)] == [500, 500, 1000, 1000]  # the killed chunk's
    assert list(np.load(d / "evaluations.npz")["timesteps"]) == [512, 1024]

    results = run({**config, "resume": True})
    with open(d / "safety.csv") as f:
        rows = list(csv.DictReader(f))
    steps = [int(r["timesteps"]) for r in rows]
    assert steps[:2] == [500, 500] and steps == sorted(steps) and steps[2] > 768 and steps[-1] == 1536
    lengths = [int(line.split(",")[1]) for path in sorted((d / "monitor").glob("*.csv"))
               for line in path.read_text().splitlines() if line[0].isdigit() or line[0] == "-"]
    assert len(lengths) == results["episodes"] == int(rows[-1]["episodes"]) == len(steps) - 1 == 4
    assert sum(lengths) <= results["timesteps"]  # no episode counted twice
    evaluations = list(np.load(d / "evaluations.npz")["timesteps"])
    assert evaluations == [512, 768 + 512, 1536]
    resumed_wall = (results["timesteps"] - 768) / results["fps"]
    earlier = results["wall_time"] - resumed_wall
    if legacy:  # the Monitor's clock at the last kept episodes (500 steps), under the checkpoint's time
        assert earlier == pytest.approx(clock, abs=0.05) and clock < progress["wall_time"]
    else:
        assert earlier == pytest.approx(progress["wall_time"], abs=0.05)


def test_episodes_finished_before_a_mid_rollout_checkpoint_are_kept(tmp_path, monkeypatch):
    """Checkpointed at 544, inside a rollout (192 steps each) whose episodes ended at 500, killed at 560
    before that rollout ends: the resumed run's safety.csv still has those episodes, as its Monitor does."""
    from train import run
    from train.callbacks import SafetyCallback

    config = {"env": "dualarm/Modular-v0", "algo": "ppo", "shield": "none", "n_envs": 2, "log_dir": str(tmp_path),
              "eval_freq": 0, "eval_episodes": 1, "checkpoint_freq": 544, "progress_bar": False, "timesteps": 1152,
              "env_kwargs": {"terminate_on_violation": False},
              "hyperparams": {"n_steps": 96, "batch_size": 64, "n_epochs": 1}}
    count_episodes = SafetyCallback._on_step

    def killed_at_560(self):
        if self.num_timesteps >= 560:
            raise KeyboardInterrupt("the session ends")
        return count_episodes(self)

    monkeypatch.setattr(SafetyCallback, "_on_step", killed_at_560)
    with pytest.raises(KeyboardInterrupt):
        run(config)
    monkeypatch.undo()
    results = run({**config, "resume": True})
    d = tmp_path / "ppo" / "Modular-v0_none_s0"
    with open(d / "safety.csv") as f:
        steps = [int(r["timesteps"]) for r in csv.DictReader(f)]
    assert steps[:2] == [500, 500] and steps[2] > 544
    assert results["episodes"] == sum(line[0].isdigit() for path in (d / "monitor").glob("*.csv")
                                      for line in path.read_text().splitlines())


def test_resume_continues_to_target(runs):
    from train import run

    d = run_dir(runs, "sac", "none")
    before = len(np.load(d / "evaluations.npz")["timesteps"])
    first = json.loads((d / "results.json").read_text())
    stored = yaml.safe_load((d / "config.yml").read_text())
    del stored["residual_scale"]  # a run that began before the key existed resumes with its default
    (d / "config.yml").write_text(yaml.safe_dump(stored, sort_keys=False))
    results = run({"env": "dualarm/Modular-v0", "algo": "sac", "shield": "none", "pretrain": "bc", "log_dir": str(runs),
                   "timesteps": 500, "resume": True, "progress_bar": False})
    assert 500 <= results["timesteps"] < 500 + 8  # SAC collects train_freq=8 steps at a time
    assert results["wall_time"] > first["wall_time"] > first["bc"]["wall_time"] > 0  # chunks add up, BC counted
    assert results["bc"] == first["bc"]
    assert yaml.safe_load((d / "config.yml").read_text())["residual_scale"] == 1.0
    assert len(np.load(d / "evaluations.npz")["timesteps"]) > before  # earlier evaluations kept
    assert len((d / "command.txt").read_text().splitlines()) == 2
    assert (d / "monitor" / "0.monitor.csv").read_text().count("#{") == 1  # appended, not rewritten
    with pytest.raises(FileExistsError, match="resume"):
        run({"env": "dualarm/Modular-v0", "algo": "sac", "shield": "none", "pretrain": "bc", "log_dir": str(runs),
             "timesteps": 500})


@pytest.mark.parametrize("key, value, allowed", [("env", "dualarm/Nope-v0", "dualarm/Modular-v0"),
                                                 ("algo", "dqn", "ppo"), ("shield", "cbf", "rnn")])
def test_bad_config_names_the_allowed_values(key, value, allowed):
    from train import resolve_config

    with pytest.raises(ValueError, match=allowed):
        resolve_config({key: value})


