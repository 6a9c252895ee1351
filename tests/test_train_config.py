"""train.config.TrainConfig: its one declaration gives the defaults, the python -m train flags, the config
keys and the reproducing command. The characterisation below was recorded from the three declarations it
replaced (DEFAULTS, argparse, FLAGS/command_of) before the change: every flag keeps its meaning."""

import shlex

import pytest

from train.__main__ import parse_args
from train.config import DEFAULTS, FIELDS, TrainConfig, command_of, config_of_args, flag_of
from train.core import resolve_config

OLD_DEFAULTS = {  # train/core.py's DEFAULTS before TrainConfig, the env aside (now the v1 id)
    "imports": [], "env": "dualarm/Modular-v1", "algo": "ppo", "shield": "none", "pretrain": None, "constraint": "none",
    "cost_weight": 1.0, "cost_limit": 1.0, "lambda_lr": 0.035, "bc_steps": 10000, "bc_epochs": 20, "residual": False,
    "residual_scale": 1.0, "action_penalty": 0.0, "max_tracking_error": None, "env_kwargs": {}, "seed": 0,
    "timesteps": None, "n_envs": None, "log_dir": "runs", "eval_freq": 10000, "eval_episodes": 5,
    "checkpoint_freq": 25000, "resume": False, "overwrite": False, "progress_bar": True, "verbose": 0, "device": "cpu",
    "n_threads": 1, "hyperparams": {}, "command": None,
    "vec_env": "batched"}  # the batched vector env (the same transitions as DummyVecEnv)
HEAD = "python -m train --env dualarm/Modular-v1 --algo ppo --shield none --seed 0 --timesteps 500000 --n-envs 32 --log-dir LOG"
CLI = [  # argv (+ --log-dir LOG) -> the config keys it sets away from the defaults -> command_of(resolved)
    ([], {}, HEAD),
    (["--import", "json", "--import", "os", "--env", "dualarm/Baxter-v0", "--algo", "sac", "--shield", "rnn", "--seed", "3",
      "--timesteps", "5000", "--n-envs", "2"],
     {"algo": "sac", "env": "dualarm/Baxter-v0", "imports": ["json", "os"], "n_envs": 2, "seed": 3, "shield": "rnn",
      "timesteps": 5000},
     ("python -m train --import json --import os --env dualarm/Baxter-v0 --algo sac --shield rnn --seed 3 --timesteps 5000 "
     "--n-envs 2 --log-dir LOG")),
    (["--pretrain", "bc", "--bc-steps", "300", "--bc-epochs", "4", "--shield", "qp"],
     {"bc_epochs": 4, "bc_steps": 300, "pretrain": "bc", "shield": "qp"},
     HEAD.replace("none", "qp") + " --pretrain bc --bc-steps 300 --bc-epochs 4"),
    (["--constraint", "penalty", "--cost-weight", "2.5"], {"constraint": "penalty", "cost_weight": 2.5},
     HEAD + " --constraint penalty --cost-weight 2.5 -e terminate_on_violation=false"),
    (["--constraint", "lagrangian", "--cost-limit", "0.5", "--lambda-lr", "0.01", "--algo", "sac"],
     {"algo": "sac", "constraint": "lagrangian", "cost_limit": 0.5, "lambda_lr": 0.01},
     ("python -m train --env dualarm/Modular-v1 --algo sac --shield none --seed 0 --timesteps 100000 --n-envs 8 --log-dir LOG "
     "--constraint lagrangian --cost-limit 0.5 --lambda-lr 0.01 -e terminate_on_violation=false")),
    (["--residual", "--residual-scale", "0.1", "--action-penalty", "0.1", "--max-tracking-error", "0.3"],
     {"action_penalty": 0.1, "max_tracking_error": 0.3, "residual": True, "residual_scale": 0.1},
     HEAD + " --residual-scale 0.1 --action-penalty 0.1 --max-tracking-error 0.3 --residual"),
    (["-e", "terminate_on_violation=false", "--env-kwargs", "control_dt=0.02", "-p", "learning_rate=0.0001",
      "--hyperparams", "n_epochs=3", "-p", "policy_kwargs={net_arch: [64, 64]}"],
     {"env_kwargs": {"control_dt": 0.02, "terminate_on_violation": False},
      "hyperparams": {"learning_rate": 0.0001, "n_epochs": 3, "policy_kwargs": {"net_arch": [64, 64]}}},
     HEAD + " -e terminate_on_violation=false -e control_dt=0.02 -p n_epochs=3 -p learning_rate=0.0001 "
     "-p 'policy_kwargs={\"net_arch\": [64, 64]}'"),
    (["--eval-freq", "0", "--eval-episodes", "2", "--checkpoint-freq", "1000", "--overwrite", "--no-progress-bar",
      "--verbose", "1"],
     {"checkpoint_freq": 1000, "eval_episodes": 2, "eval_freq": 0, "overwrite": True, "progress_bar": False, "verbose": 1},
     HEAD + " --eval-freq 0 --eval-episodes 2 --checkpoint-freq 1000"),
    (["--resume", "--algo", "bc", "--bc-steps", "20000"], {"algo": "bc", "bc_steps": 20000, "resume": True},
     HEAD.replace("ppo", "bc") + " --bc-steps 20000 --resume"),
    (["--resume", "-e", "control_dt=0.02", "--residual"], {"env_kwargs": {"control_dt": 0.02}, "residual": True,
                                                           "resume": True},
     HEAD + " --residual -e control_dt=0.02 --resume"),
    (["--cost-weight", "10", "--constraint", "penalty", "--shield", "none", "--max-tracking-error", "1e-1"],
     {"constraint": "penalty", "cost_weight": 10.0, "max_tracking_error": 0.1},
     HEAD + " --constraint penalty --cost-weight 10.0 --max-tracking-error 0.1 -e terminate_on_violation=false"),
]


def test_the_defaults_are_the_old_ones():
    assert DEFAULTS == OLD_DEFAULTS == TrainConfig().to_dict()
    assert {k: v for k, v in config_of_args(parse_args([])).items()} == {
        k: v for k, v in DEFAULTS.items() if k not in ("device", "n_threads", "command")}


@pytest.mark.parametrize("argv, changed, command", CLI, ids=[" ".join(c[0])[:40] or "defaults" for c in CLI])
def test_every_flag_keeps_its_meaning_and_its_command(argv, changed, command, tmp_path):
    """What parse_args and command_of gave for these argv before TrainConfig."""
    argv = [*argv, "--log-dir", str(tmp_path)]
    config = config_of_args(parse_args(argv), argv)
    assert config.pop("command") == shlex.join(["python", "-m", "train", *argv])
    assert {k: v for k, v in config.items() if DEFAULTS[k] != v and k != "log_dir"} == changed
    assert command_of(resolve_config(config)) == command.replace("LOG", str(tmp_path))


# a value other than the default for every field (a field added without one here fails the test below)
VALUES = {
    "imports": ["json"], "env": "dualarm/Baxter-v0", "algo": "sac", "shield": "qp", "pretrain": "bc",
    "constraint": "penalty", "cost_weight": 2.5, "cost_limit": 0.5, "lambda_lr": 0.01, "bc_steps": 300,
    "bc_epochs": 4, "residual": True, "residual_scale": 0.1, "action_penalty": 0.1, "max_tracking_error": 0.3,
    "env_kwargs": {"control_dt": 0.02}, "seed": 3, "timesteps": 5000, "n_envs": 2, "log_dir": "LOG",
    "eval_freq": 0, "eval_episodes": 2, "checkpoint_freq": 1000, "resume": True, "overwrite": True,
    "progress_bar": False, "verbose": 1, "device": "cuda", "n_threads": 2, "hyperparams": {"learning_rate": 0.0001},
    "command": "python -m train", "vec_env": "dummy",
}
NOT_RECORDED = {"overwrite", "progress_bar", "verbose", "device", "n_threads", "command"}  # runtime settings
NO_FLAG = {"device", "n_threads", "command"}  # train.run config keys only


def test_every_field_has_a_test_value():
    assert set(VALUES) == set(FIELDS) and all(VALUES[k] != DEFAULTS[k] for k in VALUES)
    assert {k for k, f in FIELDS.items() if f.metadata["record"] is None} == NOT_RECORDED
    assert {k for k in FIELDS if flag_of(k) is None} == NO_FLAG


@pytest.mark.parametrize("name", [k for k in VALUES if k not in NOT_RECORDED])
def test_every_field_round_trips_through_the_command(name, tmp_path):
    """config -> command_of -> parse_args -> resolve_config: the same resolved config, for each field."""
    value = str(tmp_path / "LOG") if name == "log_dir" else VALUES[name]
    config = {"log_dir": str(tmp_path), name: value}
    if name == "pretrain":  # pretraining and residual exclude each other; the rest go with any algo
        config["algo"] = "ppo"
    cfg = resolve_config(config)
    argv = shlex.split(command_of(cfg))[3:]
    again = resolve_config(config_of_args(parse_args(argv)))
    assert again == {**cfg, "progress_bar": True}
    assert again[name] == cfg[name] and (name in ("env_kwargs", "hyperparams") or cfg[name] == value)


@pytest.mark.parametrize("name", sorted(NOT_RECORDED - NO_FLAG))
def test_runtime_flags_parse_but_are_not_recorded(name, tmp_path):
    flag = flag_of(name)
    argv = [flag] if isinstance(VALUES[name], bool) else [flag, str(VALUES[name])]
    config = config_of_args(parse_args(argv))
    assert config[name] == VALUES[name]
    assert flag not in command_of(resolve_config({**config, "log_dir": str(tmp_path)}))


@pytest.mark.parametrize("config", [
    {"algo": "ppo", "constraint": "lagrangian", "cost_limit": 2.5, "lambda_lr": 0.01, "eval_freq": 20000,
     "checkpoint_freq": 20000, "eval_episodes": 10, "timesteps": 500000, "seed": 2},
    {"algo": "ppo", "shield": "rnn", "pretrain": "bc", "bc_steps": 50000, "bc_epochs": 30,
     "hyperparams": {"learning_rate": 1e-4, "policy_kwargs": {"net_arch": [64, 64]}}, "n_envs": 2},
    {"algo": "sac", "shield": "qp", "residual": True, "env_kwargs": {"control_dt": 0.02}, "seed": 7},
    {"algo": "ppo", "shield": "rnn", "residual": True, "residual_scale": 0.1, "action_penalty": 0.1},
    {"algo": "ppo", "shield": "rnn", "env": "dualarm/Baxter-v0", "max_tracking_error": 0.3},
    {"algo": "bc", "env": "dualarm/Baxter-v0", "bc_steps": 3000},
])
def test_recorded_command_trains_the_same_config(config, tmp_path):
    """The command a sweep trial records (command.txt) parses back to the very same resolved config."""
    cfg = resolve_config({**config, "log_dir": str(tmp_path)})
    args = parse_args(shlex.split(command_of(cfg))[3:])
    again = resolve_config({**config_of_args(args), "progress_bar": cfg["progress_bar"]})
    assert again == cfg


def test_a_train_config_is_taken_where_a_dict_is(tmp_path):
    config = TrainConfig(algo="sac", shield="rnn", log_dir=str(tmp_path))
    assert resolve_config(config) == resolve_config({"algo": "sac", "shield": "rnn", "log_dir": str(tmp_path)})
    assert command_of(config) == command_of(config.to_dict())
    assert TrainConfig.from_dict({"seed": 4}) == TrainConfig(seed=4)
    with pytest.raises(ValueError, match=r"unknown config keys \['sheild'\]; allowed: \[.*'shield'"):
        TrainConfig.from_dict({"sheild": "rnn"})


def test_the_docs_options_table_is_the_declarations():
    """docs/training.md's table of config keys and flags is what ``python -m train options`` makes now."""
    from pathlib import Path

    from dualarm_env.records import read_block
    from train.config import OPTIONS_TABLE, options_table

    page = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    assert read_block(page, *OPTIONS_TABLE) == options_table()
    rows = {line.split(" | ")[0].strip("| `"): line for line in options_table()[2:]}
    assert set(rows) == set(DEFAULTS) and "`--cost-weight`" in rows["cost_weight"] and "`-p`" in rows["hyperparams"]


BAD_VALUES = {  # field -> values its declaration (``allowed``) refuses
    "bc_steps": [0, -1, 1.5, True], "bc_epochs": [0, "3"], "eval_episodes": [0], "n_threads": [0],
    "seed": [-1, 0.5], "eval_freq": [-1], "checkpoint_freq": [-5], "timesteps": [0, "100"], "n_envs": [0, True],
    "residual": [1, "yes", None], "residual_scale": [0, 1.5, -0.1, "1"], "action_penalty": [-0.1, float("nan")],
    "cost_weight": [-1, True, float("inf")], "cost_limit": [-1], "lambda_lr": [-0.1],
    "max_tracking_error": [0, -0.3], "env_kwargs": [[], "a=1"], "hyperparams": [3],
}


@pytest.mark.parametrize("key, value", [(k, v) for k, values in BAD_VALUES.items() for v in values])
def test_resolve_refuses_a_bad_value_naming_the_key_and_what_it_allows(key, value, tmp_path):
    """TrainConfig.resolve() checks each field from its declaration: a ValueError naming the key and the
    allowed values (``FIELDS[key].metadata["allowed"]``)."""
    import re

    allowed = FIELDS[key].metadata["allowed"]
    with pytest.raises(ValueError, match=rf"^{key} must be {re.escape(str(allowed))}, got "):
        TrainConfig.from_dict({key: value, "log_dir": str(tmp_path)}).resolve()


def test_the_resolved_config_is_a_frozen_value_that_carries_its_method(tmp_path):
    """resolve() fills in what the hyperparameter file gives, is read by attribute, cannot be changed and
    names its Method (and so its run folder); its dict is resolve_config's (config.yml's keys, in order)."""
    import dataclasses

    from train.methods import Method
    from train.resolved import ResolvedConfig
    from train.run_folder import RunFolder

    config = {"algo": "sac", "shield": "rnn", "max_tracking_error": 0.3, "log_dir": str(tmp_path)}
    cfg = TrainConfig.from_dict(config).resolve()
    assert isinstance(cfg, ResolvedConfig) and cfg.n_envs >= 1 and cfg.timesteps >= 1 and cfg.shield == "rnn"
    assert cfg.env_kwargs["task_split"] == "train" and "n_envs" in cfg.hyperparams
    assert cfg.method == Method(algo="sac", shield="rnn", max_tracking_error=0.3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 1
    assert list(cfg.to_dict()) == list(DEFAULTS) and cfg.to_dict() == resolve_config(config)
    assert RunFolder.of(cfg) == RunFolder.of(resolve_config(config)) == RunFolder(tmp_path / "sac" / "Modular-v1_rnn-end0.3_s0")
    assert ResolvedConfig.stored({k: v for k, v in cfg.to_dict().items() if k != "vec_env"}) == cfg  # an older run


def test_allowed_values_are_described():
    from train.config import Allowed

    assert str(Allowed("int", 1)) == "a positive int" and str(Allowed("int", 0, none=True)) == "a non-negative int or None"
    assert str(Allowed("number", 0, 1, low_open=True)) == "a number in (0, 1]" and str(Allowed("number", 0)) == "a number >= 0"
