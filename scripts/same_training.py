"""Same training before and after a change: fixed-seed short runs whose weights and logs must not move.

``record OUT`` trains each of ``RUNS`` with the code on ``PYTHONPATH`` (a checkout of the commit before,
then of the one after) and writes, per run, the policy's torch ``state_dict`` tensors (``OUT/NAME.npz``)
and its Monitor CSV and safety.csv rows without their wall-clock column (``OUT/NAME.json``); ``compare A
B`` says, per run, whether every tensor is equal and every row the same (exit code 1 if any is not).

    PYTHONPATH=CHECKOUT python scripts/same_training.py record OUT   (~10 min on 2 cores)
    python scripts/same_training.py compare OUT_BEFORE OUT_AFTER
"""

from __future__ import annotations

import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

COMMON = {"env": "dualarm/Modular-v1", "seed": 0, "eval_freq": 0, "eval_episodes": 1, "checkpoint_freq": 0,
          "progress_bar": False}
RUNS = {  # kinematic Modular-v1 (its default mode)
    "ppo-shield-residual-actpen": {"algo": "ppo", "shield": "rnn", "residual": True, "residual_scale": 0.1,
                                   "action_penalty": 0.1, "timesteps": 16384},  # 512 steps per sub-env: episodes end
    "sac-penalty-end": {"algo": "sac", "shield": "none", "constraint": "penalty", "cost_weight": 1.0,
                        "max_tracking_error": 0.3, "timesteps": 3000},
    "sac-penalty-end-dummy": {"algo": "sac", "shield": "rnn", "constraint": "penalty", "max_tracking_error": 0.3,
                              "timesteps": 1200, "n_envs": 2, "vec_env": "dummy",
                              "hyperparams": {"learning_starts": 400}},
}


def _rows(path: Path, drop: str) -> list[list[str]]:
    """A CSV's rows (header included, ``#`` lines skipped) without column ``drop`` (wall-clock)."""
    lines = [line for line in path.read_text().splitlines() if line and not line.startswith("#")]
    rows = list(csv.reader(lines))
    keep = [i for i, name in enumerate(rows[0]) if name != drop] if rows else []
    return [[row[i] for i in keep] for row in rows]


def record(out: Path):
    from stable_baselines3 import PPO, SAC

    from train import run

    out.mkdir(parents=True, exist_ok=True)
    for name, config in RUNS.items():
        with tempfile.TemporaryDirectory() as log_dir:
            results = run({**COMMON, **config, "log_dir": log_dir})
            folder = Path(results["run_dir"])
            model = {"ppo": PPO, "sac": SAC}[config["algo"]].load(folder / "model.zip", device="cpu")
            tensors = {key: value.numpy() for key, value in model.policy.state_dict().items()}
            np.savez(out / f"{name}.npz", **tensors)
            logs = {path.name: _rows(path, "t") for path in sorted((folder / "monitor").glob("*.csv"))}
            logs["safety.csv"] = _rows(folder / "safety.csv", "")
            (out / f"{name}.json").write_text(json.dumps(logs))
        print(name, "recorded", flush=True)


def compare(a: Path, b: Path) -> int:
    failed = 0
    for name in RUNS:
        with np.load(a / f"{name}.npz") as x, np.load(b / f"{name}.npz") as y:
            same_weights = sorted(x) == sorted(y) and all(np.array_equal(x[k], y[k]) for k in x)
            n = len(x)
        logs_a, logs_b = (json.loads((d / f"{name}.json").read_text()) for d in (a, b))
        rows = sum(len(v) - 1 for k, v in logs_a.items() if k != "safety.csv")
        same_logs = logs_a == logs_b
        print(f"{name}: {n} tensors {'equal' if same_weights else 'DIFFER'}; {len(logs_a) - 1} Monitor CSVs "
              f"({rows} episodes) and safety.csv {'the same' if same_logs else 'DIFFER'}")
        failed += not (same_weights and same_logs)
    return int(failed > 0)


if __name__ == "__main__":
    if sys.argv[1] == "record":
        record(Path(sys.argv[2]))
    else:
        sys.exit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
