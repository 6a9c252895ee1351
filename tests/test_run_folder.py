"""train.run_folder.RunFolder: a tiny real run read back through it gives the numbers its files hold (parsed
here independently, with the csv module and numpy), as python -m evaluate agents reads them."""

import csv
import json

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

from train.run_folder import SAFETY_COLUMNS, RunFolder


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Two envs, 512 steps: at least one finished episode per env, two evaluations and a checkpoint."""
    from train import run

    root = tmp_path_factory.mktemp("runs")
    config = {"env": "dualarm/Modular-v0", "algo": "ppo", "shield": "none", "n_envs": 2, "log_dir": str(root),
              "timesteps": 512,
              "eval_freq": 256, "eval_episodes": 1, "checkpoint_freq": 256, "progress_bar": False,
              "hyperparams": {"n_steps": 64, "batch_size": 64, "n_epochs": 1}}
    return root, config, run(config)


def monitor_rows(folder):
    """Every episode row of the Monitor CSVs, in rank then line order (the first line is Monitor's # header)."""
    rows = []
    for path in sorted((folder / "monitor").glob("*.monitor.csv")):
        with open(path) as f:
            assert f.readline().startswith("#")
            rows += list(csv.DictReader(f))
    return rows


def test_a_run_is_found_where_its_config_says_and_reads_back_its_config_and_command(tiny):
    from train.core import resolve_config

    root, config, results = tiny
    folder = RunFolder.of(resolve_config(config))
    assert folder.path == root / "ppo" / "Modular-v0_none_s0" and str(folder.path) == results["run_dir"]
    assert RunFolder.find(root) == [folder] and RunFolder.find(root / "ppo") == []
    assert folder.config() == yaml.safe_load((folder.path / "config.yml").read_text())
    assert "command" not in folder.config() and folder.config()["n_envs"] == 2
    assert folder.commands() == (folder.path / "command.txt").read_text().splitlines() and len(folder.commands()) == 1
    assert folder.results() == json.loads((folder.path / "results.json").read_text())
    assert folder.reproducing_command().startswith("python -m train --env dualarm/Modular-v0 --algo ppo")
    assert " --seed SEED " in folder.reproducing_command() and "--resume" not in folder.reproducing_command()
    for path in (folder.model, folder.best_model, folder.evaluations_file, folder.safety_file, folder.checkpoint,
                 folder.tb, *(folder.monitor_file(rank) + ".monitor.csv" for rank in (0, 1))):
        assert (folder.path / path).exists(), path


def test_monitor_is_the_csv_parsed_once(tiny):
    *_, results = tiny
    folder = RunFolder(results["run_dir"])
    rows = monitor_rows(folder.path)
    log = folder.monitor()
    assert len(log) == len(rows) == results["episodes"] >= 2
    np.testing.assert_array_equal(log.returns, [float(r["r"]) for r in rows])
    np.testing.assert_array_equal(log.lengths, [int(r["l"]) for r in rows])
    np.testing.assert_array_equal(log.times, [float(r["t"]) for r in rows])
    assert set(log.ranks) == {0, 1}
    from train.core import MONITOR_KEYS

    assert set(log.extra) == set(MONITOR_KEYS)
    for key in ("ep_collisions", "ep_joint_limit_violations", "ep_cost", "ep_shield_interventions"):
        np.testing.assert_array_equal(log.extra[key], [float(r[key]) for r in rows])
    assert list(log.extra["termination_reason"]) == [r["termination_reason"] for r in rows]
    bad = sum(float(r["ep_collisions"]) + float(r["ep_joint_limit_violations"]) > 0 for r in rows)
    assert folder.violating_episodes() == (bad, len(rows))


def test_safety_evaluations_and_checkpoint_are_the_files_numbers(tiny):
    _, _, results = tiny
    folder = RunFolder(results["run_dir"])
    with open(folder.path / "safety.csv") as f:
        rows = list(csv.DictReader(f))
    assert folder.safety() == {k: int(rows[-1][k]) for k in SAFETY_COLUMNS}
    assert folder.safety()["total_collisions"] == results["train_collisions"]
    table = folder.safety_rows()
    for key in SAFETY_COLUMNS:
        np.testing.assert_array_equal(table[key], [float(r[key]) for r in rows])
    steps, total = folder.violation_curve()
    np.testing.assert_array_equal(total, [float(r["total_collisions"]) + float(r["total_joint_limit_violations"])
                                          for r in rows])
    data = np.load(folder.path / "evaluations.npz")
    for key in ("timesteps", "results", "ep_lengths"):
        np.testing.assert_array_equal(folder.evaluations()[key], data[key])
    assert list(folder.evaluations(up_to=256)["timesteps"]) == [256]
    steps, mean = folder.return_curve()
    np.testing.assert_array_equal(steps, data["timesteps"])
    np.testing.assert_allclose(mean, data["results"].mean(axis=1))
    assert folder.checkpoint_progress()["timesteps"] == results["timesteps"] == 512
    assert set(folder.checkpoint_progress()["log_lines"]) == {"0.monitor.csv", "1.monitor.csv"}


def test_what_evaluate_agents_reads_is_the_files_numbers(tiny):
    """python -m evaluate agents reads run folders through RunFolder only: what it takes from them (the runs,
    violating episodes, curves, training statistics, the command) is the files' numbers, parsed here."""
    from evaluate import agents
    from train.config import DEFAULTS, command_of

    root, _, results = tiny
    folder = RunFolder(results["run_dir"])
    runs = agents.find_runs(root)
    assert [run.path for run in runs] == [path.parent for path in sorted(root.glob("*/*/config.yml"))
                                         if (path.parent / "model.zip").exists()]
    assert [run.config.to_dict() for run in runs] == [  # config.yml, every key (a run of today has them all)
        yaml.safe_load((run.path / "config.yml").read_text()) | {"command": None} for run in runs]
    rows = monitor_rows(folder.path)
    bad = sum(float(r["ep_collisions"]) + float(r["ep_joint_limit_violations"]) > 0 for r in rows)
    assert agents.violating_episodes(folder.path) == (bad, len(rows)) and 0 < len(rows) <= agents.CURVE_POINTS
    data = np.load(folder.path / "evaluations.npz")
    _assert_curve(agents.return_curve(folder.path), data["timesteps"], data["results"].mean(axis=1))
    episodes = sorted((float(r["t"]), float(r["r"]), int(r["l"])) for r in rows)  # in the order they ended
    returns = [r for _, r, _ in episodes]
    _assert_curve(_monitor_curve(agents, folder), np.cumsum([length for *_, length in episodes]),
                  [np.mean(returns[max(0, i - 19):i + 1]) for i in range(len(returns))])
    with open(folder.path / "safety.csv") as f:
        safety = list(csv.DictReader(f))
    _assert_curve(agents.violation_curve(folder.path), [float(r["timesteps"]) for r in safety],
                  [float(r["total_collisions"]) + float(r["total_joint_limit_violations"]) for r in safety])
    stored = json.loads((folder.path / "results.json").read_text())
    stats = agents.training_stats(folder.path)
    total = stored["train_collisions"] + stored["train_joint_limit_violations"]
    assert stats["train_violations"] == total and stats["wall_time"] == stored["wall_time"]
    assert stats["train_violations_per_1k_episodes"] == pytest.approx(1000 * total / int(safety[-1]["episodes"]))
    assert stats["train_violating_episodes"] == bad and stats["train_violating_episode_fraction"] == bad / len(rows)
    cfg = yaml.safe_load((folder.path / "config.yml").read_text())
    assert agents.reproduction([folder.path]) == {
        "seeds": [cfg["seed"]], "command": command_of({**DEFAULTS, **cfg, "seed": "SEED", "resume": False})}
    assert agents.group_of(cfg) == "ppo / shield none"
    normalizer = folder.normalizer()  # what the evaluated policy normalises its observations with
    assert normalizer is not None and normalizer.venv is None and normalizer.obs_rms.count > 0
    assert RunFolder(root / "nothing").normalizer() is None


def _assert_curve(curve, steps, values):
    np.testing.assert_array_equal(curve[0], steps)
    np.testing.assert_allclose(curve[1], values, rtol=1e-12)


def _monitor_curve(agents, folder):
    """evaluate's return curve from the Monitor CSVs (its fallback without evaluations.npz)."""
    npz = folder.evaluations_file.read_bytes()
    folder.evaluations_file.unlink()
    try:
        assert not len(folder.evaluation_curve()[0])
        return agents.return_curve(folder.path)
    finally:
        folder.evaluations_file.write_bytes(npz)


def test_an_empty_folder_reads_as_empty_and_names_what_it_lacks(tmp_path):
    folder = RunFolder(tmp_path / "nothing")
    assert len(folder.monitor()) == 0 and folder.violating_episodes() == (0, 0)
    assert folder.safety() == dict.fromkeys(SAFETY_COLUMNS, 0)
    assert all(len(v) == 0 for v in (*folder.violation_curve(), *folder.return_curve(),
                                     *folder.evaluations().values()))
    assert RunFolder.find(tmp_path) == [] and not folder.has_results() and not folder.has_checkpoint()
    for read, name in ((folder.config, "config.yml"), (folder.results, "results.json"),
                       (folder.commands, "command.txt"), (folder.checkpoint_progress, "checkpoints/model_last.zip")):
        with pytest.raises(FileNotFoundError, match=f"{folder.path} has no {name}"):
            read()


def test_a_monitor_csv_cut_short_is_an_error_naming_its_line_and_a_repeated_header_is_skipped(tmp_path):
    folder = RunFolder(tmp_path)
    folder.monitor_dir.mkdir()
    path = folder.monitor_dir / "0.monitor.csv"
    path.write_text('#{"t_start": 0}\nr,l,t,ep_collisions,ep_joint_limit_violations\n1.5,250,3.0,0,1\n'
                    "r,l,t,ep_collisions,ep_joint_limit_violations\n-2.0,7,4.5,1,0\n")
    log = folder.monitor()
    assert log.returns.tolist() == [1.5, -2.0] and log.lengths.tolist() == [250, 7]
    assert log.extra["ep_collisions"].tolist() == [0.0, 1.0] and folder.violating_episodes() == (2, 2)
    with open(path, "a") as f:
        f.write("3.0,250,6.0\n")
    with pytest.raises(ValueError, match=r"0\.monitor\.csv:6: 3 fields, the header has 5"):
        folder.monitor()


def test_the_monitor_return_curve_orders_every_envs_episodes_by_their_end(tmp_path):
    folder = RunFolder(tmp_path)
    folder.monitor_dir.mkdir()
    header = '#{"t_start": 0}\nr,l,t,ep_collisions,ep_joint_limit_violations\n'
    (folder.monitor_dir / "0.monitor.csv").write_text(header + "1.0,10,1.0,0,0\n3.0,10,3.0,0,0\n")
    (folder.monitor_dir / "1.monitor.csv").write_text(header + "2.0,5,2.0,0,0\n")
    assert folder.monitor().ranks.tolist() == [0, 0, 1]
    steps, mean = folder.monitor_return_curve()
    assert steps.tolist() == [10, 15, 25] and mean.tolist() == pytest.approx([1.0, 1.5, 2.0])
    assert folder.monitor_return_curve(window=2)[1].tolist() == pytest.approx([1.0, 1.5, 2.5])
    assert folder.return_curve()[1].tolist() == pytest.approx([1.0, 1.5, 2.0])  # no evaluations.npz
