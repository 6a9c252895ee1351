"""Aggregation: rl_benchmark.json's summary rows (one per method group and env: agents over their runs,
planners over the tasks) and the pairwise ``comparisons``, made from the per-task records alone
(``restat``)."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import replace

import numpy as np

from evaluate.agents.metrics import METRICS, RECORD_OF, TRAINING, interval_keys
from evaluate.agents.records import Comparison, PlannerRecord, Row, RunRecord, method_of
from evaluate.agents.rl_benchmark import PER_ENV, merge_kept, read_data, reference_of
from evaluate.agents.statistics import (
    clipped,
    cost_rate,
    interval_table,
    nanmean,
    paired_difference,
    paired_per_seed,
    two_groups,
)
from train.methods import Method


def _run_order(record: RunRecord):
    seed = record.seed
    known = isinstance(seed, int | float) and np.isfinite(seed)
    return (not known, seed if known else 0, record.run)


def _carried(row: dict, metric: str, stored: dict, pooled: list, missing: list):
    """A metric whose per-task values the records lack: ``stored``'s value over all the group's episodes
    (no interval: the file holds no per-run values), else NaN (not measured)."""
    value = stored.get(metric, np.nan)
    value = float("nan") if value is None else float(value)
    (pooled if np.isfinite(value) else missing).append(metric)
    row.update(zip(interval_keys(metric), (value, float("nan"), float("nan"))))


def _run_score(values, metric: str) -> float:
    """A run's score on a metric: its mean over the episodes (the shield's relative correction: over the
    episodes it is defined for)."""
    return nanmean(values) if metric == "shield_relative_correction" else float(np.mean(values))


def agent_row(env_id: str, method: Method, members: list[RunRecord], reference=None, stored: dict | None = None) -> Row:
    """The row of a method's trained runs (``members``: their records, rl_benchmark.json's ``runs``). Per
    metric each run's score (its mean over the tasks the runs share), the mean of the scores with rliable's
    95% interval over the runs (the return: ``return`` their IQM, ``return_mean`` their mean); ``seeds``,
    ``run_means`` (each run's mean return), ``run_success``; against ``reference`` (the RNN planner's
    per-task returns) the paired difference per seed (``return_vs_rnn_runs``), its mean with its interval over
    seeds (``return_vs_rnn``) and rliable's probability of improvement over it (``poi_vs_rnn``); the training
    numbers (TRAINING, per group the mean over runs with its interval; totals; steps per run). A metric the
    records lack keeps ``stored``'s value (the row the file held; listed in ``pooled``) or is NaN (listed in
    ``not_measured``)."""
    members, stored = sorted(members, key=_run_order), stored or {}
    n = min(len(m.returns) for m in members)
    row = Row(env_id, "agent", method.label, len(members), n * len(members), "runs", [m.seed for m in members],
              method)
    values, pooled, missing, columns = row.columns, [], [], {}
    for metric in METRICS:
        key = RECORD_OF[metric]
        if all(key in m.per_task for m in members):
            columns[metric] = [_run_score(m.per_task[key][:n], metric) for m in members]
        else:
            _carried(values, metric, stored, pooled, missing)
    columns["return_mean"] = columns["return"]
    for key in TRAINING:
        columns[key] = [cost_rate(m.training) if key == "train_cost_rate" else m.training[key] for m in members]
    if reference is not None:
        shared = min(n, len(reference))
        returns = np.array([m.returns[:shared] for m in members])
        columns["return_vs_rnn"] = paired_per_seed(returns, reference[:shared])
    table = interval_table(columns, iqm_of=("return",))  # one bootstrap over the runs for every column
    for metric in METRICS:
        if metric in columns:
            values.update(zip(interval_keys(metric), clipped(table[metric], METRICS[metric].clip)))
        if metric == "return":
            values.update(zip(interval_keys("return_mean"), clipped(table["return_mean"], METRICS[metric].clip)))
    values.update({"run_means": list(map(float, columns["return"])),
                   "run_success": list(map(float, columns.get("success", []))), "pooled": pooled,
                   "not_measured": missing})
    command = next((m.command for m in members if m.command), stored.get("command"))
    if command:
        values["command"] = command
    for key in ("train_violations", "train_collisions", "train_joint_limit_violations", "train_violating_episodes"):
        values[f"{key}_total"] = float(sum(m.training[key] for m in members))  # train_violations: every kind
    values["steps_per_run"] = float(np.median([m.training["timesteps"] for m in members]))
    for key in TRAINING:
        values.update(zip(interval_keys(key), table[key]))
    if reference is not None:
        values.update(zip(interval_keys("return_vs_rnn"), table["return_vs_rnn"]))
        values["return_vs_rnn_runs"] = list(map(float, columns["return_vs_rnn"]))
        versus = two_groups(returns.mean(axis=1), [np.mean(reference[:shared])])
        values.update(zip(interval_keys("poi_vs_rnn"), versus["probability_of_improvement"]))
    return row


def planner_row(record: PlannerRecord, reference=None, stored: dict | None = None) -> Row:
    """A planner's row: one deterministic run, its score on each metric its mean over the tasks, with a 95%
    bootstrap interval over the tasks (``ci_over: "tasks"``: the task draw, not a seed, is what varies);
    ``return`` and ``return_mean`` are both that mean; the paired difference to ``reference`` over the same
    tasks (bootstrap over tasks). Metrics the record lacks as in ``agent_row``."""
    stored = stored or {}
    n = len(record.returns)
    row = Row(record.env, "planner", record.group, 1, n, "tasks", [])
    values, pooled, missing = row.columns, [], []
    present = [metric for metric in METRICS if RECORD_OF[metric] in record.per_task]
    table = interval_table({metric: record.per_task[RECORD_OF[metric]][:n] for metric in present})  # over tasks
    for metric in METRICS:
        if metric in table:
            values.update(zip(interval_keys(metric), clipped(table[metric], METRICS[metric].clip)))
        else:
            _carried(values, metric, stored, pooled, missing)
        if metric == "return":
            values.update(zip(interval_keys("return_mean"), (values["return"], values["return_lo"], values["return_hi"])))
    values.update({"run_means": [values["return"]], "run_success": [values["success"]] if "success" in table else [],
                   "pooled": pooled, "not_measured": missing})
    if reference is not None:
        values.update(zip(interval_keys("return_vs_rnn"), paired_difference(np.array(record.returns)[None, :], reference)))
    return row


PPO, SAC = Method("ppo"), Method("sac")
SHIELDED = {algo: replace(algo, shield="rnn") for algo in (PPO, SAC)}
EARLY_END = 0.3  # m: the episode end of the benchmark's early-termination runs
COMPARISONS = tuple(Comparison(x, y, question) for x, y, question in (  # the method pairs the README compares
    (SHIELDED[PPO], PPO, "the shield (PPO)"),
    (SHIELDED[SAC], SAC, "the shield (SAC)"),
    (replace(SHIELDED[PPO], max_tracking_error=EARLY_END), SHIELDED[PPO], "early termination behind the shield (PPO)"),
    (replace(SHIELDED[SAC], max_tracking_error=EARLY_END), SHIELDED[SAC], "early termination behind the shield (SAC)"),
    (replace(SHIELDED[PPO], pretrain="bc"), SHIELDED[PPO], "a BC start for shielded PPO"),
    (replace(SHIELDED[PPO], max_tracking_error=EARLY_END), replace(SHIELDED[PPO], pretrain="bc"),
     "early termination against a BC start"),
    (replace(SHIELDED[PPO], residual=True, residual_scale=0.1), replace(SHIELDED[PPO], residual=True),
     "residual scale 0.1 against 1"),
    (SHIELDED[SAC], SHIELDED[PPO], "SAC against PPO behind the shield"),
    (replace(PPO, constraint="lagrangian"), PPO, "PPO-Lagrangian against PPO"),
    (replace(PPO, constraint="penalty"), PPO, "cost shaping against PPO"),
    (replace(SAC, constraint="lagrangian"), SAC, "SAC-Lagrangian against SAC"),
    (replace(PPO, constraint="lagrangian", max_tracking_error=EARLY_END), replace(PPO, constraint="lagrangian"),
     "early termination (PPO-Lagrangian)"),
    (replace(PPO, constraint="penalty", max_tracking_error=EARLY_END), replace(PPO, constraint="penalty"),
     "early termination (cost shaping)"),
    (replace(SHIELDED[PPO], max_tracking_error=EARLY_END), replace(PPO, constraint="penalty", max_tracking_error=EARLY_END),
     "early termination: the shield against cost shaping"),
    (replace(SHIELDED[PPO], max_tracking_error=EARLY_END), PPO, "shielded with early termination against PPO"),
))



def family(method: Method) -> Method:
    """``method`` without its tuning knobs (residual scale, action penalty, episode end): a grid tuned per
    method (``python -m train tune``) has one group of each family."""
    return replace(method, residual_scale=1.0, action_penalty=0.0, max_tracking_error=None)


BC = Method("bc")
FAMILY_COMPARISONS = tuple(Comparison(x, y, question) for x, y, question in (  # the pairs of a tuned grid
    (SHIELDED[PPO], PPO, "the shield (PPO)"),
    (SHIELDED[SAC], SAC, "the shield (SAC)"),
    (replace(PPO, constraint="lagrangian"), PPO, "PPO-Lagrangian against PPO"),
    (replace(PPO, constraint="penalty"), PPO, "cost shaping against PPO"),
    (replace(SAC, constraint="lagrangian"), SAC, "SAC-Lagrangian against SAC"),
    (SHIELDED[PPO], replace(PPO, constraint="lagrangian"), "the shield against the Lagrangian (PPO)"),
    (SHIELDED[SAC], replace(SAC, constraint="lagrangian"),
     "the shield against the Lagrangian (SAC)"),
    (replace(SHIELDED[PPO], residual=True), SHIELDED[PPO], "the planner as the base of shielded PPO (residual)"),
    (replace(SHIELDED[PPO], pretrain="bc"), SHIELDED[PPO], "a BC start for shielded PPO"),
    (replace(SHIELDED[PPO], pretrain="bc"), BC, "shielded PPO after BC against BC alone"),
    (SHIELDED[SAC], SHIELDED[PPO], "SAC against PPO behind the shield"),
))

def comparisons_of(rows: list[Row]) -> list[dict]:
    """Per env and pair of COMPARISONS present (the rows found by their methods), or, in an env with one
    group per ``family`` (a tuned grid), of FAMILY_COMPARISONS (the rows found by their families): both
    groups' run scores (mean returns), the difference of their means with a 95% bootstrap interval resampling
    each group's runs independently, and rliable's probability of improvement P(X > Y) with its interval (NaN
    intervals when a group has fewer than 2 runs)."""
    trained = [r for r in rows if r.method is not None and r.columns.get("run_means")]
    out = []
    for env_id in sorted({r.env for r in trained}):
        mine = [r for r in trained if r.env == env_id]
        families = [family(r.method) for r in mine]
        tuned = len(set(families)) == len(families)
        by_key = dict(zip(families, mine)) if tuned else {r.method: r for r in mine}
        for pair in FAMILY_COMPARISONS if tuned else COMPARISONS:
            x, y = by_key.get(pair.x), by_key.get(pair.y)
            if x is None or y is None:
                continue
            x_runs, y_runs = x.columns["run_means"], y.columns["run_means"]
            record = {"env": env_id, "x": x.group, "y": y.group, "question": pair.question,
                      "x_run_means": x_runs, "y_run_means": y_runs}
            both = two_groups(x_runs, y_runs)
            if len(y_runs) < 2:  # one trained run says nothing of its seed's spread
                both = {k: (v[0], float("nan"), float("nan")) for k, v in both.items()}
            for key, values in both.items():
                record.update(zip(interval_keys(key), values))
            out.append(record)
    return out


def _row_order(row: dict):
    return row["env"], row["kind"] != "planner", row["group"]


def _normalised(record: dict) -> dict:
    """A run's record with its group the label of its canonical method (an old file's ``shield daqp`` run
    joins ``shield qp``'s group); a record no method labels as it was."""
    try:
        label = method_of(record).label
    except (ValueError, TypeError):
        return record
    return record if record.get("group") == label else {**record, "group": label}


def restat(data: dict) -> dict:
    """rl_benchmark.json's ``rows`` and ``comparisons`` made from its per-task records alone (``planners``:
    ``planner_row``; ``runs``, per canonical method: ``agent_row``; against the env's reference planner,
    ``rl_benchmark.reference_of``: the RNN planner unless the evaluation chose another);
    the file's own rows give only what the records lack (a group's command; a metric the evaluation did not
    store per task). A row without records stays as it was. The rest of ``data`` is kept as it is (what each env was
    evaluated on: ``rl_benchmark.settings_of``)."""
    stored = {(r["env"], r["group"]): r for r in data.get("rows", [])}  # by label: a row's knobs are rounded there
    planners = [PlannerRecord.of(p) for p in data.get("planners", [])]
    references = {p.env: np.asarray(p.returns, dtype=float) for p in planners if p.group == reference_of(data, p.env)}
    rows = [planner_row(p, references.get(p.env), stored.get((p.env, p.group))) for p in planners if p.returns]
    runs = [_normalised(record) for record in data.get("runs", [])]
    groups = defaultdict(list)
    for record in runs:
        if record.get("eval_returns"):
            typed = RunRecord.of(record)
            groups[typed.env, typed.method].append(typed)
    rows += [agent_row(env_id, method, members, references.get(env_id), stored.get((env_id, method.label)))
             for (env_id, method), members in groups.items()]
    made = {(r.env, r.group) for r in rows}
    kept = [r for key, r in stored.items() if key not in made]
    out = sorted([r.as_dict() for r in rows] + kept, key=_row_order)
    return {**data, **({"runs": runs} if "runs" in data else {}), "metrics": list(METRICS), "rows": out,
            "comparisons": comparisons_of(rows + [Row.of(r) for r in kept])}


def remade(source, json_path=None) -> dict:
    """``--from-json``: ``source``'s rows and comparisons remade from its per-task records (``restat``), beside
    the other envs of the rl_benchmark.json at ``json_path`` (``merge_kept``), e.g. a grid evaluated in a file
    of its own joining the benchmark's file, whose envs keep their own tasks and records."""
    data = read_data(source)
    envs = sorted({r["env"] for key in PER_ENV for r in data.get(key, [])})
    return restat(merge_kept(data, json_path, envs))
