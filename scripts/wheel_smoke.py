"""Check an installed dualarm (a built wheel, not ``pip install -e``) from a folder outside the repository.

    python -m venv /tmp/wheel-venv && . /tmp/wheel-venv/bin/activate
    pip install torch==2.13.0 && pip install "$(ls dist/dualarm-*.whl)[train,mujoco]"
    cd "$(mktemp -d)" && python /path/to/dualarm/scripts/wheel_smoke.py

It fails (exit status 1, naming the check) unless: every package is imported from the installation, not
from a source tree; the package data is installed (URDFs, Baxter's torso and pedestal pieces, the
hyperparameter, sweep and tuning files); ``gym.make`` of every registered id (``dualarm_env.ENV_IDS`` and
``TRACK_IDS``) resets and steps; a shielded env steps; ``gymnasium.make_vec`` gives the batched vector env
and steps; ``python -m evaluate --help`` runs; and a 256-step ``python -m train`` (the default env, PPO)
writes its run folder. Prints each check's time: most of it is numba compiling the kernels of a fresh
installation (cached in the installation for the checks after).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("dualarm_env", "planners", "train", "evaluate")
# package -> glob patterns of its data files, and how many of each at least
DATA = {"dualarm_env": {"assets/*.urdf": 2, "assets/baxter/*.obj": 14},
        "train": {"hyperparams/*.yml": 3, "sweeps/*.yml": 3, "tuning/*.yml": 2}}


def _installed():
    import importlib

    for name in PACKAGES:
        path = Path(importlib.import_module(name).__file__).resolve()
        if REPO in path.parents or "site-packages" not in path.parts:
            raise RuntimeError(f"{name} is imported from {path}, not from the installation")


def _data():
    for package, patterns in DATA.items():
        root = Path(str(resources.files(package)))
        for pattern, least in patterns.items():
            found = sorted(root.glob(pattern))
            if len(found) < least:
                raise RuntimeError(f"{package}/{pattern}: {len(found)} files installed, expected >= {least}")


def _every_id():
    import gymnasium as gym

    import dualarm_env

    ids = (*dualarm_env.ENV_IDS, *dualarm_env.TRACK_IDS)
    if len(ids) < 7:
        raise RuntimeError(f"expected the 4 robot ids and 3 tracks, got {ids}")
    for env_id in ids:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=0)
        if obs.shape != env.observation_space.shape:
            raise RuntimeError(f"{env_id}: reset gave shape {obs.shape}")
        env.step(env.action_space.sample())
        env.close()


def _shielded():
    import gymnasium as gym

    env = gym.make("dualarm/Modular-v1", shield="rnn")
    env.reset(seed=0)
    *_, info = env.step(env.action_space.sample())
    if not info["shield_feasible"] or "shield_correction" not in info:
        raise RuntimeError(f"unexpected shield info {info}")
    env.close()


def _vector():
    import gymnasium as gym
    import numpy as np

    envs = gym.make_vec("dualarm/Modular-v1", num_envs=2, vectorization_mode="vector_entry_point")
    if not envs.unwrapped.compiled:
        raise RuntimeError("make_vec did not give the compiled vector env")
    obs, _ = envs.reset(seed=0)
    obs, *_ = envs.step(np.zeros((2, *envs.single_action_space.shape)))
    if obs.shape != (2, *envs.single_observation_space.shape):
        raise RuntimeError(f"make_vec stepped to shape {obs.shape}")
    envs.close()


def _module(*args: str, cwd: str | None = None):
    """``python -m ARGS`` in this interpreter; a RuntimeError with the end of its output if it fails."""
    done = subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=900,
                          check=False)
    if done.returncode:
        raise RuntimeError(f"python -m {' '.join(args)} exited with {done.returncode}:\n"
                           f"{(done.stdout + done.stderr)[-3000:]}")


def _evaluate_help():
    _module("evaluate", "--help")


def _train():
    with tempfile.TemporaryDirectory() as folder:
        _module("train", "--timesteps", "256", "--eval-episodes", "1", "--no-progress-bar", "--log-dir", folder,
                cwd=folder)
        models = list(Path(folder).glob("*/*/model.zip"))
        if len(models) != 1:
            raise RuntimeError(f"expected one run folder with model.zip under {folder}, got {models}")


CHECKS = (
    ("packages imported from the installation", _installed),
    ("package data", _data),
    ("gym.make, reset and step on every registered id", _every_id),
    ("one shielded step", _shielded),
    ("gymnasium.make_vec (the batched vector env)", _vector),
    ("python -m evaluate --help", _evaluate_help),
    ("python -m train, 256 steps", _train),
)


def main() -> int:
    for name, function in CHECKS:
        start = time.perf_counter()
        try:
            function()
        except Exception as error:  # noqa: BLE001 - any failure fails the smoke check, named
            print(f"FAILED {name}: {type(error).__name__}: {error}", file=sys.stderr)
            return 1
        print(f"ok  {name} ({time.perf_counter() - start:.1f} s)", flush=True)
    print("the installed dualarm works")
    return 0


if __name__ == "__main__":
    sys.exit(main())
