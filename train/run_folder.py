"""``RunFolder(path)``: the one owner of a run folder's layout and of every reader and writer of its files,
so that training (which writes them) and evaluation (which reads them) cannot parse them two ways.

    {log_dir}/{algo}/{envname}_{method tag}_s{seed}/     RunFolder.of(cfg); RunFolder.find(log_dir)
        config.yml  command.txt  results.json          config(), write_config(), commands(), results()
        model.zip  [vecnormalize.pkl]  best_model.zip  the final (and best) model; normalizer()
        evaluations.npz                                evaluations(), evaluation_curve()
        monitor/{rank}.monitor.csv                     monitor(): every episode, parsed once
        safety.csv                                     safety(), safety_rows(), violation_curve()
        checkpoints/model_last.zip (+ _progress, ...)  checkpoint_progress(), roll_back_logs()
        tb/  evaluation.json                           TensorBoard logs; python -m evaluate agents' cache
"""

from __future__ import annotations

import csv
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from dualarm_env.safety import COUNT_NAMES, KINDS

VIOLATION_TOTALS = tuple(f"total_{COUNT_NAMES[kind]}" for kind in KINDS)  # one column per violation kind
SAFETY_COLUMNS = ("timesteps", "episodes", *VIOLATION_TOTALS, "total_shield_interventions")


def read_safety_csv(path) -> dict:
    """The last row of a safety.csv as ints (zeros when the file is absent or empty; a column a file made
    before that kind existed lacks reads 0)."""
    totals = dict.fromkeys(SAFETY_COLUMNS, 0)
    if Path(path).exists():
        with open(path) as f:
            rows = list(csv.DictReader(f))
        if rows:
            totals = {k: int(float(rows[-1].get(k) or 0)) for k in SAFETY_COLUMNS}
    return totals


@dataclass(frozen=True)
class MonitorLog:
    """The training episodes of every Monitor CSV of a run, in file (rank) order then line order:
    ``returns`` (r), ``lengths`` (l), ``times`` (t: s since the env's start), ``ranks`` (the file's env) and
    ``extra``: every further column (``core.MONITOR_KEYS``), as floats where the column is numeric."""

    returns: np.ndarray
    lengths: np.ndarray
    times: np.ndarray
    ranks: np.ndarray
    extra: dict

    def __len__(self) -> int:
        return len(self.returns)


def read_monitor(paths) -> MonitorLog:
    """The Monitor CSVs ``paths`` (rank i: the i-th), parsed: ``#`` lines and a header repeated by a resumed
    run are skipped; a row with a missing field (a file cut short) is a ValueError naming file and line."""
    rows, ranks, header = [], [], None
    for rank, path in enumerate(paths):
        with open(path, newline="") as f:
            lines = [(n, line) for n, line in enumerate(f, 1) if line.strip() and not line.startswith("#")]
        file_header = None
        for n, fields in zip((n for n, _ in lines), csv.reader(line for _, line in lines)):
            if file_header is None:  # the file's header line
                file_header, header = fields, header or fields
                continue
            if fields == file_header:  # repeated by a resumed run
                continue
            if len(fields) != len(file_header):
                raise ValueError(f"{path}:{n}: {len(fields)} fields, the header has {len(file_header)} "
                                 f"({','.join(file_header)}): the file was cut short")
            rows.append(dict(zip(file_header, fields)))
            ranks.append(rank)
    extra = {}
    for key in [k for k in (header or []) if k not in ("r", "l", "t")]:
        values = [row[key] for row in rows]
        try:
            extra[key] = np.array(values, dtype=float)
        except ValueError:  # e.g. termination_reason
            extra[key] = np.array(values, dtype=str)
    return MonitorLog(returns=np.array([float(row["r"]) for row in rows]),
                      lengths=np.array([int(row["l"]) for row in rows], dtype=int),
                      times=np.array([float(row["t"]) for row in rows]), ranks=np.array(ranks, dtype=int),
                      extra=extra)


def checkpoint_progress(checkpoint: Path) -> dict:
    """The progress record saved with ``checkpoint`` (``callbacks.LastCheckpoint``); for a checkpoint
    written before the record existed, its timesteps from the model zip alone."""
    checkpoint = Path(checkpoint)
    record = checkpoint.with_name(checkpoint.name.replace("_last.zip", "_progress_last.json"))
    if record.exists():
        return json.loads(record.read_text())
    with zipfile.ZipFile(checkpoint) as archive:
        return {"timesteps": int(json.loads(archive.read("data"))["num_timesteps"])}


class RunFolder:
    """One run's folder: its paths (attributes named after the files) and the readers and writers of its
    files. Reading a file that is absent gives an empty result for the Monitor CSVs, safety.csv and
    evaluations.npz, else a FileNotFoundError naming the folder."""

    CHECKPOINT_PREFIX = "model"

    def __init__(self, path):
        self.path = Path(path)
        self.config_file = self.path / "config.yml"
        self.command_file = self.path / "command.txt"
        self.results_file = self.path / "results.json"
        self.model = self.path / "model.zip"
        self.vecnormalize = self.path / "vecnormalize.pkl"
        self.best_model = self.path / "best_model.zip"
        self.evaluations_file = self.path / "evaluations.npz"
        self.monitor_dir = self.path / "monitor"
        self.safety_file = self.path / "safety.csv"
        self.checkpoints = self.path / "checkpoints"
        self.checkpoint = self.checkpoints / f"{self.CHECKPOINT_PREFIX}_last.zip"
        self.checkpoint_replay_buffer = self.checkpoints / f"{self.CHECKPOINT_PREFIX}_replay_buffer_last.pkl"
        self.checkpoint_vecnormalize = self.checkpoints / f"{self.CHECKPOINT_PREFIX}_vecnormalize_last.pkl"
        self.tb = self.path / "tb"
        self.evaluation_cache_file = self.path / "evaluation.json"

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, RunFolder) and self.path == other.path

    def __hash__(self) -> int:
        return hash(self.path)

    @classmethod
    def of(cls, cfg) -> RunFolder:
        """``{log_dir}/{algo}/{envname}_{method}_s{seed}`` of a ``ResolvedConfig`` (or a config dict, its
        missing keys at their defaults): envname without the ``dualarm/`` prefix, method ``cfg.method.tag``."""
        from train.resolved import ResolvedConfig

        cfg = ResolvedConfig.stored(cfg) if isinstance(cfg, Mapping) else cfg
        envname = cfg.env.split("/")[-1]
        return cls(Path(cfg.log_dir) / cfg.algo / f"{envname}_{cfg.method.tag}_s{cfg.seed}")

    @classmethod
    def find(cls, root) -> list[RunFolder]:
        """Every ``root/*/*/`` folder holding config.yml and model.zip (a finished run), sorted."""
        return [cls(path.parent) for path in sorted(Path(root).glob("*/*/config.yml"))
                if (path.parent / "model.zip").exists()]

    # ---- config, command, results ------------------------------------------------------------------
    def _need(self, path: Path) -> Path:
        if not path.is_file():
            raise FileNotFoundError(f"run folder {self.path} has no {path.name}")
        return path

    def config(self) -> dict:
        """config.yml: the resolved config the run trained with."""
        return yaml.safe_load(self._need(self.config_file).read_text())

    def run_config(self):
        """config.yml as a ``ResolvedConfig`` (``ResolvedConfig.stored``: an older run's missing keys at
        their defaults, not validated again)."""
        from train.resolved import ResolvedConfig

        return ResolvedConfig.stored(self.config())

    def write_config(self, cfg):
        """config.yml: a ``ResolvedConfig`` (or dict) in its field order, without ``command`` (that goes
        to command.txt)."""
        self.path.mkdir(parents=True, exist_ok=True)
        cfg = cfg if isinstance(cfg, Mapping) else cfg.to_dict()
        stored = {k: v for k, v in cfg.items() if k != "command"}
        self.config_file.write_text(yaml.safe_dump(stored, sort_keys=False))

    def append_command(self, command: str):
        """One line of command.txt: every command that trained a chunk of the run."""
        with open(self.command_file, "a") as f:
            f.write(command + "\n")

    def commands(self) -> list[str]:
        return self._need(self.command_file).read_text().splitlines()

    def reproducing_command(self, seed="SEED") -> str:
        """The ``python -m train`` command that trains this run again from scratch, ``seed`` in place of
        its seed (default the placeholder ``SEED``: a group's command)."""
        from train.config import command_of

        return command_of(self.run_config().replace(seed=seed, resume=False))

    def has_results(self) -> bool:
        return self.results_file.is_file()

    def results(self) -> dict:
        """results.json: what ``train.run`` returned (written at the end of each chunk)."""
        return json.loads(self._need(self.results_file).read_text())

    def write_results(self, results: dict):
        self.results_file.write_text(json.dumps(results, indent=2))

    # ---- training logs ------------------------------------------------------------------------------
    def monitor_file(self, rank: int) -> str:
        """The filename SB3's Monitor takes for env ``rank`` (it appends ``.monitor.csv``)."""
        return str(self.monitor_dir / str(rank))

    def monitor_files(self) -> list[Path]:
        return sorted(self.monitor_dir.glob("*.monitor.csv"))

    def monitor(self) -> MonitorLog:
        """Every training episode of the Monitor CSVs (empty when there are none)."""
        return read_monitor(self.monitor_files())

    def violating_episodes(self) -> tuple[int, int]:
        """(training episodes with at least one violating step, training episodes), from the Monitor CSVs."""
        log = self.monitor()
        if not len(log):
            return 0, 0
        bad = sum(log.extra.get(f"ep_{COUNT_NAMES[kind]}", 0.0) for kind in KINDS) > 0
        return int(np.sum(bad)), len(log)

    def monitor_return_curve(self, window: int = 20):
        """(cumulative training steps, rolling mean of ``window`` returns) of the episodes in the order they
        ended (by Monitor time, over every env), the first points averaged over the episodes so far."""
        log = self.monitor()
        if not len(log):
            return np.zeros(0), np.zeros(0)
        rows = sorted(zip(log.times.tolist(), log.returns.tolist(), log.lengths.tolist()))
        steps = np.cumsum([length for _, _, length in rows])
        returns = np.array([r for _, r, _ in rows])
        smooth = np.convolve(returns, np.ones(window) / window, mode="full")[: len(returns)] * window / np.minimum(
            np.arange(1, len(returns) + 1), window)
        return steps, smooth

    def safety(self) -> dict:
        """safety.csv's last row (the run's totals) as ints; zeros without the file."""
        return read_safety_csv(self.safety_file)

    def safety_rows(self) -> dict:
        """safety.csv's columns (SAFETY_COLUMNS) as float arrays, one entry per finished episode and at each
        chunk's end; empty arrays without the file."""
        rows = []
        if self.safety_file.exists():
            with open(self.safety_file) as f:
                rows = list(csv.DictReader(f))
        return {key: np.array([float(row.get(key) or 0) for row in rows]) for key in SAFETY_COLUMNS}

    def violation_curve(self):
        """(timesteps, cumulative violations of every kind) of safety.csv (unthinned)."""
        rows = self.safety_rows()
        return rows["timesteps"], sum(rows[key] for key in VIOLATION_TOTALS)

    def evaluations(self, up_to: int | None = None) -> dict:
        """evaluations.npz (EvalCallback's): ``timesteps``, ``results`` and ``ep_lengths`` (one row per
        evaluation), only those at or before ``up_to`` timesteps if given; empty arrays without the file."""
        if not self.evaluations_file.exists():
            return {"timesteps": np.zeros(0, dtype=int), "results": np.zeros((0, 0)), "ep_lengths": np.zeros((0, 0))}
        with np.load(self.evaluations_file) as data:
            out = {key: data[key] for key in ("timesteps", "results", "ep_lengths")}
        if up_to is not None:
            kept = out["timesteps"] <= up_to
            out = {key: value[kept] for key, value in out.items()}
        return out

    def evaluation_curve(self):
        """(timesteps, mean return) of the training-time evaluations; empty arrays without any."""
        data = self.evaluations()
        if not len(data["timesteps"]):
            return np.zeros(0), np.zeros(0)
        return data["timesteps"], data["results"].mean(axis=1)

    def return_curve(self):
        """The learning curve: ``evaluation_curve()``, else ``monitor_return_curve()`` (both unthinned)."""
        steps, values = self.evaluation_curve()
        return (steps, values) if len(steps) else self.monitor_return_curve()

    # ---- checkpoints --------------------------------------------------------------------------------
    def has_checkpoint(self) -> bool:
        return self.checkpoint.exists()

    def checkpoint_progress(self) -> dict:
        """The last checkpoint's progress record (timesteps, wall_time, log_lines, bc)."""
        if not self.has_checkpoint():
            raise FileNotFoundError(f"run folder {self.path} has no {self.checkpoints.name}/{self.checkpoint.name}")
        return checkpoint_progress(self.checkpoint)

    def roll_back_logs(self, progress: dict, n_envs: int) -> float | None:
        """Drop what a killed chunk logged after its last checkpoint: the resumed chunk trains those steps
        again, so keeping them would count their episodes, collisions and violations twice.

        safety.csv keeps its rows up to the checkpoint's timesteps; each Monitor CSV its first lines as the
        progress record counted them. A checkpoint without a record (written before it existed) keeps the
        episodes whose summed lengths fit in ``timesteps / n_envs`` (exact for a run's first chunk) and
        returns the Monitor's clock at the last kept episode: the chunk's wall-clock up to its checkpoint
        (None when the record has it, or nothing was logged)."""
        steps = progress["timesteps"]
        if self.safety_file.exists():
            lines = self.safety_file.read_text().splitlines(keepends=True)
            kept = lines[:1] + [line for line in lines[1:] if int(float(line.split(",", 1)[0])) <= steps]
            self.safety_file.write_text("".join(kept))
        clock = None
        for path in sorted(self.monitor_dir.glob("*.csv")):
            lines = path.read_text().splitlines(keepends=True)
            if "log_lines" in progress:
                keep = progress["log_lines"].get(path.name, 0)
            else:
                keep, length = 0, 0
                for i, line in enumerate(lines):
                    fields = line.rstrip("\n").split(",")
                    if line.startswith("#") or fields[0] == "r":
                        keep = i + 1
                        continue
                    length += int(fields[1])
                    if length * n_envs > steps:
                        break
                    keep, clock = i + 1, max(clock or 0.0, float(fields[2]))
            path.write_text("".join(lines[:keep]))
        return clock

    # ---- the trained model's observation normalisation ---------------------------------------------
    def normalizer(self):
        """vecnormalize.pkl unpickled: the final VecNormalize (its statistics, without an env), None when the
        run trained without observation normalisation."""
        import pickle

        return pickle.loads(self.vecnormalize.read_bytes()) if self.vecnormalize.exists() else None

    # ---- python -m evaluate agents' cache -----------------------------------------------------------
    def model_stamp(self) -> dict:
        """model.zip's size and modification time: what an evaluation cache was made from."""
        stat = self._need(self.model).stat()
        return {"model_size": stat.st_size, "model_mtime": stat.st_mtime}

    def evaluation_cache(self) -> dict | None:
        """evaluation.json (``{"key": ..., "episodes": [...]}``), None when absent."""
        return json.loads(self.evaluation_cache_file.read_text()) if self.evaluation_cache_file.is_file() else None

    def write_evaluation_cache(self, data: dict, default=None):
        self.evaluation_cache_file.write_text(json.dumps(data, default=default))
