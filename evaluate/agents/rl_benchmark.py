"""rl_benchmark.json: its layout (``benchmark_data``), strict-JSON writing and reading (NaN as null), and
merging a new evaluation into an earlier file that holds other envs (``merge_kept``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dualarm_env.records import provenance
from evaluate.agents.metrics import METRICS
from evaluate.agents.rollouts import TASK_SPLIT

PER_ENV = ("rows", "runs", "planners", "tasks")  # rl_benchmark.json's lists, each entry of one env


def benchmark_data(rows: list[dict], records: list[dict], seeds, planners=(), tasks=()) -> dict:
    """rl_benchmark.json: per env and method group the summary row (``restat``: every evaluation metric
    over the runs, the paired difference to the RNN planner per seed and over seeds, the probability of
    improvement; for agents the seeds, steps per run, training-time costs and the wall-clock per run), the
    planners' rows on the same seeds, each run's curves and per-task results, the planners' per-task
    results, per env its task (``task_of``) and the tasks' reach excess (``reach_excess``), the
    ``comparisons`` of COMPARISONS, and per env where and when it was evaluated (``records.provenance``:
    machine, date, commit, package versions)."""
    stamp = provenance()
    envs = sorted({entry["env"] for entry in [*records, *planners, *tasks]})
    return {"evaluation_seeds": [int(x) for x in seeds], "task_split": TASK_SPLIT, "metrics": list(METRICS),
            "rows": rows, "runs": records, "planners": list(planners), "tasks": list(tasks),
            "provenance": dict.fromkeys(envs, stamp)}


def evaluated_on(data: dict, env_id: str) -> str:
    """What ``data`` (rl_benchmark.json's content) records of the tasks ``env_id`` was evaluated on: the
    task, the split and their number (reset seeds); "not recorded" for what it lacks."""
    entry = next((t for t in data.get("tasks", []) if t["env"] == env_id), {})
    seeds = [int(s) for s in data.get("evaluation_seeds", [])]
    parts = [f"task {entry['task']}" if entry.get("task") else "task not recorded",
             f"split {data['task_split']}" if data.get("task_split") else "split not recorded"]
    if seeds:
        contiguous = seeds == list(range(seeds[0], seeds[0] + len(seeds)))
        parts.append(f"{len(seeds)} tasks" + (f" (reset seeds {seeds[0]}-{seeds[-1]})" if contiguous else ""))
    return ", ".join(parts)


def write_data(data: dict, paths):
    """rl_benchmark.json (strict JSON: NaN as null) at each of ``paths`` (None skipped)."""
    for path in {Path(p) for p in paths if p is not None}:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(strict(data), default=json_default, allow_nan=False))


def read_data(path) -> dict:
    """An rl_benchmark.json's content, its nulls read back as NaN."""
    return loose(json.loads(Path(path).read_text()))


def merge_kept(data: dict, json_path, env_ids) -> dict:
    """``data`` with the other envs' rows, runs and planners of the rl_benchmark.json at ``json_path`` (a
    benchmark evaluated one robot at a time); refused if that file used other evaluation seeds."""
    if json_path is None or not Path(json_path).is_file():
        return data
    earlier = read_data(json_path)
    kept = {key: [r for r in earlier.get(key, []) if r["env"] not in env_ids] for key in PER_ENV}
    if not any(kept.values()):
        return data
    if earlier["evaluation_seeds"] != data["evaluation_seeds"]:
        raise ValueError(f"--json {json_path} holds other envs evaluated on other seeds; evaluate them again "
                         "with the same --episodes/--seeds, or write to a new file")
    # a file without the key was evaluated before the split existed, on the training stream's tasks
    if earlier.get("task_split", "train") != data["task_split"]:
        raise ValueError(f"--json {json_path} holds other envs evaluated on task_split="
                         f"{earlier.get('task_split', 'train')!r} tasks, these on {data['task_split']!r}: evaluate "
                         "them again, or write to a new file")
    print(f"kept from {json_path}: {sorted({r['env'] for r in kept['rows']})}", flush=True)
    merged = {key: kept[key] + data.get(key, []) for key in PER_ENV}
    merged["rows"].sort(key=lambda r: (r["env"], r["kind"] != "planner", r["group"]))
    kept_envs = {r["env"] for r in kept["rows"]}
    merged["provenance"] = {**{env: stamp for env, stamp in earlier.get("provenance", {}).items() if env in kept_envs},
                            **data.get("provenance", {})}
    return {**data, **merged}


def strict(value):
    """NaN (an interval over one run) as null, so the file is strict JSON."""
    if isinstance(value, dict):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, list):
        return [strict(v) for v in value]
    if isinstance(value, float | np.floating) and not np.isfinite(value):
        return None
    return value


def loose(value):
    """The inverse of _strict for the rows: null back to NaN."""
    if isinstance(value, dict):
        return {k: loose(v) for k, v in value.items()}
    if isinstance(value, list):
        return [loose(v) for v in value]
    return float("nan") if value is None else value


def json_default(value):
    """json.dumps' ``default``: numpy scalars as Python numbers, paths as strings."""
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
