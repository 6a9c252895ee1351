"""python -m train sweep: the grid of a YAML file, local and on Ray Tune, resumable."""

import json
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("stable_baselines3")


def _spec(tmp_path, name="sweep.yml", seeds=(0, 1), budget=256):
    spec = tmp_path / name
    spec.write_text(f"""
log_dir: {tmp_path / name.replace('.yml', '')}
envs: [dualarm/Modular-v0]
seeds: {list(seeds)}
methods:
  - {{algo: ppo, n_envs: 1, hyperparams: {{n_steps: 64, batch_size: 64}}}}
budgets: {{ppo: {budget}}}
overrides: {{eval_freq: 128, eval_episodes: 1, checkpoint_freq: 64}}
""")
    return spec


def _returns(log_dir):
    return {p.parent.name: json.loads(p.read_text())["final_eval_return"]
            for p in sorted(log_dir.glob("ppo/*/results.json"))}


def _sweep(spec, *extra, timeout=600):
    return subprocess.run([sys.executable, "-m", "train", "sweep", str(spec), *extra], capture_output=True, check=False,
                          text=True, timeout=timeout)


@pytest.mark.xdist_group("ray")  # one local Ray instance at a time (they share a temp dir)
def test_local_and_ray_sweeps_give_identical_results(tmp_path):
    pytest.importorskip("ray")
    local = _sweep(_spec(tmp_path, "local.yml", seeds=(1,)), "--workers", "1")  # one trial: Ray's start-up is the cost
    assert local.returncode == 0, local.stderr
    assert "[1/1]" in local.stdout and "trained" in local.stdout
    ray = _sweep(_spec(tmp_path, "ray.yml", seeds=(1,)), "--backend", "ray", "--workers", "1")
    assert ray.returncode == 0, ray.stderr[-2000:]
    a, b = _returns(tmp_path / "local"), _returns(tmp_path / "ray")
    assert len(a) == 1 and a == b


def test_a_killed_sweep_resumes_without_redoing_finished_trials(tmp_path):
    spec = _spec(tmp_path, "kill.yml", budget=2048)
    root = tmp_path / "kill"
    proc = subprocess.Popen([sys.executable, "-m", "train", "sweep", str(spec), "--workers", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    deadline = time.time() + 300
    while time.time() < deadline and len(list(root.glob("ppo/*/results.json"))) < 1:
        time.sleep(0.2)
    # the first trial is done; the second has started: kill the whole tree mid-run
    while time.time() < deadline and not list(root.glob("ppo/*_s1/checkpoints/model_last.zip")):
        time.sleep(0.1)
    import os

    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = _returns(root)
    assert list(finished) == ["Modular-v0_none_s0"], finished
    first = (root / "ppo/Modular-v0_none_s0/results.json").stat().st_mtime
    again = _sweep(spec, "--workers", "1")
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr
    assert "skipped" in again.stdout and ("resumed" in again.stdout or "trained" in again.stdout)
    assert (root / "ppo/Modular-v0_none_s0/results.json").stat().st_mtime == first  # not redone
    assert set(_returns(root)) == {"Modular-v0_none_s0", "Modular-v0_none_s1"}


@pytest.mark.parametrize("text, match", [
    ("envs: []\nseeds: [0]\nmethods: [{algo: ppo}]", "'envs' must be a non-empty list"),
    ("envs: [dualarm/Modular-v0]\nseeds: [0]\nmethods: [{algo: ppo}]\nbogus: 1", "unknown keys"),
    ("envs: [dualarm/Modular-v0]\nseeds: [0]\nmethods: [{algo: dqn}]", "algo must be one of"),
    ("envs: [dualarm/Modular-v0]\nseeds: [0]\nmethods: [{algo: ppo, seeds: []}]", "'seeds' must be a non-empty list"),
    ("envs: [dualarm/Modular-v0]\nseeds: [0]\nmethods: [{algo: ppo, seeds: [0.5]}]", "list of ints"),
])
def test_bad_sweep_files_fail_before_any_trial(text, match, tmp_path):
    spec = tmp_path / "bad.yml"
    spec.write_text(text)
    out = _sweep(spec)
    assert out.returncode == 2 and match in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_the_shipped_sweep_files_resolve():
    """Every file in train/sweeps/ names valid trials (the benchmark's grids: 10 methods x 3 seeds, shielded
    PPO with early termination as an 11th; on the modular robot the residual at scale 1, on Baxter the cost
    methods and shielded SAC with early termination too; on each v1 id, 10 groups x 10 seeds)."""
    from pathlib import Path

    from train.sweep import load_spec, trials

    files = sorted((Path(__file__).resolve().parents[1] / "train" / "sweeps").glob("*.yml"))
    counts = {f.stem: len(trials(load_spec(f))) for f in files}
    assert counts == {"modular": 36, "baxter": 42, "readme_small": 12, "tracks_dynamic": 40, "tracks_crossing": 20,
                      "modular_v1": 100, "baxter_v1": 100}


def test_the_documented_sweep_paths_work_from_any_folder(tmp_path, monkeypatch):
    """``train/sweeps/NAME.yml`` as the docs write it is the shipped file from a folder without it (a wheel
    install, another working folder); a missing file is still an error naming the path."""
    from pathlib import Path

    from train.sweep import load_spec, packaged

    monkeypatch.chdir(tmp_path)
    shipped = Path(__file__).resolve().parents[1] / "train" / "sweeps" / "modular_v1.yml"
    assert packaged(Path("train/sweeps/modular_v1.yml")) == shipped
    assert load_spec("train/sweeps/modular_v1.yml") == load_spec(shipped)
    (tmp_path / "train" / "sweeps").mkdir(parents=True)
    (tmp_path / "train" / "sweeps" / "modular_v1.yml").write_text("envs: [dualarm/Modular-v1]\nseeds: [7]\n"
                                                                   "methods: [{algo: ppo}]\n")
    assert load_spec("train/sweeps/modular_v1.yml")["seeds"] == [7]  # a file here comes first
    with pytest.raises(ValueError, match="sweep file train/sweeps/nothing.yml does not exist"):
        load_spec("train/sweeps/nothing.yml")


def test_a_failing_trial_is_reported_and_the_others_go_on(tmp_path):
    spec = tmp_path / "fail.yml"
    spec.write_text(f"""
log_dir: {tmp_path / 'fail'}
envs: [dualarm/Modular-v0]
seeds: [0]
methods:
  - {{algo: ppo, n_envs: 1, hyperparams: {{n_steps: 64, batch_size: 1}}}}
  - {{algo: ppo, n_envs: 1, constraint: penalty, hyperparams: {{n_steps: 64, batch_size: 64}}}}
budgets: {{ppo: 128}}
overrides: {{eval_freq: 128, eval_episodes: 1, checkpoint_freq: 64}}
""")
    out = _sweep(spec, "--workers", "2")
    assert out.returncode == 1
    assert "failed" in out.stdout and "trained" in out.stdout
    assert "run the same command again" in out.stderr
    assert len(list((tmp_path / "fail").glob("ppo/*/results.json"))) == 1


def test_a_method_s_own_seeds_replace_the_file_s(tmp_path):
    from train.sweep import load_spec, trials

    spec = tmp_path / "seeds.yml"
    spec.write_text("envs: [dualarm/Modular-v1]\nseeds: [0, 1, 2]\n"
                    "methods: [{algo: ppo}, {algo: sac, seeds: [5, 6]}]\nbudgets: {ppo: 1000, sac: 500}\n")
    got = [(cfg.get("algo"), cfg["seed"], cfg["timesteps"]) for cfg in trials(load_spec(spec))]
    assert got == [("ppo", 0, 1000), ("ppo", 1, 1000), ("ppo", 2, 1000), ("sac", 5, 500), ("sac", 6, 500)]
    assert all("seeds" not in cfg for cfg in trials(load_spec(spec)))


def test_skip_evaluated_leaves_out_the_trials_a_benchmark_file_records(tmp_path):
    """--skip-evaluated: a trial is recorded when its env, group and seed have a run trained to its budget; a
    run short of the budget, another seed or another group is trained."""
    from train.sweep import evaluated, load_spec, trials

    spec = tmp_path / "grid.yml"
    spec.write_text(f"log_dir: {tmp_path / 'grid'}\nenvs: [dualarm/Modular-v1]\nseeds: [0, 1, 2]\n"
                    "methods: [{algo: ppo, shield: rnn}, {algo: bc}]\nbudgets: {ppo: 1000}\n")
    runs = [{"env": "dualarm/Modular-v1", "group": "ppo / shield rnn", "seed": 0, "timesteps": 1000.0},
            {"env": "dualarm/Modular-v1", "group": "ppo / shield rnn", "seed": 1, "timesteps": 600.0},
            {"env": "dualarm/Modular-v0", "group": "ppo / shield rnn", "seed": 2, "timesteps": 1000.0},
            {"env": "dualarm/Modular-v1", "group": "bc / shield none", "seed": 2, "timesteps": 0.0}]
    path = tmp_path / "rl_benchmark.json"
    path.write_text(json.dumps({"runs": runs}))
    assert evaluated(trials(load_spec(spec)), path) == [True, False, False, False, False, True]
    with pytest.raises(ValueError, match="--skip-evaluated .*missing.json is not a file"):
        evaluated(trials(load_spec(spec)), tmp_path / "missing.json")


def test_the_plan_s_side_by_side_factors_are_the_measured_ones():
    """SIDE_BY_SIDE (two single-thread runs at once against one alone) is what docs/results/speed.json's
    ``train`` key measured, to two decimals, for each algorithm it times."""
    from pathlib import Path

    from train.compute_plan import SIDE_BY_SIDE

    rows = json.loads((Path(__file__).parents[1] / "docs/results/speed.json").read_text())["train"]["rows"]
    measured = {row["algo"]: row["x_alone"] for row in rows.values() if "x_alone" in row}
    assert set(measured) == {"ppo", "sac"}
    assert {algo: SIDE_BY_SIDE[algo] for algo in measured} == {algo: round(x, 2) for algo, x in measured.items()}


def test_the_compute_plan_takes_rate_fixed_and_evaluation_costs_from_the_probes(monkeypatch):
    """A run that learns for steps / 800 + 3 s per evaluation and spends 12 s outside learning plus a final
    evaluation of 3 s whose length varies with the policy: the plan recovers each part from the learning times
    and totals a 1M-step run with 20 evaluations and its final one, two seeds side by side."""
    from train import compute_plan

    long = compute_plan.PROBES["ppo"][1]

    def fake(cfg, timesteps=None, eval_freq=None, **_):
        steps = timesteps or cfg["timesteps"]
        evaluations = steps // eval_freq if eval_freq else 0
        learning = steps / 800 + 3.0 * evaluations
        final = 3.0 + (40.0 if steps == long else 0.0)
        return 12.0 + learning + final, learning

    monkeypatch.setattr(compute_plan, "wall_clock", fake)
    cfg = {"env": "dualarm/Modular-v1", "algo": "ppo", "seed": 0, "timesteps": 1_000_000, "eval_freq": 50_000}
    row = compute_plan.measure(cfg, seeds=2)
    assert row["steps_per_s"] == pytest.approx(800)  # the long probe's 40 s longer final evaluation is no rate
    assert row["fixed_s"] == pytest.approx(12.0 + 3.0) and row["eval_s"] == pytest.approx(3.0)
    assert row["evaluations"] == 20
    assert row["hours_per_run"] == pytest.approx((1_000_000 / 800 + 12 + 3 + 60) / 3600)
    assert row["hours_all_seeds_two_at_once"] == pytest.approx(2 * row["hours_per_run"] / compute_plan.SIDE_BY_SIDE["ppo"])
    from train.resolved import resolve

    bare = {"env": "dualarm/Modular-v1", "algo": "ppo", "seed": 0}  # no budget given: the run's own, and its eval_freq
    row = compute_plan.measure(bare, seeds=1)
    assert row["budget_steps"] == resolve(bare).timesteps and row["evaluations"] == resolve(bare).timesteps // 10_000
    assert [(cfg["seed"], n) for cfg, n in compute_plan.groups([{**cfg, "seed": s} for s in range(3)] +
                                                               [{**cfg, "algo": "sac", "seed": 0}])] == [(0, 3), (0, 1)]
    monkeypatch.setattr(compute_plan, "wall_clock",
                        lambda cfg, timesteps=None, **_: (30.0, 20.0 - (timesteps or 0) / 1e6))
    with pytest.raises(RuntimeError, match="too close to time a rate"):  # noise larger than the probes' difference
        compute_plan.measure(cfg, seeds=2)


def test_a_plan_keeps_the_groups_its_file_has_timed_and_resumes_after_a_stop(tmp_path, monkeypatch):
    """A group the plan file already holds is not timed again: more seeds re-total it, and a plan stopped in
    its second group resumes there with the first group's row as it was."""
    from train import compute_plan

    timed = []

    def fake(cfg, seeds):
        if cfg["algo"] == "sac" and fail:
            raise KeyboardInterrupt
        timed.append(cfg["algo"])
        return {"env": cfg["env"], "method": {k: v for k, v in cfg.items() if k not in ("env", "seed", "log_dir")},
                "algo": cfg["algo"], "seeds": seeds, "steps_per_s": 100.0, "hours_per_run": 0.5,
                "hours_all_seeds_two_at_once": seeds * 0.5 / compute_plan.SIDE_BY_SIDE[cfg["algo"]]}

    monkeypatch.setattr(compute_plan, "measure", fake)
    out = tmp_path / "plan.json"
    ppo, sac = ({"env": "dualarm/Modular-v1", "algo": algo, "timesteps": 1000} for algo in ("ppo", "sac"))
    fail = True
    with pytest.raises(KeyboardInterrupt):
        compute_plan.plan([{**ppo, "seed": s} for s in range(2)] + [{**sac, "seed": 0}], out, print_=lambda _: None)
    stopped = json.loads(out.read_text())
    assert not stopped["complete"] and [row["algo"] for row in stopped["rows"]] == ["ppo"] and timed == ["ppo"]
    fail = False
    done = compute_plan.plan([{**ppo, "seed": s} for s in range(2)] + [{**sac, "seed": 0}], out, print_=lambda _: None)
    assert timed == ["ppo", "sac"] and done["complete"] and done["rows"][0] == stopped["rows"][0]
    more = compute_plan.plan([{**ppo, "seed": s} for s in range(2)] + [{**sac, "seed": s} for s in range(10)], out,
                             print_=lambda _: None)
    assert timed == ["ppo", "sac"] and more["rows"][1]["seeds"] == 10 and more["runs"] == 12
    assert more["total_hours"] == pytest.approx(2 * 0.5 / compute_plan.SIDE_BY_SIDE["ppo"] +
                                                10 * 0.5 / compute_plan.SIDE_BY_SIDE["sac"])
    assert json.loads(out.read_text()) == json.loads(json.dumps(more))
    compute_plan.plan([{**ppo, "seed": 0, "timesteps": 2000}], out, print_=lambda _: None)  # another budget: timed
    assert timed == ["ppo", "sac", "ppo"]


def test_plan_times_a_sweep_s_groups_without_training_its_grid(tmp_path, monkeypatch):
    from train import compute_plan
    from train.sweep import main

    monkeypatch.setattr(compute_plan, "PROBES", {"ppo": (128, 128 + 64 * 48)})  # 48 updates more: seconds apart
    spec = _spec(tmp_path, "plan.yml", seeds=(0, 1), budget=100_000)
    out = tmp_path / "plan.json"
    page = tmp_path / "page.md"
    page.write_text(f"text\n<!-- plan table {out.as_posix()} -->\nold\n<!-- /plan table -->\nafter\n")
    assert main([str(spec), "--plan", "--plan-json", str(out), "--readme", str(page)]) == 0
    plan = json.loads(out.read_text())
    assert page.read_text() == "\n".join(["text", f"<!-- plan table {out.as_posix()} -->",
                                           *compute_plan.plan_table(plan), "<!-- /plan table -->", "after", ""])
    (row,) = plan["rows"]
    assert row["seeds"] == 2 and row["steps_per_s"] > 0 and row["evaluations"] == 100_000 // 128
    assert plan["runs"] == 2 and plan["provenance"]["commit"]
    assert not list((tmp_path / "plan").rglob("*.json"))  # the grid's log_dir: nothing of the grid was trained
    bad = _sweep(spec, "--plan-json", str(out))
    assert bad.returncode == 2 and "--plan-json needs --plan" in bad.stderr
    bad = _sweep(spec, "--plan", "--readme", str(page))
    assert bad.returncode == 2 and "--readme needs --plan-json PATH" in bad.stderr
