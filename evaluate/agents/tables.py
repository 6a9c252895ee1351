"""The benchmark's tables from its rows: agents.md (each env's summary table, then every metric), agents.csv,
episodes.csv, and each env's summary table into a README's marked block."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from evaluate.agents.metrics import METRICS, NOT_MEASURED, REFERENCE, TRAINING, interval_keys
from evaluate.agents.records import identity
from evaluate.agents.rl_benchmark import evaluated_on, reference_of
from evaluate.agents.rollouts import FINAL_STEPS, SUCCESS_ERROR
from train.methods import Method


def _ci(values, fmt: str = ".1f", missing: str = NOT_MEASURED) -> str:
    """'x [lo, hi]', 'x' without an interval, ``missing`` for NaN."""
    mean, lo, hi = (np.nan if v is None else float(v) for v in values)
    if np.isnan(mean):
        return missing
    return f"{mean:{fmt}}" + ("" if np.isnan(lo) or np.isnan(hi) else f" [{lo:{fmt}}, {hi:{fmt}}]")


def _cell(row: dict, metric: str, fmt: str, interval: bool = True, scale: float = 1.0,
          missing: str = NOT_MEASURED) -> str:
    """A metric's cell: its value (scaled), with its interval, '*' if pooled, ``missing`` if NaN."""
    values = [row.get(k, np.nan) for k in (interval_keys(metric) if interval else (metric, None, None))]
    values = [np.nan if v is None else float(v) * scale for v in values]
    return _ci(values, fmt, missing) + ("*" if metric in row.get("pooled", ()) else "")


def _listed(values, fmt: str) -> str:
    return ", ".join(f"{v:{fmt}}" for v in values) if values else "-"


def _has_curve(row: dict) -> bool:
    """Whether a group's runs have a training-time evaluation curve (its late change's interval is finite)."""
    ends = [row.get(f"late_eval_rise_{end}") for end in ("lo", "hi")]
    return all(v is not None and np.isfinite(float(v)) for v in ends)


def trend(row: dict) -> str:
    """How a group's training-time evaluation return moves at its budget: "rising" or "falling" where the
    interval over its runs of the change over its last 20% of steps (``late_eval_rise``) lies above or below
    0 (its budget is short of its plateau, or past its best), "" where it holds 0 or there is no curve."""
    if not _has_curve(row):
        return ""
    low, high = float(row["late_eval_rise_lo"]), float(row["late_eval_rise_hi"])
    return "rising" if low > 0 else "falling" if high < 0 else ""


# rliable's 95% percentile bootstrap: an agent's over its runs (for 3 runs about their range), a planner's over tasks
B = "[95% bootstrap interval]"
SUMMARY_HEADER = ("method", "seeds", "steps / run", f"return {B}", "/ RNN planner", "return per run",
                  f"- RNN planner, paired {B}", "paired, per seed", f"P(run > RNN planner) {B}",
                  f"success rate {B}", "eval. cost / ep", "eval. collision / limit stops per ep",
                  "shield: active steps / rel. correction", "training cost / 1k steps",
                  "training episodes with a violation", "wall-clock / run (min)")


def summary_table(rows: list[dict], env_id: str, comparisons=(), reference: str = REFERENCE) -> list[str]:
    """The README's table of one env: per group (agents: over runs; planners: one run, over tasks) its return
    (its 95% bootstrap interval, as a fraction of the RNN planner's, per run), the paired difference to the RNN planner (over
    seeds, and per seed), the probability that a run beats the planner, success, evaluation cost and stops,
    the shield's activity, the training cost rate and failure rate, wall-clock; then ``comparisons``' pairs.
    A group whose curve still rises or falls at its budget (``trend``) has its steps marked.
    ``reference``: the planner group the ratios and paired differences are to (``reference_of``)."""
    mine = [r for r in rows if r["env"] == env_id]
    reference = next((r["return"] for r in mine if r["group"] == reference), np.nan)
    lines = [f"## {env_id}", "", "| " + " | ".join(SUMMARY_HEADER) + " |", "|" + "---|" * len(SUMMARY_HEADER)]
    for r in mine:
        agent = r["kind"] == "agent"
        shield = "no shield"
        if r.get("shielded"):
            shield = f"{_cell(r, 'shield_interventions', '.2f', False)} / {_cell(r, 'shield_relative_correction', '.3f', False)}"
        steps = f"{r['steps_per_run']:,.0f}" + (f", {trend(r)}" if trend(r) else "") if agent else "-"
        cells = [r["group"], str(r["runs"]) if agent else "-", steps,
                 _cell(r, "return", ".1f"), f"{r['return'] / reference:.2f}",
                 _listed(r.get("run_means", []), ".1f") if agent else "-",
                 _ci([r.get(k, np.nan) for k in interval_keys("return_vs_rnn")], "+.1f"),
                 _listed(r.get("return_vs_rnn_runs", []), "+.1f") if agent else "-",
                 _cell(r, "poi_vs_rnn", ".2f") if agent else "-", _cell(r, "success", ".2f"),
                 _cell(r, "cost", ".2f", False),
                 f"{_cell(r, 'collisions', '.2f', False)} / {_cell(r, 'joint_limit_violations', '.2f', False)}",
                 shield]
        if agent:
            rate = r.get("train_cost_rate", np.nan)
            cells += ["-" if rate is None or np.isnan(rate) else f"{1e3 * rate:.2f}",
                      f"{r['train_violating_episode_fraction']:.1%}", f"{r['wall_time'] / 60:.0f}"]
        else:
            cells += ["-"] * 3
        lines.append("| " + " | ".join(cells) + " |")
    pairs = [c for c in comparisons if c["env"] == env_id]
    if pairs:
        lines += ["", f"| X | Y | the question | X per run | Y per run | mean X - mean Y {B} | P(X > Y) {B} |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {c['x']} | {c['y']} | {c['question']} | {_listed(c['x_run_means'], '.1f')} | "
                  f"{_listed(c['y_run_means'], '.1f')} | {_ci([c[k] for k in interval_keys('difference')], '+.1f')} | "
                  f"{_ci([c[k] for k in interval_keys('probability_of_improvement')], '.2f')} |" for c in pairs]
    return lines


README_TABLE = "<!-- agents table {env} -->", "<!-- /agents table -->"  # the lines between are rewritten
HEADLINE_TABLE = "<!-- agents headline {env} -->", "<!-- /agents headline -->"  # the short table (README)
HEADLINE_HEADER = ("method", "seeds", f"return {B}", "/ RNN planner", "training episodes with a violation")


def headline_table(rows: list[dict], env_id: str, reference: str = REFERENCE) -> list[str]:
    """The short table of one env: per group its return with its 95% bootstrap interval (agents: over runs;
    planners: over tasks), as a fraction of the ``reference`` planner's, and the fraction of its training
    episodes with a violation; a group whose curve still rises or falls at its budget (``trend``) has its return
    marked."""
    mine = [r for r in rows if r["env"] == env_id]
    reference = next((r["return"] for r in mine if r["group"] == reference), np.nan)
    lines = ["| " + " | ".join(HEADLINE_HEADER) + " |", "|" + "---|" * len(HEADLINE_HEADER)]
    for r in mine:
        agent = r["kind"] == "agent"
        lines.append("| " + " | ".join([
            r["group"], str(r["runs"]) if agent else "-",
            _cell(r, "return", ".1f") + (f" ({trend(r)})" if agent and trend(r) else ""), f"{r['return'] / reference:.2f}",
            f"{r['train_violating_episode_fraction']:.1%}" if agent else "-"]) + " |")
    return lines


SUMMARY_TEXT = "<!-- agents summary {env} -->", "<!-- /agents summary -->"  # the written summary


def _holds(values) -> str:
    """Whether a 95% interval (point, lo, hi) excludes 0: 'holds' above or below, 'does not hold' across it,
    'no interval' without one."""
    _, lo, hi = (np.nan if v is None else float(v) for v in values)
    if np.isnan(lo) or np.isnan(hi):
        return "no interval"
    return "holds" if lo > 0 or hi < 0 else "does not hold"


def summary_text(rows: list[dict], env_id: str, comparisons=(), reference: str = REFERENCE) -> list[str]:
    """One env's results in words, from its rows alone: the best agent group (by the IQM return over its
    runs) against the RNN planner, each group's paired difference to the planner and each comparison of
    ``comparisons``, each said to hold at 95% over seeds or not (its interval excludes 0 or not), the groups
    whose curve still rises or falls at the budget (``trend``), and each group's training cost (minutes per run, training violations, training episodes with one)."""
    agents = [r for r in rows if r["env"] == env_id and r["kind"] == "agent"]
    if not agents:
        return []
    vs_rnn = interval_keys("return_vs_rnn")
    best = max(agents, key=lambda r: r["return"])
    best_vs_rnn = [best.get(k, np.nan) for k in vs_rnn]
    lines = [(f"- Best learned method: **{best['group']}**, return {_cell(best, 'return', '.1f')} over "
              f"{best['runs']} seeds; against {reference}, paired per seed, "
              f"{_ci(best_vs_rnn, '+.1f')}: {_holds(best_vs_rnn)}."),
             f"- Against {reference} (paired per seed, 95% over seeds):"]
    for r in sorted(agents, key=lambda r: -r["return"]):
        lines.append(f"  - {r['group']}: {_ci([r.get(k, np.nan) for k in vs_rnn], '+.1f')}, "
                     f"{_holds([r.get(k, np.nan) for k in vs_rnn])}")
    pairs = [c for c in comparisons if c["env"] == env_id]
    if pairs:
        lines.append("- Between methods (mean X - mean Y, each group's runs resampled):")
        for c in pairs:
            diff = [c[k] for k in interval_keys("difference")]
            lines.append(f"  - {c['question']} ({c['x']} against {c['y']}): {_ci(diff, '+.1f')}, {_holds(diff)}")
    moving = {mark: [r["group"] for r in agents if trend(r) == mark] for mark in ("rising", "falling")}
    if any(moving.values()):
        curves = sum(_has_curve(r) for r in agents)  # BC trains no curve
        lines.append("- Curves at the budget (the training-time evaluation return's change over the last 20% of "
                     "steps, 95% over seeds): " + "; ".join(f"{mark}: {', '.join(groups) or 'none'}"
                                                           for mark, groups in moving.items())
                     + f"; the other {curves - sum(map(len, moving.values()))} of {curves} with a curve flat.")
    lines.append("- Training cost per run (wall-clock, violations in all its training, episodes with one):")
    for r in agents:
        violations = r.get("train_violations_total",  # every kind; a row made before it was kept: two kinds
                           r.get("train_collisions_total", 0) + r.get("train_joint_limit_violations_total", 0))
        through = " (trained through violations: each step in one counts)" if _costed(r) else ""
        lines.append(f"  - {r['group']}: {r['wall_time'] / 60:.0f} min, {violations:,.0f} violations over "
                     f"{r['runs']} runs{through}, {r['train_violating_episode_fraction']:.1%} of episodes")
    return lines


def _costed(row: dict) -> bool:
    """Whether the row's method learns from costs (a constraint), so that it trains without termination on a
    violation (``train.resolved``) and its violation count is of steps, not of episodes ended."""
    method = identity(row)
    return isinstance(method, Method) and method.constraint != "none"


def update_readme(path: Path, rows: list[dict], comparisons=(), data: dict | None = None) -> list[str]:
    """In the markdown file at ``path``, replace the lines between ``<!-- agents table ENV -->`` and the next
    ``<!-- /agents table -->`` by ENV's summary table and its comparisons (``summary_table``), those between
    ``<!-- agents headline ENV -->`` and ``<!-- /agents headline -->`` by its short table (``headline_table``),
    and those between ``<!-- agents summary ENV -->`` and ``<!-- /agents summary -->`` by its results in words
    (``summary_text``), each against the env's reference planner in ``data`` (``reference_of``); return the
    envs rewritten (``dualarm_env.records.write_blocks``)."""
    from dualarm_env.records import write_blocks

    envs = sorted({r["env"] for r in rows})
    refs = {env_id: reference_of(data, env_id) for env_id in envs}
    blocks = {(README_TABLE[0].format(env=env_id), README_TABLE[1]):
              summary_table(rows, env_id, comparisons, refs[env_id])[2:] for env_id in envs}  # without its heading
    blocks.update({(HEADLINE_TABLE[0].format(env=env_id), HEADLINE_TABLE[1]): headline_table(rows, env_id, refs[env_id])
                   for env_id in envs})
    blocks.update({(SUMMARY_TEXT[0].format(env=env_id), SUMMARY_TEXT[1]):
                   summary_text(rows, env_id, comparisons, refs[env_id]) for env_id in envs})
    markers = (README_TABLE, HEADLINE_TABLE, SUMMARY_TEXT)
    try:
        found = set(write_blocks(path, blocks))
    except ValueError as error:
        raise ValueError(f"--readme {error}") from error
    return [env_id for env_id in envs if {marker[0].format(env=env_id) for marker in markers} & found]


STATISTICS_NOTE = (
    "The unit is the run (a training seed): a run's score on a metric is its mean over the evaluation "
    "episodes; an agent row gives the mean of its runs' scores (the return: the IQM, which for 3 runs is their "
    "mean, and the mean) with rliable's 95% percentile bootstrap interval over the runs (a runs x 1 score "
    "matrix). With 3 runs the bootstrap has 10 distinct resamples and the interval is in effect the range of "
    "the three scores. A planner is one deterministic run: its interval is over the evaluation tasks. "
    "Paired: per seed the mean over the same tasks of the run's return minus the RNN planner's, then the mean "
    "and interval over seeds (a planner: over tasks). P(X > Y): rliable's probability of improvement on the "
    "runs' mean returns (Mann-Whitney over run pairs, ties 1/2), each group's runs resampled. "
    "* pooled: the file holds only the group's value over all its episodes (mean for rates, IQM for tracking "
    f"errors and length), no per-run values, so no interval; {NOT_MEASURED}: not measured by the evaluation "
    "that made the file. Rising: a group whose training-time evaluation return still rose over its last 20% of "
    "steps (the interval over its runs of that rise lies above 0), so its budget did not reach its plateau; "
    "falling: one whose return fell over them (the interval lies below 0), so it ends below what it reached.")


def write_tables(rows: list[dict], episodes: list[dict], out: Path, comparisons=(), data: dict | None = None):
    """agents.csv, episodes.csv (if any) and agents.md in ``out``; its caption names each env's task, split
    and tasks as ``data`` (rl_benchmark.json's content) records them."""
    fields = list(dict.fromkeys(key for row in rows for key in row))
    with open(out / "agents.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows(rows)
    if episodes:
        with open(out / "episodes.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(episodes[0]))
            writer.writeheader()
            writer.writerows(episodes)
    lines = ["# Trained agents vs planners", "", STATISTICS_NOTE, ""]
    envs = sorted({r["env"] for r in rows})
    for env_id in envs:
        lines += summary_table(rows, env_id, comparisons, reference_of(data, env_id)) + [""]
    settings = "; ".join(f"{env_id}: {evaluated_on(data or {}, env_id)}" for env_id in envs)
    lines += ["## Every metric", "",
             (f"Deterministic rollouts, every group of an env on the same seeded tasks ({settings}); "
              "per group the value [95% bootstrap interval] over its runs (planners: over tasks; above). "
              "Success: no termination within the episode and each arm's tracking error, averaged over the "
              f"final second ({FINAL_STEPS} steps), below {SUCCESS_ERROR * 1e3:g} mm. Evaluation cost: the "
              "episode's summed step costs (arm collisions, joint limits and, on the v1 ids, body and obstacle "
              "collisions; an evaluation episode ends at its first violating step). Shield: the fraction of steps it changed the action, and the mean over steps "
              "of ||a - a_shielded|| / ||a||. Agents run with the shield (and residual planner) they were "
              "trained with; planners unshielded unless their group names a shield. Training: violations (violating "
              "steps of every kind) per run; cost rate: cumulative cost / cumulative steps (Safety Gym's); -: "
              "none (imitation only takes no env step and has no curve)."), ""]
    header = ["env", "group", "runs", "episodes", "CI over", "return (mean)",
              *(m.header for m in (*METRICS.values(), *TRAINING.values()))]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [r["env"], r["group"], str(r["runs"]), str(r["episodes"]), r["ci_over"], _cell(r, "return_mean", ".1f")]
        for name, metric in METRICS.items():
            cells.append(_cell(r, name, metric.format, scale=metric.scale))
        for name, metric in TRAINING.items():
            cells.append(_cell(r, name, metric.format, scale=metric.scale, missing="-") if name in r else "")
        lines.append("| " + " | ".join(cells) + " |")
    reproducible = [r for r in rows if r.get("command")]
    if reproducible:
        lines += ["", ("Each row's runs: the command with SEED set to each of its seeds (then `python -m evaluate agents "
                  "--runs <log dir>` for this table; the planners' rows come with it)."), ""]
        lines += [f"- {r['env']}, {r['group']} (seeds {', '.join(map(str, r['seeds']))}): `{r['command']}`"
                  for r in reproducible]
    (out / "agents.md").write_text("\n".join(lines) + "\n")
