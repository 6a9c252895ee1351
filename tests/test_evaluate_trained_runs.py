"""python -m evaluate agents on what python -m train wrote (tiny budgets), and its statistics."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from train_runs import ENV, TINY, run_dir


def test_evaluate_agents_table(runs, capsys):
    from evaluate.__main__ import main

    out = runs / "eval"
    assert main(["agents", "--runs", str(runs), "--out", str(out), "--episodes", "2"]) == 0
    with open(out / "agents.csv") as f:
        rows = {r["group"]: r for r in csv.DictReader(f)}
    assert {"ppo+bc / shield none", "ppo / shield rnn", "sac+bc / shield none",
            "planner rnn", "planner qp", "planner jmpi"} <= set(rows)
    for r in rows.values():
        assert 0 <= float(r["success"]) <= 1 and float(r["tracking_error_arm1"]) >= 0
    assert float(rows["planner rnn"]["collisions"]) == 0
    with open(out / "episodes.csv") as f:
        rnn_episodes = [e for e in csv.DictReader(f) if e["run"] == "rnn"]
    table = (out / "agents.md").read_text()
    assert "## dualarm/Modular-v0" in table and "| planner rnn | - | - |" in table
    summary = table.split("## Every metric")[0]
    assert [line.split(" | ")[4] for line in summary.splitlines() if line.startswith("| planner rnn")] == ["1.00"]
    assert float(rows["planner rnn"]["return_mean"]) == pytest.approx(
        np.mean([float(e["return"]) for e in rnn_episodes]), rel=1e-6)
    assert float(rows["planner rnn"]["success"]) == pytest.approx(np.mean([float(e["success"]) for e in rnn_episodes]))
    agent_line = next(line for line in summary.splitlines() if line.startswith("| ppo / shield rnn |"))
    assert agent_line.split(" | ")[1:3] == ["1", f"{float(rows['ppo / shield rnn']['steps_per_run']):,.0f}"]
    assert (out / "learning_curves_Modular-v0.png").stat().st_size > 0
    assert (out / "return_vs_violations_Modular-v0.png").stat().st_size > 0
    agent = rows["ppo / shield rnn"]
    assert float(agent["train_violations"]) == 0.0 and float(agent["wall_time"]) > 0  # shielded: none
    assert float(agent["train_violating_episode_fraction"]) == 0.0
    assert rows["planner rnn"]["train_violations"] == ""  # planners are not trained
    # the data file: every group's row with its fields, strict JSON, and the tables remade from it
    data = json.loads((out / "rl_benchmark.json").read_text())
    groups = {r["group"]: r for r in data["rows"]}
    assert groups.keys() == rows.keys() and data["evaluation_seeds"] == [100000, 100001]
    assert [(t["env"], t["task"]) for t in data["tasks"]] == [("dualarm/Modular-v0", "random")]  # its default
    assert "(dualarm/Modular-v0: task random, split eval, 2 tasks (reset seeds 100000-100001))" in table
    ppo = groups["ppo / shield rnn"]
    for key in ("runs", "steps_per_run", "train_collisions_total", "train_joint_limit_violations_total",
                "train_violating_episodes_total", "train_violating_episode_fraction", "return",
                "return_lo", "success", "tracking_error_arm1", "tracking_error_arm2", "collisions",
                "joint_limit_violations", "wall_time"):
        assert key in ppo, key
    assert ppo["steps_per_run"] >= 300 and ppo["train_collisions_total"] == 0
    assert ppo["seeds"] == [0] and "--seed SEED" in ppo["command"] and "--shield rnn" in ppo["command"]
    from evaluate.agents import reproduction

    older = run_dir(runs, "ppo", "rnn")  # a run made before a config key existed still gets its command
    stored = yaml.safe_load((older / "config.yml").read_text())
    (older / "config.yml").write_text(yaml.safe_dump({k: v for k, v in stored.items() if k != "residual_scale"},
                                                     sort_keys=False))
    assert reproduction([older])["command"] == ppo["command"]
    (older / "config.yml").write_text(yaml.safe_dump(stored, sort_keys=False))
    assert f"`{ppo['command']}`" in (out / "agents.md").read_text()
    assert {r["group"] for r in data["runs"]} == {g for g, r in groups.items() if r["kind"] == "agent"}
    for record in data["runs"]:  # the commit each run was trained at, from its results.json
        stamp = json.loads((Path(record["run"]) / "results.json").read_text())["provenance"]
        assert record["trained_at"] == {k: stamp[k] for k in ("commit", "uncommitted_changes", "date", "cpu", "cores",
                                                             "versions")}
        assert record["trained_at"]["versions"]["stable-baselines3"] and record["trained_at"]["cores"] >= 1
    for record in data["runs"] + data["planners"]:  # per task, in seed order, for the per-task figures
        assert len(record["eval_returns"]) == len(record["eval_success"]) == len(record["eval_final_errors"]) == 2
        assert len(record["eval_final_clearances"]) == len(record["eval_final_joint_margins"]) == 2
    rnn_planner = next(p for p in data["planners"] if p["group"] == "planner rnn")
    assert min(rnn_planner["eval_final_clearances"]) >= -1e-3 and min(rnn_planner["eval_final_joint_margins"]) >= 0
    assert next(p for p in data["planners"] if p["group"] == "planner rnn")["eval_returns"] == pytest.approx(
        [float(e["return"]) for e in rnn_episodes])
    for name in ("aggregates", "per_task"):
        assert (out / f"{name}_Modular-v0.png").stat().st_size > 0, name
    # a second evaluation reuses every run's rollouts (evaluation.json) but one whose model changed
    import os

    touched = run_dir(runs, "ppo", "rnn") / "model.zip"
    os.utime(touched, (touched.stat().st_atime, touched.stat().st_mtime + 10))
    capsys.readouterr()
    assert main(["agents", "--runs", str(runs), "--out", str(runs / "eval2"), "--episodes", "2"]) == 0
    evaluated = [line for line in capsys.readouterr().out.splitlines() if line.startswith("evaluating runs")
                 or (line.startswith("evaluating ") and "planner" not in line)]
    assert evaluated == [f"evaluating {touched.parent} (2 episodes)"]
    assert (runs / "eval2" / "agents.csv").read_text() == (out / "agents.csv").read_text().replace(
        str(out), str(runs / "eval2"))
    again = runs / "again"
    assert main(["agents", "--from-json", str(out / "rl_benchmark.json"), "--out", str(again),
                 "--figures", str(again / "figures")]) == 0
    assert (again / "agents.md").read_text() == (out / "agents.md").read_text()
    for name in ("learning_curves", "return_vs_violations", "aggregates", "per_task"):
        assert (again / "figures" / f"{name}_Modular-v0.png").stat().st_size > 0, name
    assert not list(again.glob("*.png"))




def test_each_method_trains_end_to_end_and_is_evaluated(tmp_path):
    """Cost shaping, residual RL behind the shield and imitation only: a tiny run each, then evaluate agents."""
    from evaluate.__main__ import main as evaluate_main

    small = ["-p", "n_steps=64", "-p", "batch_size=64"]  # PPO's rollout
    runs = {  # run folder -> CLI
        "ppo/Modular-v0_none-penalty_s0": ["--algo", "ppo", "--constraint", "penalty", "--cost-weight", "5", *small],
        "ppo/Modular-v0_qp-residual_s0": ["--algo", "ppo", "--shield", "qp", "--residual", *small],
        "bc/Modular-v0_none_s0": ["--algo", "bc", "--bc-steps", "300", "--bc-epochs", "3"],
        "ppo/Modular-v0_none-lagrangian_s0": ["--algo", "ppo", "--constraint", "lagrangian", "--cost-limit", "0.5",
                                              *small],
        "sac/Modular-v0_none-lagrangian_s0": ["--algo", "sac", "--constraint", "lagrangian", "-p", "learning_starts=100",
                                              "-p", "buffer_size=2000"],
    }
    procs = [subprocess.Popen([sys.executable, "-m", "train", "--log-dir", str(tmp_path), "--n-envs", "1",
                               *ENV, *TINY, *cli], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for cli in runs.values()]
    for proc in procs:
        out, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, out
    for folder in runs:
        cfg = yaml.safe_load((tmp_path / folder / "config.yml").read_text())
        assert (tmp_path / folder / "model.zip").exists()
        assert {"constraint", "cost_weight", "residual", "env_kwargs"} <= set(cfg)
    penalty = yaml.safe_load((tmp_path / "ppo/Modular-v0_none-penalty_s0/config.yml").read_text())
    assert penalty["env_kwargs"]["terminate_on_violation"] is False and penalty["cost_weight"] == 5.0
    out = tmp_path / "agents"
    assert evaluate_main(["agents", "--runs", str(tmp_path), "--out", str(out), "--episodes", "1",
                          "--planners", "rnn"]) == 0
    table = (out / "agents.md").read_text()
    for group in ("ppo / shield none / penalty", "ppo / shield qp / residual", "bc / shield none",
                  "ppo / shield none / lagrangian", "sac / shield none / lagrangian"):
        assert group in table




def test_each_group_s_median_run_exports_small_and_rolls_out_as_the_original(runs, tmp_path):
    """--export-median: one run folder per group under DIR, the model without critics' weights or optimizer
    moments (zeroed, deflated), and --runs DIR gives every exported run the same episodes as the original."""
    import zipfile

    from evaluate.__main__ import main
    from evaluate.agents.export import median_runs

    first, exported, again = tmp_path / "first", tmp_path / "policies", tmp_path / "again"
    assert main(["agents", "--runs", str(runs), "--out", str(first), "--episodes", "2", "--planners",
                 "--export-median", str(exported)]) == 0
    data = json.loads((first / "rl_benchmark.json").read_text())
    chosen = median_runs(data)
    assert len(chosen) == len({(r["env"], r["group"]) for r in data["runs"]}) == 3
    for record in chosen:
        original = runs / record["method"]["algo"] / record["run"].split("/")[-1] / "model.zip"
        small = exported / record["method"]["algo"] / original.parent.name / "model.zip"
        assert small.stat().st_size < 0.5 * original.stat().st_size
        with zipfile.ZipFile(small) as z:
            assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in z.infolist())
    assert main(["agents", "--runs", str(exported), "--out", str(again), "--episodes", "2", "--planners"]) == 0
    rerun = json.loads((again / "rl_benchmark.json").read_text())
    returns = {(r["group"], r["seed"]): r["eval_returns"] for r in data["runs"]}
    assert {(r["group"], r["seed"]): r["eval_returns"] for r in rerun["runs"]} == returns


def test_a_median_run_whose_folder_is_gone_is_trained_again_and_checked(runs, tmp_path, capsys):
    """--export-median DIR --retrain-missing LOG_DIR: a median run without its folder is trained again from its
    record's command and exported when it gives the record's returns on every task; a record it does not
    reproduce is an error naming the difference."""
    import shutil

    from evaluate.__main__ import main

    first, own = tmp_path / "first", run_dir(tmp_path / "runs", "ppo", "rnn")  # one run (a copy): one retraining
    shutil.copytree(run_dir(runs, "ppo", "rnn"), own)
    assert main(["agents", "--runs", str(tmp_path / "runs"), "--out", str(first), "--episodes", "2", "--planners"]) == 0
    path = first / "rl_benchmark.json"
    data = json.loads(path.read_text())
    shutil.rmtree(own)  # its folder is gone
    exported = tmp_path / "policies"
    assert main(["agents", "--from-json", str(path), "--out", str(tmp_path / "out"), "--export-median", str(exported),
                 "--retrain-missing", str(tmp_path / "again")]) == 0
    assert (exported / "ppo" / "Modular-v0_rnn_s0" / "model.zip").is_file()
    assert (tmp_path / "again" / "ppo" / "Modular-v0_rnn_s0" / "model.zip").is_file()
    data["runs"][0]["eval_returns"][1] += 0.5  # a record the retrained run does not reproduce
    path.write_text(json.dumps(data))
    with pytest.raises(SystemExit):
        main(["agents", "--from-json", str(path), "--out", str(tmp_path / "out"), "--export-median", str(exported),
              "--retrain-missing", str(tmp_path / "third")])
    assert "is not the recorded run: its returns differ by up to 0.5" in capsys.readouterr().err


def test_median_run_is_the_lower_middle_one():
    from evaluate.agents.export import median_runs

    records = [{"env": "e", "group": "g", "seed": s, "eval_return": r, "eval_returns": [r]}
               for s, r in enumerate([5.0, 1.0, 3.0, 2.0])]
    assert [r["seed"] for r in median_runs({"runs": records})] == [3]  # returns 1, 2, 3, 5: the lower middle, 2
    assert [r["seed"] for r in median_runs({"runs": records[:3]})] == [2]  # 1, 3, 5: 3


def test_on_rolls_every_run_and_planner_out_in_the_env_made_with_those_arguments(runs, tmp_path, capsys):
    """--on mode=dynamic: rows keyed ENV[mode=dynamic], the planner's episodes those of that env (a direct
    rollout agrees, the kinematic one does not), the run's cache keyed by it; a value the env refuses is a
    usage error naming it."""
    from evaluate.__main__ import main
    from evaluate.agents.rollouts import env_key, env_of, evaluate_one
    from planners.policy import ExpertPolicy

    key = "dualarm/Modular-v0[mode=dynamic]"
    assert env_key("dualarm/Modular-v0", {"mode": "dynamic"}) == key and env_of(key) == ("dualarm/Modular-v0", {"mode": "dynamic"})
    out = tmp_path / "dynamic"
    assert main(["agents", "--runs", str(runs), "--out", str(out), "--episodes", "1", "--planners", "rnn",
                 "--envs", "dualarm/Modular-v0", "--on", "mode=dynamic"]) == 0
    data = json.loads((out / "rl_benchmark.json").read_text())
    assert {r["env"] for r in data["rows"]} == {key} and [t["env"] for t in data["tasks"]] == [key]
    planner = next(p for p in data["planners"] if p["group"] == "planner rnn")
    direct = evaluate_one(key, "none", lambda env: ExpertPolicy(env), [100000])[0]["return"]
    kinematic = evaluate_one("dualarm/Modular-v0", "none", lambda env: ExpertPolicy(env), [100000])[0]["return"]
    assert planner["eval_returns"] == [pytest.approx(direct, abs=1e-9)] and abs(direct - kinematic) > 1e-6
    cached = json.loads((run_dir(runs, "ppo", "rnn") / "evaluation.json").read_text())
    assert cached["key"]["on"] == {"mode": "dynamic"}
    with pytest.raises(SystemExit):
        main(["agents", "--runs", str(runs), "--out", str(out), "--episodes", "1", "--planners",
              "--envs", "dualarm/Modular-v0", "--on", "mode=bogus"])
    assert "mode" in capsys.readouterr().err


def test_a_planner_behind_the_shield_is_a_row_of_its_own(runs, tmp_path):
    """--planners rnn rnn+shield: the planner alone and behind the RNN shield, two rows; the shielded one's
    episodes are a direct rollout's in the shielded env, its row marked shielded."""
    from evaluate.__main__ import main
    from evaluate.agents.rollouts import evaluate_one, planner_group, planner_spec
    from planners.policy import ExpertPolicy

    assert planner_spec("rnn+shield") == ("rnn", "rnn") and planner_group("rnn+shield") == "planner rnn / shield rnn"
    out = tmp_path / "planners"
    assert main(["agents", "--runs", str(runs), "--out", str(out), "--episodes", "1", "--planners", "rnn",
                 "rnn+shield", "--envs", "dualarm/Modular-v0"]) == 0
    data = json.loads((out / "rl_benchmark.json").read_text())
    rows = {r["group"]: r for r in data["rows"] if r["kind"] == "planner"}
    assert set(rows) == {"planner rnn", "planner rnn / shield rnn"}
    assert rows["planner rnn / shield rnn"]["shielded"] and not rows["planner rnn"]["shielded"]
    direct = evaluate_one("dualarm/Modular-v0", "rnn", lambda env: ExpertPolicy(env), [100000])[0]
    shielded = next(p for p in data["planners"] if p["group"] == "planner rnn / shield rnn")
    assert shielded["eval_returns"] == [pytest.approx(direct["return"], abs=1e-9)]
    assert shielded["eval_shield_interventions"] == [pytest.approx(direct["shield_interventions"])]
    alone = next(p for p in data["planners"] if p["group"] == "planner rnn")  # no shield: no correction measured
    assert alone["eval_shield_relative_corrections"] == [None] and shielded["eval_shield_relative_corrections"][0] >= 0


def test_paired_differences_are_to_the_chosen_reference_planner(runs, tmp_path):
    """--reference 'planner rnn / shield rnn': each run's paired difference is its return less that planner's
    on the same tasks, the env's tasks entry records the reference; a reference not among the planners is a
    usage error."""
    from evaluate.__main__ import main

    out = tmp_path / "reference"
    assert main(["agents", "--runs", str(runs), "--out", str(out), "--episodes", "2", "--planners", "rnn",
                 "rnn+shield", "--reference", "planner rnn / shield rnn", "--envs", "dualarm/Modular-v0"]) == 0
    data = json.loads((out / "rl_benchmark.json").read_text())
    assert data["tasks"][0]["reference"] == "planner rnn / shield rnn"
    base = next(p for p in data["planners"] if p["group"] == "planner rnn / shield rnn")["eval_returns"]
    run = next(r for r in data["runs"] if r["group"] == "ppo / shield rnn")
    row = next(r for r in data["rows"] if r["group"] == "ppo / shield rnn")
    assert row["return_vs_rnn_runs"] == [pytest.approx(np.mean(np.subtract(run["eval_returns"], base)))]
    with pytest.raises(SystemExit):
        main(["agents", "--runs", str(runs), "--out", str(out), "--episodes", "1", "--planners", "rnn",
              "--reference", "planner qp"])


def test_the_strip_shows_the_agent_and_the_planner_on_one_task_as_they_score_unrendered(runs, tmp_path):
    """python -m evaluate strip: a row per policy with its frames; rendering changes nothing of the episode
    (the returns in strip.json are those of the same rollouts without frames); a bad --planner is refused."""
    import gymnasium as gym

    from evaluate.__main__ import main
    from evaluate.agents.rollouts import rollout
    from evaluate.agents.run_data import AgentPolicy
    from evaluate.agents.strip import write_video
    from planners.policy import ExpertPolicy

    run, out = run_dir(runs, "ppo", "rnn"), tmp_path / "strip"
    assert main(["strip", "--run", str(run), "--seed", "100003", "--times", "0", "0.4", "99", "--out", str(out)]) == 0
    summary = json.loads((out / "strip.json").read_text())
    assert summary["times"] == [0, 0.4] and (out / "strip.png").stat().st_size > 10_000  # 99 s: past the episode
    agent_row, planner_row = summary["rows"]
    assert agent_row["label"] == "ppo / shield rnn" and planner_row["label"] == "planner rnn"
    env = gym.make("dualarm/Modular-v0", shield="rnn", task_split="eval")
    assert rollout(env, AgentPolicy(run, "ppo"), 100003)["return"] == agent_row["return"]
    env = gym.make("dualarm/Modular-v0", task_split="eval")
    assert rollout(env, ExpertPolicy(env, planner="rnn"), 100003)["return"] == planner_row["return"]
    episodes = [{"frames": {0: np.zeros((4, 6, 3), np.uint8), 2: np.ones((4, 6, 3), np.uint8)}},
                {"frames": {0: np.full((4, 6, 3), 2, np.uint8)}}]
    write_video(episodes, tmp_path / "v.gif", fps=5)  # 3 frames, the second episode held at its last
    assert (tmp_path / "v.gif").stat().st_size > 0
    with pytest.raises(SystemExit):
        main(["strip", "--run", str(run), "--planner", "nope", "--out", str(out)])
