"""python -m evaluate agents: trained agents against the planners, on the same fixed evaluation seeds.

One module per job (the command's full description: ``evaluate.agents.cli``):

    metrics         what is measured: the metric columns (``Metric``), the per-task lists, the reference planner
    records         the typed data: episodes, run and planner records, rows, comparisons, keyed by ``Method``
    rollouts        episodes of a policy on the held-out evaluation tasks; the tasks' reach excess
    statistics      IQMs, means and rliable's bootstrap intervals over runs; paired differences
    run_data        everything read from a run folder (config, model, training logs, the evaluation cache)
    rl_benchmark    rl_benchmark.json: its layout, strict JSON, merging with an earlier file
    rows            the summary rows and comparisons, from the per-task records (``restat``)
    tables          agents.md, agents.csv, episodes.csv and the README's tables
    figures         the benchmark's figures
    evaluation      the job: rollouts -> records -> rows -> tables and figures
    cli             the command line

What a user calls is importable from ``evaluate.agents`` (the job, the typed data, reading run folders,
rollouts and tables); the rest from its module.
"""
from evaluate.agents.cli import main
from evaluate.agents.evaluation import evaluate_all, render
from evaluate.agents.metrics import METRICS, NOT_MEASURED, REFERENCE, TRAINING, Metric
from evaluate.agents.records import Comparison, Episode, PlannerRecord, Row, RunRecord, method_of
from evaluate.agents.rl_benchmark import read_data, write_data
from evaluate.agents.rollouts import SEED_BASE, TASK_SPLIT, evaluate_one, reach_excess, rollout
from evaluate.agents.rows import COMPARISONS, restat
from evaluate.agents.run_data import (
    CURVE_POINTS,
    AgentPolicy,
    TrainedRun,
    find_runs,
    group_of,
    reproduction,
    return_curve,
    training_stats,
    violating_episodes,
    violation_curve,
)
from evaluate.agents.tables import README_TABLE, summary_table, update_readme, write_tables

__all__ = [
    "COMPARISONS",
    "CURVE_POINTS",
    "METRICS",
    "NOT_MEASURED",
    "README_TABLE",
    "REFERENCE",
    "SEED_BASE",
    "TASK_SPLIT",
    "TRAINING",
    "AgentPolicy",
    "Comparison",
    "Episode",
    "Metric",
    "PlannerRecord",
    "Row",
    "RunRecord",
    "TrainedRun",
    "evaluate_all",
    "evaluate_one",
    "find_runs",
    "group_of",
    "main",
    "method_of",
    "reach_excess",
    "read_data",
    "render",
    "reproduction",
    "restat",
    "return_curve",
    "rollout",
    "summary_table",
    "training_stats",
    "update_readme",
    "violating_episodes",
    "violation_curve",
    "write_data",
    "write_tables",
]
