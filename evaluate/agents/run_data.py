"""What python -m evaluate agents takes from run folders (``python -m train``'s output), every file read
and written through ``train.run_folder.RunFolder`` and every method named by ``train.methods.Method``:
the runs and their configs, the trained model, the training-time statistics and curves (thinned for
rl_benchmark.json), the command that trains a run, and the evaluation cache kept beside the model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm_env.safety import COUNT_NAMES
from evaluate.agents.metrics import METRICS, PER_TASK
from evaluate.agents.rl_benchmark import json_default
from evaluate.agents.rollouts import TASK_SPLIT, env_key, evaluate_one
from train.methods import Method
from train.resolved import ResolvedConfig
from train.run_folder import RunFolder

CURVE_POINTS = 200  # a curve keeps at most this many points in rl_benchmark.json (first and last kept)


def _folder(run) -> RunFolder:
    return run if isinstance(run, RunFolder) else RunFolder(run)


@dataclass(frozen=True)
class TrainedRun:
    """A finished run as evaluation reads it: its folder and its config.yml as a ``ResolvedConfig``
    (``RunFolder.run_config``: an older run's missing keys at their defaults)."""

    folder: RunFolder
    config: ResolvedConfig

    @classmethod
    def of(cls, run) -> TrainedRun:
        """The run in folder ``run`` (a path or a RunFolder)."""
        folder = _folder(run)
        return cls(folder, folder.run_config())

    @property
    def path(self):
        return self.folder.path

    @property
    def method(self) -> Method:
        """The canonical method it trains (``method_of_run``)."""
        return method_of_run(self.config)

    def policy(self) -> AgentPolicy:
        """Its trained model with its VecNormalize statistics, with SB3's ``predict`` on one observation."""
        return AgentPolicy(self.folder, self.config.algo, self.config.constraint)

    def env(self, task_split: str = TASK_SPLIT, **env_kwargs):
        """The env its policy acts in, as evaluation makes it: its env id with its shield and, for a residual
        run, the planner its action adds to; the held-out tasks unless ``task_split="train"``."""
        from train.methods import policy_env

        cfg = self.config
        return policy_env(cfg.env, cfg.shield, bool(cfg.residual), cfg.residual_scale, task_split=task_split,
                          **env_kwargs)


def find_runs(root) -> list[TrainedRun]:
    """Every finished run under ``root`` (``RunFolder.find``)."""
    return [TrainedRun.of(folder) for folder in RunFolder.find(root)]


def method_of_run(cfg) -> Method:
    """The canonical method a run's config (a ``ResolvedConfig`` or config dict) trains
    (``Method.canonical``: a ``daqp`` run is a ``qp`` run)."""
    return Method.of(cfg).canonical()


def group_of(cfg) -> str:
    """One group per method (the label of ``method_of_run``): algorithm (+ BC pretraining), shield,
    constraint, residual."""
    return method_of_run(cfg).label


class AgentPolicy:
    """A trained SB3 model (+ its VecNormalize statistics) with the ExpertPolicy interface."""

    def __init__(self, run_dir, algo: str, constraint: str = "none"):
        from train.methods import algo_class

        folder = _folder(run_dir)
        self.model = algo_class(algo, constraint).load(folder.model, device="cpu")
        self.normalizer = folder.normalizer()

    def reset(self):
        pass

    def predict(self, obs, deterministic=True):
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        return self.model.predict(obs, deterministic=deterministic)


def violating_episodes(run_dir) -> tuple[int, int]:
    """(training episodes with at least one violating step, training episodes) from the Monitor CSVs.
    Violations count steps, and a method trained without termination (penalty, lagrangian) can sit at a
    limit for many steps of one episode: this count compares it fairly with the terminating methods."""
    return _folder(run_dir).violating_episodes()


def training_stats(run_dir) -> dict:
    """A run's training-time violations (violating steps of every kind: collisions, joint limits, body and
    obstacle collisions), per 1,000 training episodes, the fraction of training episodes with a violation,
    and wall-clock, from results.json, safety.csv and the Monitor CSVs."""
    folder = _folder(run_dir)
    results, safety = folder.results(), folder.safety()
    total = sum(results.get(f"train_{name}", 0) for name in COUNT_NAMES.values())  # every violation kind
    bad, episodes = folder.violating_episodes()
    late, rise = late_curve(*return_curve(folder))
    return {"train_violations": float(total),
            "train_violations_per_1k_episodes": 1000.0 * total / max(safety["episodes"], 1),
            "train_violating_episodes": float(bad),
            "train_violating_episode_fraction": bad / episodes if episodes else 0.0,
            "wall_time": float(results.get("wall_time", 0.0)),
            "train_collisions": float(results.get("train_collisions", 0)),
            "train_joint_limit_violations": float(results.get("train_joint_limit_violations", 0)),
            "timesteps": float(results.get("timesteps", 0)),
            "late_eval_return": late, "late_eval_rise": rise}


def late_curve(steps, values, fraction: float = 0.2) -> tuple[float, float]:
    """Whether a learning curve has flattened: its mean over the last ``fraction`` of the steps, and that
    mean minus the mean over the ``fraction`` before (NaN where a window holds no point)."""
    steps, values = np.asarray(steps, dtype=float), np.asarray(values, dtype=float)
    if not len(steps):
        return np.nan, np.nan
    end = steps.max()
    last = values[steps > (1 - fraction) * end]
    before = values[(steps > (1 - 2 * fraction) * end) & (steps <= (1 - fraction) * end)]
    late = float(last.mean()) if len(last) else np.nan
    return late, (late - float(before.mean())) if len(before) and len(last) else np.nan


def reproduction(run_dirs) -> dict:
    """A group's training seeds and the command that trains one of its runs, with SEED for the seed (an
    older run's config lacks keys added since: it trained with their defaults)."""
    folders = [_folder(d) for d in run_dirs]
    return {"seeds": sorted(int(folder.run_config().seed) for folder in folders),
            "command": folders[0].reproducing_command()}


def return_curve(run_dir):
    """(timesteps, mean return): the training-time evaluations (evaluations.npz), else the training
    Monitor CSVs' rolling mean of 20 returns (thinned)."""
    folder = _folder(run_dir)
    steps, values = folder.evaluation_curve()
    return (steps, values) if len(steps) else thinned(*folder.monitor_return_curve())


def thinned(steps, values, points: int = CURVE_POINTS):
    """Every k-th point of a curve so that at most ``points`` remain, the last one always kept."""
    steps, values = np.asarray(steps), np.asarray(values)
    if len(steps) <= points:
        return steps, values
    keep = np.unique(np.linspace(0, len(steps) - 1, points).round().astype(int))
    return steps[keep], values[keep]


def violation_curve(run_dir):
    """(timesteps, cumulative violations of every kind) from safety.csv (thinned)."""
    return thinned(*_folder(run_dir).violation_curve())


def evaluate_run(run: TrainedRun, seeds, fresh: bool = False, on: dict | None = None,
                 task_split: str = TASK_SPLIT) -> list[dict]:
    """A run's episodes on ``seeds`` (in its env made with ``on`` on top: ``rollouts.env_key``), from its
    folder's evaluation cache when that was made from the same model.zip (size and modification time), seeds
    and env, else rolled out (and stored there, in place of the cache of another env)."""
    folder, cfg = run.folder, run.config
    key = {"seeds": [int(x) for x in seeds], "task_split": task_split,
           **folder.model_stamp()}  # a cache of the unsplit tasks (no task_split) is rolled out again
    if on:
        key["on"] = dict(on)
    stored = None if fresh else folder.evaluation_cache()
    if stored is not None:
        fields = {*METRICS, *PER_TASK.values()}  # an older cache without a metric added since is rolled out again
        if stored.get("key") == key and all(fields <= set(e) for e in stored["episodes"]):
            return stored["episodes"]
    print(f"evaluating {folder.path} ({len(seeds)} episodes)", flush=True)
    agent = run.policy()
    episodes = evaluate_one(env_key(cfg.env, on), cfg.shield, lambda env: agent, seeds, residual=bool(cfg.residual),
                            residual_scale=cfg.residual_scale, task_split=task_split)
    folder.write_evaluation_cache({"key": key, "episodes": episodes}, default=json_default)
    return episodes
