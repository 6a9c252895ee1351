"""train/vec_env.py: SB3 on the batched vector env gives the transitions of SB3 on a SyncVectorEnv of single
envs (``--vec-env dummy``), the same training transforms on both."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO, SAC

from dualarm_env.vector import make_vector_env
from train.core import run
from train.run_folder import RunFolder
from train.vec_env import TrainingVecEnv, sub_info


def _train_both(tmp_path, **config):
    """Train with --vec-env batched and dummy from the same seed: (monitor rows without their clock, policy
    parameters, results) of each."""
    out = {}
    for vec_env in ("batched", "dummy"):
        results = run({"seed": 1, "n_envs": 3, "eval_freq": 0, "eval_episodes": 1, "checkpoint_freq": 0,
                       "progress_bar": False, **config, "vec_env": vec_env, "log_dir": str(tmp_path / vec_env)})
        folder = RunFolder(results["run_dir"])
        rows = [[line.split(",")[:2] + line.split(",")[3:] for line in path.read_text().splitlines()[2:]]
                for path in folder.monitor_files()]
        model = (SAC if config["algo"] == "sac" else PPO).load(folder.model)
        params = torch.cat([p.flatten() for p in model.policy.parameters()]).detach().numpy()
        out[vec_env] = rows, params, results
    return out


@pytest.mark.parametrize("config", [
    {"env": "dualarm/Modular-v1", "algo": "ppo", "shield": "rnn", "timesteps": 800, "residual": True,
     "residual_scale": 0.5, "action_penalty": 0.1, "hyperparams": {"n_steps": 128, "batch_size": 128}},
    {"env": "dualarm/Baxter-v1", "algo": "sac", "shield": "none", "timesteps": 300, "constraint": "penalty",
     "max_tracking_error": 0.05, "env_kwargs": {"terminate_on_violation": False},
     "hyperparams": {"learning_starts": 100}},
    {"env": "dualarm/Modular-v0", "algo": "ppo", "shield": "rnn", "timesteps": 700, "env_kwargs": {"mode": "dynamic"},
     "hyperparams": {"n_steps": 128, "batch_size": 64}},
], ids=["ppo-shielded-residual", "sac-penalty-divergence", "ppo-dynamic-sync-vector"])
def test_batched_training_equals_the_dummy_vec_env_path(tmp_path, config):
    """Same Monitor CSVs (episode returns, lengths and safety columns), same trained weights, same counters:
    episodes ended by the env, by the time limit and by a wrapper (EndOnDivergence) all reset alike."""
    out = _train_both(tmp_path, **config)
    (rows, params, results), (rows_ref, params_ref, results_ref) = out["batched"], out["dummy"]
    assert sum(map(len, rows_ref)) > 0
    assert rows == rows_ref
    np.testing.assert_array_equal(params, params_ref)
    for key in ("train_collisions", "train_joint_limit_violations", "final_eval_return", "timesteps"):
        assert results[key] == results_ref[key], key


def test_sub_info_gives_a_single_envs_types():
    vec = make_vector_env(2, robot="modular", shield="rnn", autoreset_mode=AutoresetMode.DISABLED)
    vec.reset(seed=0)
    _, _, _, _, info = vec.step(np.zeros((2, 8)))
    one = sub_info(info, 1)
    assert isinstance(one["cost"], float) and isinstance(one["shield_active"], bool)
    assert isinstance(one["violations"]["collision"]["substeps"], int) and one["termination_reason"] is None
    assert one["tracking_error"].shape == (2,) and not any(key.startswith("_") for key in one)
    vec.close()


def test_the_adapter_needs_autoreset_disabled():
    vec = make_vector_env(2, robot="modular")
    with pytest.raises(ValueError, match="DISABLED"):
        TrainingVecEnv(vec)
    vec.close()
