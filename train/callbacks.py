"""Training callbacks: safety counters (first-class: the headline of safe RL), fixed-seed evaluation and a
single overwritten checkpoint for resuming."""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from dualarm_env.safety import COUNT_NAMES, KINDS
from train.run_folder import SAFETY_COLUMNS, read_safety_csv

__all__ = ["SAFETY_COLUMNS", "FixedSeedEval", "LastCheckpoint", "SafetyCallback", "read_safety_csv"]


class SafetyCallback(BaseCallback):
    """Counts the violations of every kind (``dualarm_env.safety.KINDS``: collisions, joint-limit violations,
    body and obstacle collisions) and the shield interventions of finished training episodes.

    Reads the ``ep_*`` sums that ``EpisodeSafety`` puts in the final info; logs ``safety/*`` to TensorBoard
    and appends a row to ``safety.csv`` per finished episode, as it finishes. Continues the totals of an
    existing file (one made before a kind existed is rewritten with its column, at 0).
    """

    def __init__(self, path, verbose: int = 0):
        super().__init__(verbose)
        self.path = Path(path)
        start = read_safety_csv(self.path)
        self.episodes = start["episodes"]
        self.counts = {name: start[f"total_{name}"] for name in _NAMES}
        self.interventions = start["total_shield_interventions"]
        self._rows = [] if self.path.exists() else [SAFETY_COLUMNS]
        if self.path.exists():
            _upgrade(self.path)

    @property
    def collisions(self) -> int:
        return self.counts[COUNT_NAMES["collision"]]

    @property
    def limits(self) -> int:
        return self.counts[COUNT_NAMES["joint_limit"]]

    def _row(self):
        return (self.num_timesteps, self.episodes, *self.counts.values(), self.interventions)

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" not in info:  # Monitor marks a finished episode
                continue
            self.episodes += 1
            for name in _NAMES:
                self.counts[name] += int(info.get(f"ep_{name}", 0))
                self.logger.record_mean(f"safety/ep_{name}", info.get(f"ep_{name}", 0))
            self.interventions += int(info["ep_shield_interventions"])
            self.logger.record_mean("safety/ep_shield_interventions", info["ep_shield_interventions"])
            self.logger.record_mean("safety/ep_shield_correction", info["ep_shield_correction"])
            self._rows.append(self._row())
        self._write_rows()  # at once: a checkpoint's progress record covers every finished episode
        for name, count in self.counts.items():
            self.logger.record(f"safety/total_{name}", count)
        self.logger.record("safety/total_shield_interventions", self.interventions)
        self.logger.record("safety/episodes", self.episodes)
        return True

    def _write_rows(self):
        if not self._rows:
            return
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerows(self._rows)
        self._rows = []

    def _on_training_end(self):  # a last row at the final timestep, so the file covers the whole budget
        self._rows.append(self._row())
        self._write_rows()

    def totals(self) -> dict:
        return {"episodes": self.episodes, **{f"train_{name}": count for name, count in self.counts.items()},
                "train_shield_interventions": self.interventions}


_NAMES = tuple(COUNT_NAMES[kind] for kind in KINDS)


def _upgrade(path: Path):
    """Rewrite a safety.csv whose header is not ``SAFETY_COLUMNS`` (a run made before a violation kind
    existed) with every column, the missing ones at 0, so that the rows appended after it line up."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
        header = tuple(rows[0].keys()) if rows else None
    if header is None or header == SAFETY_COLUMNS:
        return
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(SAFETY_COLUMNS)
        writer.writerows([row.get(k) or 0 for k in SAFETY_COLUMNS] for row in rows)


class FixedSeedEval(EvalCallback):
    """EvalCallback that reseeds the eval env before every evaluation: the same tasks each time, so the
    learning curve measures the policy and not the draw. ``evaluate_now()`` forces one evaluation. Its env
    (``train.core``) draws training tasks (``task_split="train"``): the evaluation tasks are held out for
    ``python -m evaluate agents``, which no training-time evaluation sees."""

    def __init__(self, *args, seed: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        self.seed = seed

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(self.seed)
        return super()._on_step()

    def evaluate_now(self, model):
        self.init_callback(model)
        self.n_calls = 0  # 0 % eval_freq == 0
        self._on_step()


class LastCheckpoint(CheckpointCallback):
    """CheckpointCallback that overwrites one ``{prefix}_last`` checkpoint (a SAC replay buffer is ~80 MB:
    one per save would fill the disk). ``save_now()`` forces a save.

    Each save writes ``*_last.partial.*`` files and only then renames them over the checkpoint, the model
    last: a run killed mid-save (a sweep's job can end at any moment) keeps its previous, whole checkpoint
    instead of a truncated zip that no resume can load. With the model goes ``{prefix}_progress_last.json``:
    its timesteps, the run's wall-clock so far (``wall_offset``, the time of earlier chunks and BC, plus
    this chunk's), the line count of every file in ``monitor_dir`` and ``record`` (the run's BC record),
    so that a resume can drop what a killed chunk logged after its checkpoint (``RunFolder.roll_back_logs``)."""

    PARTIAL = ".partial"

    def __init__(self, *args, monitor_dir=None, wall_offset: float = 0.0, record: dict | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.monitor_dir, self.wall_offset, self._start = monitor_dir, wall_offset, time.perf_counter()
        self.record = record or {}

    def _checkpoint_path(self, checkpoint_type: str = "", extension: str = "") -> str:
        return os.path.join(self.save_path, f"{self.name_prefix}_{checkpoint_type}last{self.PARTIAL}.{extension}")

    def _write_progress(self):
        logs = sorted(Path(self.monitor_dir).glob("*.csv")) if self.monitor_dir else []
        progress = {**self.record, "timesteps": int(self.num_timesteps),
                    "wall_time": round(self.wall_offset + time.perf_counter() - self._start, 2),
                    "log_lines": {path.name: _line_count(path) for path in logs}}
        Path(self._checkpoint_path("progress_", "json")).write_text(json.dumps(progress))

    def _on_step(self) -> bool:
        saving = self.n_calls % self.save_freq == 0
        if saving:
            os.makedirs(self.save_path, exist_ok=True)
            self._write_progress()
        result = super()._on_step()
        if saving:
            written = sorted(Path(self.save_path).glob(f"{self.name_prefix}_*last{self.PARTIAL}.*"),
                             key=lambda path: path.suffix == ".zip")  # the model, which marks a checkpoint, last
            for path in written:
                os.replace(path, path.with_name(path.name.replace(self.PARTIAL, "")))
        return result

    def save_now(self, model):
        self.init_callback(model)
        self.n_calls = 0
        self._on_step()


def _line_count(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in f)
