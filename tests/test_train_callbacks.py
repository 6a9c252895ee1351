"""train.callbacks: the checkpoint that a kill mid-save cannot break."""


import pytest

pytest.importorskip("stable_baselines3")


def test_a_checkpoint_save_killed_midway_keeps_the_previous_checkpoint(tmp_path):
    """Saves go to partial files renamed over the checkpoint when whole: a save that dies while writing
    the model leaves the previous model_last.zip loadable and no partial file in its place."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from train.callbacks import LastCheckpoint

    model = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=64, device="cpu")
    callback = LastCheckpoint(save_freq=1, save_path=str(tmp_path), name_prefix="model")
    callback.save_now(model)
    checkpoint = tmp_path / "model_last.zip"
    assert checkpoint.is_file() and not list(tmp_path.glob("*partial*"))
    before = checkpoint.read_bytes()

    def dies_while_writing(path, *args, **kwargs):
        with open(path, "wb") as f:
            f.write(b"PK\x03\x04 truncated")
        raise KeyboardInterrupt("killed mid-save")

    model.save = dies_while_writing
    with pytest.raises(KeyboardInterrupt):
        callback.save_now(model)
    assert checkpoint.read_bytes() == before
    PPO.load(checkpoint, device="cpu")




def test_safety_counts_every_violation_kind_and_continues_an_older_file(tmp_path):
    """A body or obstacle collision in training is counted as collisions are (safety.csv, the totals, the
    violation curve); a safety.csv made before those kinds existed is continued with its columns at 0."""
    import csv
    from types import SimpleNamespace

    from dualarm_env.safety import KINDS
    from train.callbacks import SafetyCallback
    from train.run_folder import SAFETY_COLUMNS, RunFolder

    path = tmp_path / "safety.csv"
    old = ("timesteps", "episodes", "total_collisions", "total_joint_limit_violations", "total_shield_interventions")
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([old, (100, 2, 1, 0, 5)])
    callback = SafetyCallback(path)
    callback.model = SimpleNamespace(logger=SimpleNamespace(record_mean=lambda *a: None, record=lambda *a: None))
    callback.num_timesteps = 250
    episode = {"episode": {}, "ep_collisions": 0, "ep_joint_limit_violations": 0, "ep_body_collisions": 3,
               "ep_obstacle_collisions": 1, "ep_shield_interventions": 0, "ep_shield_correction": 0.0}
    callback.locals = {"infos": [episode, {"not": "finished"}]}
    callback._on_step()
    totals = callback.totals()
    assert totals["train_body_collisions"] == 3 and totals["train_obstacle_collisions"] == 1
    assert totals["train_collisions"] == 1 and totals["episodes"] == 3
    with open(path) as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == SAFETY_COLUMNS and len(SAFETY_COLUMNS) == 3 + len(KINDS)
    assert [int(float(v)) for v in rows[1]] == [100, 2, 1, 0, 0, 0, 5]
    folder = RunFolder(tmp_path)
    folder.safety_file = path
    steps, violations = folder.violation_curve()
    assert list(steps) == [100, 250] and list(violations) == [1, 5]
