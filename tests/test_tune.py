"""python -m train tune: Optuna studies on one budget, scored on validation seeds, pruned, resumable."""

import json
from pathlib import Path

import pytest
import yaml

pytest.importorskip("optuna")

from train import sweep, tune

TINY = {"algo": "ppo", "n_envs": 1, "hyperparams": {"n_steps": 64, "batch_size": 64}}


def _spec(tmp_path, **extra):
    spec = {"log_dir": str(tmp_path / "runs"), "envs": ["dualarm/Modular-v0"], "seeds": [0, 1],
            "budget": {"ppo": 128}, "reports": 2,
            "overrides": {"eval_freq": 0, "eval_episodes": 1, "checkpoint_freq": 64},
            "space": {"learning_rate": {"log": [1.0e-5, 1.0e-3]}, "net_arch": {"choice": [[16], [32, 32]]}},
            "methods": [{"name": "ppo", "config": TINY, "space": {"max_tracking_error": {"choice": [None, 0.3]}}}],
            **extra}
    path = tmp_path / "tune.yml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _run_configs(folder):
    return {p.parent.name: yaml.safe_load(p.read_text()) for p in sorted(folder.glob("ppo/*/config.yml"))}


def _returns(folder):
    return [json.loads(p.read_text())["final_eval_return"] for p in sorted(folder.glob("ppo/*/results.json"))]


@pytest.mark.parametrize(("change", "match"), [
    ({"budgets": {"ppo": 1}}, "unknown keys"),
    ({"space": {"learning_rate": {"normal": [0, 1]}}}, "learning_rate"),
    ({"space": {"learning_rate": {"log": [0.0, 1.0]}}}, "lo > 0"),
    ({"space": {"learning_rate": {"uniform": [1.0, 0.5]}}}, "lo < hi"),
    ({"space": {"n_epochs": {"int": [1.5, 4]}}}, "integer bounds"),
    ({"space": {"learning_rat": {"log": [1e-5, 1e-3]}}}, "learning_rat"),
    ({"space": {"cost_weight": {"uniform": [-1.0, 1.0]}}}, "cost_weight"),
    ({"budget": {"sac": 100}}, "'ppo' entry"),
    ({"reports": 0}, "reports"),
    ({"methods": [{"name": "a", "config": TINY}, {"name": "a", "config": TINY}]}, "unique"),
])
def test_bad_tuning_files_fail_before_any_trial(change, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        tune.load_spec(_spec(tmp_path, **change))
    assert not (tmp_path / "runs" / tune.JOURNAL).exists()


def test_a_study_scores_its_trials_on_validation_runs_and_writes_the_best(tmp_path):
    best_file, report = tmp_path / "tuned.yml", tmp_path / "report"
    code = tune.main([str(_spec(tmp_path)), "--trials", "2", "--best", str(best_file), "--report-dir", str(report)])
    assert code == 0
    summary = json.loads((report / "Modular-v0-ppo.json").read_text())
    assert summary["finished"] == 2 and len(summary["trials"]) == 2
    assert summary["machine"]["versions"]["optuna"] and all(len(t["commit"]) == 40 for t in summary["trials"])
    for trial in summary["trials"]:
        folder = tune.trial_folder(tune.load_spec(tmp_path / "tune.yml"), "Modular-v0-ppo", trial["values"])
        configs = _run_configs(folder)
        assert sorted(configs) == ["Modular-v0_none_s0", "Modular-v0_none_s1"]
        for cfg in configs.values():  # each knob reached the run where it acts
            assert cfg["hyperparams"]["learning_rate"] == pytest.approx(trial["values"]["learning_rate"])
            assert cfg["hyperparams"]["policy_kwargs"]["net_arch"] == trial["values"]["net_arch"]
            assert cfg["max_tracking_error"] == trial["values"]["max_tracking_error"]
            assert cfg["env_kwargs"]["task_split"] == "train"
        assert trial["steps"] == 2 * 128
        assert trial["score"] == pytest.approx(sum(_returns(folder)) / 2)
        assert set(trial["reports"]) == {"1", "2"}
        assert not list(folder.glob("ppo/*/checkpoints"))  # a finished trial drops its checkpoints
    best = max(summary["trials"], key=lambda t: t["score"])
    assert summary["best"]["number"] == best["number"]
    chosen = yaml.safe_load(best_file.read_text())["dualarm/Modular-v0"]["ppo"]
    assert chosen["hyperparams"]["learning_rate"] == pytest.approx(best["values"]["learning_rate"])
    assert chosen["hyperparams"]["policy_kwargs"]["net_arch"] == best["values"]["net_arch"]
    assert chosen["tuned_score"] == pytest.approx(best["score"], abs=0.01)
    assert "Modular-v0-ppo" in (report / "README.md").read_text()
    # --summary-only runs nothing, and a study short of --trials is neither reported nor chosen
    (report / "Modular-v0-ppo.json").unlink()
    assert tune.main([str(tmp_path / "tune.yml"), "--trials", "3", "--summary-only", "--report-dir", str(report)]) == 0
    assert len(tune._study(tune.load_spec(tmp_path / "tune.yml"), "Modular-v0-ppo").trials) == 2
    assert not (report / "Modular-v0-ppo.json").exists()


def test_a_trial_below_the_median_of_earlier_ones_is_pruned(tmp_path):
    import optuna

    spec = tune.load_spec(_spec(tmp_path, startup_trials=2))
    name, env, method = tune.studies(spec)[0]
    study = tune._study(spec, name)
    space = {**spec["space"], **method["space"]}
    dists = {"learning_rate": optuna.distributions.FloatDistribution(1e-5, 1e-3, log=True),
             "net_arch": optuna.distributions.CategoricalDistribution(tune._encode(space["net_arch"]["choice"])),
             "max_tracking_error": optuna.distributions.CategoricalDistribution([None, 0.3])}
    for lr in (1e-4, 2e-4):  # two earlier trials far above anything 64 steps can reach
        study.add_trial(optuna.trial.create_trial(
            params={"learning_rate": lr, "net_arch": "[16]", "max_tracking_error": None}, distributions=dists,
            value=1e6, intermediate_values={1: 1e6, 2: 1e6}))
    assert tune.work(spec, name, env, method, trials=3, threads=1) == 3
    last = tune._study(spec, name).trials[-1]
    assert last.state == optuna.trial.TrialState.PRUNED
    assert list(last.intermediate_values) == [1] and last.user_attrs["steps"] == 2 * 64


def test_a_trial_cut_off_by_a_stop_is_retried_with_its_values_from_its_checkpoints(tmp_path):
    spec = tune.load_spec(_spec(tmp_path))
    name, env, method = tune.studies(spec)[0]
    study = tune._study(spec, name)
    # left RUNNING, as by a killed command, after its first chunk; values the seeded sampler would not draw
    study.enqueue_trial({"learning_rate": 3.3e-4, "net_arch": "[32, 32]", "max_tracking_error": 0.3})
    stopped = study.ask()
    values = tune.suggest(stopped, {**spec["space"], **method["space"]})
    folder = tune.trial_folder(spec, name, values)
    for cfg in tune.trial_configs(spec, env, method, values, log_dir=str(folder)):
        sweep.run_trial({**cfg, "timesteps": 64}, threads=1)
    assert tune.retry_stopped(spec, name) == 1
    assert tune.work(spec, name, env, method, trials=1, threads=1) == 1
    study = tune._study(spec, name)
    assert [t.state.name for t in study.trials] == ["FAIL", "COMPLETE"]
    assert study.trials[1].params == stopped.params
    for run in folder.glob("ppo/*"):  # resumed, not restarted: the first chunk's command and the resume's
        assert len((run / "command.txt").read_text().strip().splitlines()) == 2
        assert json.loads((run / "results.json").read_text())["timesteps"] == 128


def test_sweep_methods_take_the_tuned_config(tmp_path, monkeypatch):
    tuned = tmp_path / "tuned.yml"
    tune.write_best(tuned, {"dualarm/Modular-v0": {"fast": {**TINY, "max_tracking_error": 0.3, "tuned_score": 5.0}}})
    monkeypatch.setattr(tune, "TUNED_FILE", tuned)
    spec = {"log_dir": str(tmp_path / "s"), "envs": ["dualarm/Modular-v0"], "seeds": [0], "budgets": {},
            "overrides": {}, "imports": [], "methods": [{"tuned": "fast", "hyperparams": {"n_epochs": 2}}]}
    (cfg,) = sweep.trials(spec)
    assert cfg["max_tracking_error"] == 0.3 and cfg["n_envs"] == 1 and "tuned_score" not in cfg
    assert cfg["hyperparams"] == {"n_steps": 64, "batch_size": 64, "n_epochs": 2}
    with pytest.raises(ValueError, match="slow.*known: \\['fast'\\]"):
        sweep.trials({**spec, "methods": [{"tuned": "slow"}]})
    tune.write_best(tuned, {"dualarm/Modular-v1": {"fast": {**TINY, "tuned_score": 5.0}},
                            "dualarm/Baxter-v1": {"fast": {**TINY, "max_tracking_error": 0.2, "tuned_score": 5.0}}})
    track = {**spec, "envs": ["dualarm/ModularDynamic-v1", "dualarm/BaxterCrossing-v1"]}
    first, second = sweep.trials(track)  # a track takes its base id's choice
    assert "max_tracking_error" not in first and second["max_tracking_error"] == 0.2
    assert first["env"] == "dualarm/ModularDynamic-v1" and second["env"] == "dualarm/BaxterCrossing-v1"


@pytest.mark.parametrize("name", ["modular", "baxter"])
def test_the_shipped_tuning_files_resolve(name):
    from pathlib import Path

    spec = tune.load_spec(Path(tune.__file__).parent / "tuning" / f"{name}.yml")
    assert len(tune.studies(spec)) == 10 and spec["seeds"] == [0, 1]


def test_workers_side_by_side_draw_different_trials_and_a_stopped_pair_is_retried_once(tmp_path):
    spec = tune.load_spec(_spec(tmp_path))
    name, _, method = tune.studies(spec)[0]
    space = {**spec["space"], **method["space"]}
    first = [tune.suggest(tune._study(spec, name, worker).ask(), space) for worker in (0, 1)]
    assert first[0] != first[1]
    study = tune._study(spec, name)
    for _ in range(2):  # two workers that drew the same values, both cut off
        study.enqueue_trial(study.trials[0].params)
        tune.suggest(study.ask(), space)
    assert tune.retry_stopped(spec, name) == 2  # the two first draws, the twins of the first once
    assert len(study.get_trials(states=(optuna_states().WAITING,))) == 2


def optuna_states():
    from optuna.trial import TrialState

    return TrialState


def test_a_terminated_command_stops_its_workers(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    spec = _spec(tmp_path, budget={"ppo": 100_000}, reports=1)
    proc = subprocess.Popen([sys.executable, "-m", "train", "tune", str(spec), "--trials", "1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline, workers = time.time() + 120, []
    while time.time() < deadline and not list((tmp_path / "runs").glob("*/*/ppo/*/monitor")):
        time.sleep(0.2)
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], check=False, capture_output=True,
                              text=True).stdout.split()
    workers = [int(p) for p in children if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]
    assert workers, "the command had no worker process while its trial trained"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    time.sleep(1)
    for pid in workers:  # gone, or a zombie left for whoever adopted it to reap
        stat = Path(f"/proc/{pid}/stat")
        assert not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] == "Z", f"worker {pid} still runs"


def test_trials_past_the_budget_are_listed_but_never_chosen(tmp_path):
    import optuna

    spec = tune.load_spec(_spec(tmp_path))
    name, env, method = tune.studies(spec)[0]
    study = tune._study(spec, name)
    dists = {"learning_rate": optuna.distributions.FloatDistribution(1e-5, 1e-3, log=True),
             "net_arch": optuna.distributions.CategoricalDistribution(["[16]", "[32, 32]"]),
             "max_tracking_error": optuna.distributions.CategoricalDistribution([None, 0.3])}
    for score in (1.0, 2.0, 9.0):  # the third finished last: a worker's overshoot past --trials 2
        study.add_trial(optuna.trial.create_trial(
            params={"learning_rate": 1e-4 * score, "net_arch": "[16]", "max_tracking_error": None}, distributions=dists,
            value=score, user_attrs={"steps": 256, "wall_time": 1.0}))
    summary = tune.study_summary(spec, name, env, method, trials=2)
    assert summary["finished"] == 2 and summary["steps"] == 512
    assert summary["best"]["score"] == 2.0
    assert [t["within_budget"] for t in summary["trials"]] == [True, True, False]


@pytest.mark.xdist_group("ray")  # one local Ray instance at a time (they share a temp dir)
def test_ray_runs_the_same_study_as_trials_of_ray_tune(tmp_path):
    import subprocess
    import sys

    pytest.importorskip("ray")
    report = tmp_path / "report"
    done = subprocess.run([sys.executable, "-m", "train", "tune", str(_spec(tmp_path)), "--trials", "2", "--backend",
                           "ray", "--report-dir", str(report)], check=False, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((report / "Modular-v0-ppo.json").read_text())
    assert summary["finished"] == 2 and all(t["steps"] == 2 * 128 for t in summary["trials"])
    assert (tmp_path / "runs" / "ray" / "tune").is_dir()  # Ray Tune ran them


def test_a_resumed_command_that_redraws_a_finished_trials_values_draws_again_and_counts_it_once(tmp_path):
    """A command resumed on a journal: its seeded sampler draws the first trial's values again. That trial
    fails at once (its runs are not trained again), the study draws new values, and the summary counts
    distinct values only (an older journal's repeat is listed as a duplicate, outside the budget)."""
    spec = tune.load_spec(_spec(tmp_path, seeds=[0], reports=1))
    name, env, method = tune.studies(spec)[0]
    assert tune.work(spec, name, env, method, trials=1, threads=1) == 1
    first = tune._study(spec, name).trials[0]
    assert tune.work(spec, name, env, method, trials=2, threads=1) == 2  # a fresh process, the same seed
    study = tune._study(spec, name)
    states = [t.state.name for t in study.trials]
    assert states == ["COMPLETE", "FAIL", "COMPLETE"] and study.trials[1].params == first.params
    assert study.trials[1].user_attrs["duplicate"] and study.trials[2].params != first.params
    # a journal written before duplicates failed: the repeat finished as a trial of its own
    import optuna

    study.add_trial(optuna.trial.create_trial(params=first.params, distributions=first.distributions,
                                              value=first.value, user_attrs=dict(first.user_attrs)))
    assert tune._finished(study) == 2
    summary = tune.study_summary(spec, name, env, method, trials=2)
    repeat = [t for t in summary["trials"] if t.get("duplicate_of") == 0]
    assert len(repeat) == 1 and not repeat[0]["within_budget"]
    assert summary["finished"] == 2 and summary["steps"] == sum(
        t.user_attrs["steps"] for t in study.trials if t.state.name == "COMPLETE" and t.number != repeat[0]["number"])


def test_a_searched_through_space_stops_drawing(tmp_path, monkeypatch):
    """Where every value has been tried, a worker stops after MAX_DUPLICATE_DRAWS repeats in a row."""
    monkeypatch.setattr(tune, "MAX_DUPLICATE_DRAWS", 3)
    path = _spec(tmp_path, seeds=[0], reports=1, space={"net_arch": {"choice": [[16]]}})
    spec = tune.load_spec(path)
    spec["methods"][0]["space"] = {}
    name, env, method = tune.studies(spec)[0]
    method = {**method, "space": {}}
    assert tune.work(spec, name, env, method, trials=2, threads=1) == 1
    assert [t.state.name for t in tune._study(spec, name).trials] == ["COMPLETE", "FAIL", "FAIL", "FAIL"]
