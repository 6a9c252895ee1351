"""evaluate/agents/export.py and the committed policies: each group's median run picked right, its model
slimmed to the actor without changing one action, and every policy under docs/results/policies/ giving
the returns its record in the grid file holds."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from train_runs import run_dir

from evaluate.agents import TrainedRun
from evaluate.agents.export import median_runs, retrain_command, slim_model

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / "docs" / "results" / "policies"
GRIDS = ROOT / "docs" / "results" / "grids"


def _record(group, seed, value, env="dualarm/Modular-v1"):
    return {"env": env, "group": group, "seed": seed, "eval_return": value, "eval_returns": [value]}


def test_the_median_run_is_the_lower_middle_one_per_group_ties_by_seed():
    runs = [_record("a", s, v) for s, v in enumerate([5.0, 1.0, 3.0, 4.0])]  # sorted: 1 (s1), 3 (s2), 4, 5
    runs += [_record("b", s, 2.0) for s in (4, 2, 9)]  # all tied: the middle seed
    runs += [_record("a", 0, 7.0, env="dualarm/Baxter-v1")]
    runs += [{**_record("c", 0, 1.0), "eval_returns": []}]  # not evaluated: no group
    chosen = {(r["env"], r["group"]): r["seed"] for r in median_runs({"runs": runs})}
    assert chosen == {("dualarm/Modular-v1", "a"): 2, ("dualarm/Modular-v1", "b"): 4, ("dualarm/Baxter-v1", "a"): 0}
    complete = {(r["env"], r["group"]) for r in median_runs({"runs": runs}, min_runs=3)}  # a grid still training
    assert complete == {("dualarm/Modular-v1", "a"), ("dualarm/Modular-v1", "b")}


def test_a_retrain_command_trains_the_records_seed_into_the_given_folder(tmp_path):
    argv = retrain_command("python -m train --env dualarm/Modular-v1 --seed SEED --log-dir runs/x --timesteps 9", 3,
                           tmp_path)
    assert argv[1:] == ["-m", "train", "--env", "dualarm/Modular-v1", "--seed", "3", "--log-dir", str(tmp_path),
                        "--timesteps", "9"]
    with pytest.raises(ValueError, match="not a python -m train command"):
        retrain_command("python train.py --seed SEED", 0, tmp_path)


@pytest.mark.parametrize("algo, shield", [("ppo", "rnn"), ("sac", "none")])
def test_the_slim_model_acts_exactly_as_the_full_one_and_keeps_nothing_else(runs, tmp_path, algo, shield):
    from train.methods import algo_class

    source = run_dir(runs, algo, shield) / "model.zip"
    slim = tmp_path / "model.zip"
    slim_model(source, slim, algo)
    full, small = (algo_class(algo).load(path, device="cpu") for path in (source, slim))
    obs = np.random.default_rng(0).normal(size=(64, *full.observation_space.shape)).astype(np.float32)
    np.testing.assert_array_equal(small.predict(obs, deterministic=True)[0], full.predict(obs, deterministic=True)[0])
    critic = small.policy.value_net if algo == "ppo" else small.critic
    assert all(not p.detach().any() for p in critic.parameters()), "the critic's weights are kept"
    assert any(p.detach().any() for p in (full.policy.value_net if algo == "ppo" else full.critic).parameters())
    with zipfile.ZipFile(slim) as z:
        assert all(item.compress_type == zipfile.ZIP_DEFLATED for item in z.infolist())
    assert slim.stat().st_size < source.stat().st_size


def _committed():
    return sorted(p.parent for p in POLICIES.glob("*/*/model.zip"))


def _key(path) -> tuple[str, str]:
    """A run folder's algorithm folder and name (``ppo/Modular-v1_none_s1``): BC and PPO runs of one env,
    constraint and seed share the name."""
    return Path(path).parent.name, Path(path).name


def test_the_committed_policies_are_the_median_runs_of_complete_groups_and_small():
    """docs/results/policies/ holds policies, each the median run (median_runs) of a group its grid file
    records at 10 seeds, and under 10 MB in all."""
    assert _committed(), "no committed policy"
    medians = set()
    for grid in GRIDS.glob("*.json"):
        data = json.loads(grid.read_text())
        medians |= {_key(r["run"]) for r in median_runs(data, min_runs=10)}
    assert {_key(folder) for folder in _committed()} <= medians
    assert sum(f.stat().st_size for f in POLICIES.rglob("*") if f.is_file()) < 10 * 2**20


@pytest.mark.parametrize("folder", _committed(), ids=lambda p: "/".join(_key(p)))
def test_each_committed_policy_gives_its_records_returns(folder):
    """The first three held-out tasks, rolled out from the committed folder as docs/training.md does
    (``TrainedRun.env()``, ``.policy()``, deterministic actions): the returns its run's record in the grid
    file holds, to 1e-9 (the slimming changed no action, VecNormalize's statistics came along)."""
    run = TrainedRun.of(folder)
    records = [r for grid in GRIDS.glob("*.json") for r in json.loads(grid.read_text())["runs"]
               if _key(r["run"]) == _key(folder) and r["env"] == run.config.env]
    assert len(records) == 1, f"{folder.name}: {len(records)} records"
    env, policy = run.env(), run.policy()
    assert (env.unwrapped.shield is not None) == (run.config.shield != "none"), "the run's shield is not in its env"
    returns = []
    for seed in range(100_000, 100_003):
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy.predict(obs, deterministic=True)[0])
            total, done = total + reward, terminated or truncated
        returns.append(total)
    env.close()
    np.testing.assert_allclose(returns, records[0]["eval_returns"][:3], rtol=0, atol=1e-9)
