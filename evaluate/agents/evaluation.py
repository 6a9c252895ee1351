"""The evaluation job: every run and planner rolled out on the same seeds, their episodes turned into
rl_benchmark.json's records and rows, and the tables and figures written (``evaluate_all``); or the
tables and figures remade from a file's content alone (``render``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import dualarm_env  # registers the env ids
from dualarm_env.plugins import import_robot_modules
from evaluate.agents.figures import aggregates, learning_curves, per_task_figure, return_vs_violations
from evaluate.agents.metrics import PER_TASK, REFERENCE
from evaluate.agents.records import Episode, method_fields
from evaluate.agents.rl_benchmark import benchmark_data, merge_kept, write_data
from evaluate.agents.rollouts import (
    TASK_SPLIT,
    default_planners,
    env_key,
    evaluate_one,
    make_eval_env,
    planner_group,
    planner_spec,
    reach_excess,
    task_of,
)
from evaluate.agents.rows import restat
from evaluate.agents.run_data import (
    TrainedRun,
    evaluate_run,
    find_runs,
    reproduction,
    return_curve,
    training_stats,
    violation_curve,
)
from evaluate.agents.tables import write_tables


def checked_envs(runs: list[TrainedRun], envs=None) -> list[str]:
    """``envs`` (default: every registered id), each checked against the registry once the modules the
    runs of those envs recorded (their config's ``imports``: a robot of the user's) are imported."""
    for run in runs:
        if run.config.imports and (envs is None or run.config.env in envs):
            try:
                import_robot_modules(run.config.imports)
            except (ValueError, TypeError) as error:
                raise ValueError(f"run {run.path}: {error}") from error
    allowed = dualarm_env.env_ids()
    envs = list(envs or allowed)
    unknown = sorted(set(envs) - set(allowed))
    if unknown:
        raise ValueError(f"envs: unknown {unknown}; allowed: {list(allowed)} (a robot of your own: --import its module)")
    return envs


def per_task(episodes: list[Episode], run: str) -> dict:
    """One value per evaluation task (in seed order) of one run or planner, for each of PER_TASK the
    episodes hold."""
    mine = [e.values for e in episodes if e.run == run]
    return {key: [float(e[metric]) for e in mine] for key, metric in PER_TASK.items()
            if all(metric in e for e in mine)}


def planner_records(episodes: list[Episode]) -> list[dict]:
    """Per env and planner its per-task results (the aggregate and per-task figures compare against them)."""
    keys = sorted({(e.env, e.group, e.run) for e in episodes if e.kind == "planner"})
    return [{"env": env_id, "group": group, **per_task([e for e in episodes if e.env == env_id], run)}
            for env_id, group, run in keys]


TRAINED_AT = ("commit", "uncommitted_changes", "date", "cpu", "cores", "versions")


def trained_at(folder) -> dict:
    """Where and when a run was trained: the commit (and its uncommitted changes), date, machine and package
    versions of its results.json's provenance (what of it the run recorded; empty for a run trained before
    runs recorded it)."""
    stamp = folder.results().get("provenance") or {}
    return {k: stamp[k] for k in TRAINED_AT if k in stamp}


def run_records(runs: list[TrainedRun], episodes: list[Episode], on: dict | None = None) -> list[dict]:
    """What the rows and figures need of each trained run (and rl_benchmark.json keeps): its method (its
    label and fields), seed, the command that trains it (SEED for the seed) and the commit it was trained at
    (``trained_at``), its curves, its training
    violations, its mean evaluation return and its per-task results; its env is the one it was evaluated in
    (``rollouts.env_key`` with ``on``)."""
    records = []
    for run in runs:
        steps, ret = return_curve(run.folder)
        vsteps, total = violation_curve(run.folder)
        evals = [e.values["return"] for e in episodes if e.run == str(run.path)]
        method = run.method
        records.append({"env": env_key(run.config.env, on), "group": method.label, "method": method_fields(method),
                        "run": str(run.path), "seed": run.config.seed, "command": reproduction([run.folder])["command"],
                        "trained_at": trained_at(run.folder),
                        **training_stats(run.folder),
                        "eval_return": float(np.mean(evals)) if evals else float("nan"),
                        **per_task(episodes, str(run.path)),
                        "return_curve": {"timesteps": np.asarray(steps).tolist(), "return": np.asarray(ret).tolist()},
                        "violation_curve": {"timesteps": np.asarray(vsteps).tolist(), "total": np.asarray(total).tolist()}})
    return records


def summarise(episodes: list[dict]) -> list[dict]:
    """The rows (``restat``) of evaluated episodes (``Episode.as_dict``'s layout), each with its env, kind
    (agent or planner), group and run (an agent's: its run folder, whose config and training logs are read)."""
    episodes = [Episode.of(e) for e in episodes]
    agents = sorted({e.run for e in episodes if e.kind == "agent"})
    runs = [TrainedRun.of(Path(run)) for run in agents]
    data = {"rows": [], "runs": run_records(runs, episodes), "planners": planner_records(episodes)}
    return restat(data)["rows"]


def evaluate_all(runs_root: Path, out: Path, seeds, planners=None, json_path=None,
                 envs=None, figures=None, fresh: bool = False, on: dict | None = None,
                 reference: str = REFERENCE, keep_runs: bool = False, task_split: str = TASK_SPLIT) -> list[dict]:
    """Roll out every run (of ``envs``, default all; a run's earlier rollouts on the same seeds are reused
    unless ``fresh``) and planner (default: ``default_planners()``; ``NAME+shield``: behind the RNN shield,
    ``rollouts.planner_spec``) on ``seeds``, in each env made with ``on``
    on top of its own arguments (``rollouts.env_key``: the transfer rows); write rl_benchmark.json (in
    ``out`` and at ``json_path``, keeping that file's other envs, and with ``keep_runs`` its runs of these
    envs not evaluated now: ``merge_kept``), the tables and figures, the paired differences against the
    ``reference`` planner group; return the file's content. The tasks are ``task_split``'s (default the
    held-out ones; ``"train"``: those training draws from)."""
    from planners.policy import ExpertPolicy

    planners = default_planners() if planners is None else planners

    found = find_runs(runs_root)
    envs = checked_envs(found, envs)
    runs = [r for r in found if r.config.env in envs]
    keys = sorted({env_key(r.config.env, on) for r in runs}) or [env_key(e, on) for e in sorted(envs)[:1]]
    for key in keys if on else ():  # arguments the env refuses fail here, before any rollout
        try:
            make_eval_env(key).close()
        except (ValueError, TypeError) as error:
            raise ValueError(f"--on {on}: {key}: {error}") from error
    episodes = []
    for run in runs:
        method = run.method
        episodes += [Episode(env_key(run.config.env, on), "agent", method.label, str(run.path), e, method)
                     for e in evaluate_run(run, seeds, fresh, on, task_split)]
    for key in keys:
        for spec in planners:
            name, shield = planner_spec(spec)
            print(f"evaluating {planner_group(spec)} on {key} ({len(seeds)} episodes)", flush=True)
            eps = evaluate_one(key, shield, lambda env, s=name: ExpertPolicy(env, planner=s), seeds,
                               task_split=task_split)
            episodes += [Episode(key, "planner", planner_group(spec), spec, e) for e in eps]
    if not episodes:
        raise ValueError(f"nothing to evaluate: no runs under {runs_root} and no planners")
    out.mkdir(parents=True, exist_ok=True)
    tasks = [{"env": key, "task": task_of(key), "reach_excess": reach_excess(key, seeds, task_split)} for key in keys]
    data = merge_kept(benchmark_data([], run_records(runs, episodes, on), seeds, planner_records(episodes), tasks,
                                     reference, task_split), json_path, keys, keep_runs)
    data = restat(data)  # every env's rows from the per-task records (the kept envs' too)
    write_tables(data["rows"], [e.as_dict() for e in episodes], out, data["comparisons"], data)
    write_data(data, [out / "rl_benchmark.json", json_path])
    render(data, out, figures)
    return data


def render(data: dict, out: Path, figures: Path | None = None):
    """The tables (in ``out``) and figures (in ``figures``, default ``out``) from rl_benchmark.json's
    content (no rollouts)."""
    figures = Path(figures or out)
    for folder in (out, figures):
        folder.mkdir(parents=True, exist_ok=True)
    write_tables(data["rows"], [], out, data.get("comparisons", ()), data)
    if data["runs"]:
        learning_curves(data["runs"], figures, data["rows"])
        return_vs_violations(data["runs"], data["rows"], figures, data)
        aggregates(data, figures)
        per_task_figure(data, figures)
