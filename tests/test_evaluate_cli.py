"""python -m evaluate agents (evaluate/agents/cli.py): the planners to roll out are read from the registry
after the --import modules ran, so a solver one of them registers is a planner baseline; unknown names are
refused with the allowed ones."""

import json

from registered_solver import run_evaluate, write_plugin


def test_a_solver_an_import_module_registers_is_a_planner_baseline(tmp_path):
    """No runs, two planners on one episode: "mysolver" (daqp under another name, registered by --import)
    scores what "qp" (daqp) scores on the same task."""
    plugin = write_plugin(tmp_path)
    (tmp_path / "runs").mkdir()
    out = run_evaluate("agents", "--import", plugin, "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"),
                       "--episodes", "1", "--envs", "dualarm/Modular-v0", "--planners", "mysolver", "qp",
                       plugins=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    data = json.loads((tmp_path / "out" / "rl_benchmark.json").read_text())
    planners = {p["group"]: p for p in data["planners"]}
    assert set(planners) == {"planner mysolver", "planner qp"}
    mine, qp = planners["planner mysolver"], planners["planner qp"]
    assert mine.keys() == qp.keys() and all(mine[k] == qp[k] for k in mine if k != "group")
    assert "| planner mysolver |" in (tmp_path / "out" / "agents.md").read_text()


def test_an_unknown_planner_is_refused_with_the_registered_ones(tmp_path):
    (tmp_path / "runs").mkdir()
    out = run_evaluate("agents", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"), "--planners",
                       "mysolver", plugins=tmp_path)
    assert out.returncode == 2
    error = out.stderr.strip().splitlines()[-1]
    assert "--planners: unknown ['mysolver']" in error and "'rnn', 'qp', 'jmpi'" in error
    assert not (tmp_path / "out").exists()


def test_keep_runs_needs_the_file_it_keeps_runs_of(tmp_path, capsys):
    import pytest

    from evaluate.agents.cli import main

    (tmp_path / "runs").mkdir()
    for extra in ([], ["--from-json", str(tmp_path / "x.json"), "--json", str(tmp_path / "y.json")]):
        with pytest.raises(SystemExit) as stop:
            main(["--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out"), "--keep-runs", *extra])
        assert stop.value.code == 2
        assert "--keep-runs needs --json FILE" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_export_options_are_refused_without_what_they_need(tmp_path, capsys):
    import pytest

    from evaluate.agents.cli import main

    (tmp_path / "runs").mkdir()
    base = ["--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out")]
    for extra, message in ((["--export-min-runs", "10"], "--export-min-runs needs --export-median DIR"),
                           (["--export-median", str(tmp_path / "p"), "--export-min-runs", "0"], "must be >= 1"),
                           (["--retrain-missing", str(tmp_path / "r")], "--retrain-missing needs --export-median")):
        with pytest.raises(SystemExit) as stop:
            main([*base, *extra])
        assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_task_split_train_evaluates_on_the_tasks_training_draws(tmp_path):
    """--task-split train rolls out the training stream's task of each seed (as the v0 grid was evaluated),
    and records the split; the default is the held-out stream, a different task on the same seed."""
    import gymnasium as gym

    from evaluate.agents.cli import main
    from evaluate.agents.rollouts import SEED_BASE, rollout
    from planners.policy import ExpertPolicy

    (tmp_path / "runs").mkdir()
    returns = {}
    for split in ("train", "eval"):
        out = tmp_path / split
        args = ["--runs", str(tmp_path / "runs"), "--out", str(out), "--episodes", "1", "--envs",
                "dualarm/Modular-v1", "--planners", "jmpi"]
        assert main([*args, *(["--task-split", split] if split == "train" else [])]) == 0
        data = json.loads((out / "rl_benchmark.json").read_text())
        assert data["task_split"] == split and data["tasks"][0]["task_split"] == split
        returns[split] = data["planners"][0]["eval_returns"][0]
        env = gym.make("dualarm/Modular-v1", task_split=split)
        assert rollout(env, ExpertPolicy(env, planner="jmpi"), SEED_BASE)["return"] == returns[split]
        env.close()
    assert returns["train"] != returns["eval"]
