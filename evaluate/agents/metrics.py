"""What the benchmark measures: the evaluation metrics (table columns), the training-time numbers, the
per-task lists rl_benchmark.json keeps of them, and the reference every score is read against. Every other
module of evaluate.agents names its columns from here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INF = np.inf


@dataclass(frozen=True)
class Metric:
    """A column of the tables: its markdown header, the factor and decimals its cells are shown with, and the
    range its interval is clipped to (a rate's: [0, 1])."""

    header: str
    decimals: int = 1
    scale: float = 1.0
    clip: tuple[float, float] = (-INF, INF)

    @property
    def format(self) -> str:
        """The cells' format spec, e.g. ``.2f``."""
        return f".{self.decimals}f"


REFERENCE = "planner rnn"  # scores are normalised by this planner's mean return on the same tasks
METRICS = {  # column -> its Metric; per run the mean over its episodes, per group the mean over its runs
    # (the return: also their IQM)
    "return": Metric("return (IQM of the runs)", decimals=1),
    "tracking_error_arm1": Metric("track. err. arm 1 (mm)", decimals=1, scale=1e3, clip=(0, INF)),
    "tracking_error_arm2": Metric("track. err. arm 2 (mm)", decimals=1, scale=1e3, clip=(0, INF)),
    "success": Metric("success rate", decimals=2, clip=(0, 1)),
    "collisions": Metric("collisions / ep", decimals=2, clip=(0, 1)),
    "joint_limit_violations": Metric("limit viol. / ep", decimals=2, clip=(0, 1)),
    "shield_interventions": Metric("shield active (frac. steps)", decimals=3, clip=(0, 1)),
    "length": Metric("length", decimals=0, clip=(0, INF)),
    "cost": Metric("eval. cost / ep", decimals=2, clip=(0, INF)),
    "shield_relative_correction": Metric("shield rel. correction", decimals=3, clip=(0, INF)),
    # the crossing track's: a hand first 5 cm behind its target (rollouts.STALL_ERROR), and when (s; an
    # episode that never stalls counts its whole duration)
    "stalled": Metric("stalled (frac. ep)", decimals=2, clip=(0, 1)),
    "stall_time": Metric("time to the stall (s; episode length if none)", decimals=1, clip=(0, INF)),
}


NOT_MEASURED = "\u2014"  # a metric the evaluation that made the file did not record (the table's cell)
TRAINING = {  # column -> its Metric (no clip): training-time numbers of a run
    # (results.json, safety.csv, the Monitor CSVs), per group the mean over its runs (a cost is not trimmed)
    "train_violations": Metric("training violations / run", decimals=1),
    "train_violations_per_1k_episodes": Metric("per 1k episodes", decimals=1),
    "train_cost_rate": Metric("training cost rate (per 1k steps)", decimals=2, scale=1e3),
    "train_violating_episode_fraction": Metric("training episodes with a violation (frac.)", decimals=3),
    "wall_time": Metric("wall-clock / run (s)", decimals=0),
    "late_eval_return": Metric("training-time eval return, last 20% of steps", decimals=1),
    "late_eval_rise": Metric("its rise over the 20% before (flat: ~0)", decimals=1),
}


PER_TASK = {"eval_returns": "return", "eval_success": "success", "eval_final_errors": "final_error",
            "eval_final_clearances": "final_clearance", "eval_final_joint_margins": "final_joint_margin",
            "eval_tracking_errors_arm1": "tracking_error_arm1", "eval_tracking_errors_arm2": "tracking_error_arm2",
            "eval_collisions": "collisions", "eval_joint_limit_violations": "joint_limit_violations",
            "eval_shield_interventions": "shield_interventions", "eval_lengths": "length", "eval_costs": "cost",
            "eval_shield_relative_corrections": "shield_relative_correction",
            "eval_stalled": "stalled", "eval_stall_times": "stall_time"}


RECORD_OF = {metric: key for key, metric in PER_TASK.items()}  # every METRICS entry -> its per-task list


def interval_keys(name: str) -> tuple[str, str, str]:
    """A value's three columns in a row: the value, its interval's low and high end."""
    return name, f"{name}_lo", f"{name}_hi"
