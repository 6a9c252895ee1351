"""Tiny trainings shared by the tests of train and of python -m evaluate agents: the CLI as users run it."""

import subprocess
import sys

ENV = ["--env", "dualarm/Modular-v0"]  # the env these tests were written for (python -m train's default: v1)
TINY = ["--timesteps", "300", "--eval-freq", "300", "--eval-episodes", "1", "--checkpoint-freq", "150",
        "--no-progress-bar"]
BC = ["--pretrain", "bc", "--bc-steps", "300", "--bc-epochs", "5"]
RUNS = {  # (algo, shield) -> extra CLI arguments
    ("ppo", "none"): ["--n-envs", "2", "-p", "n_steps=64", "-p", "batch_size=64", *BC],
    ("ppo", "rnn"): ["--n-envs", "1", "-p", "n_steps=128", "-p", "batch_size=64"],
    ("sac", "none"): ["--n-envs", "1", "-p", "learning_starts=100", "-p", "buffer_size=2000", *BC],
}
COST_COLUMNS = {"cost", "cost_collision", "cost_joint_limit", "shield_correction", "ep_cost", "ep_collisions",
                "ep_joint_limit_violations", "ep_shield_correction", "ep_shield_interventions"}


def run_dir(root, algo, shield):
    bc = "-bc" if "--pretrain" in RUNS.get((algo, shield), []) else ""
    return root / algo / f"Modular-v0_{shield}{bc}_s0"


def train_runs(root):
    """The three RUNS trainings into ``root``, as concurrent subprocesses; ``root``."""
    procs = [subprocess.Popen([sys.executable, "-m", "train", "--algo", algo, "--shield", shield, "--seed", "0",
                               "--log-dir", str(root), *ENV, *TINY, *extra], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
             for (algo, shield), extra in RUNS.items()]
    for proc in procs:
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0, out
    return root
