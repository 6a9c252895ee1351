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
    local = _sweep(_spec(tmp_path, "local.yml"), "--workers", "2")
    assert local.returncode == 0, local.stderr
    assert "[2/2]" in local.stdout and "trained" in local.stdout
    ray = _sweep(_spec(tmp_path, "ray.yml"), "--backend", "ray", "--workers", "2")
    assert ray.returncode == 0, ray.stderr[-2000:]
    a, b = _returns(tmp_path / "local"), _returns(tmp_path / "ray")
    assert len(a) == 2 and a == b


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
])
def test_bad_sweep_files_fail_before_any_trial(text, match, tmp_path):
    spec = tmp_path / "bad.yml"
    spec.write_text(text)
    out = _sweep(spec)
    assert out.returncode == 2 and match in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_the_shipped_sweep_files_resolve():
    """Every file in train/sweeps/ names valid trials (the benchmark's grids: 10 methods x 3 seeds, shielded
    PPO with early termination as an 11th; on the modular robot the residual at scale 1, on Baxter the cost
    methods and shielded SAC with early termination too)."""
    from pathlib import Path

    from train.sweep import load_spec, trials

    files = sorted((Path(__file__).resolve().parents[1] / "train" / "sweeps").glob("*.yml"))
    counts = {f.stem: len(trials(load_spec(f))) for f in files}
    assert counts == {"modular": 36, "baxter": 42, "readme_small": 12, "tracks_dynamic": 20}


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
