"""rl_benchmark.json: its layout (``benchmark_data``), strict-JSON writing and reading (NaN as null), and
merging a new evaluation into an earlier file that holds other envs, or other runs of the same envs
(``merge_kept``).

Each env's entry of ``tasks`` records what it was evaluated on (``task_split``, ``evaluation_seeds``) and
the planner its paired differences are to (``reference``), so one file holds envs evaluated on other tasks (the v0 grid on training-split tasks beside the v1 groups on
held-out ones); the top-level keys of the same names are there only while every env shares them. A file
written before the per-env keys existed records them only at the top level, for every env it holds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dualarm_env.records import provenance
from evaluate.agents.metrics import METRICS, REFERENCE
from evaluate.agents.rollouts import TASK_SPLIT

PER_ENV = ("rows", "runs", "planners", "tasks")  # rl_benchmark.json's lists, each entry of one env


def benchmark_data(rows: list[dict], records: list[dict], seeds, planners=(), tasks=(), reference: str = REFERENCE,
                   task_split: str = TASK_SPLIT) -> dict:
    """rl_benchmark.json: per env and method group the summary row (``restat``: every evaluation metric
    over the runs, the paired difference to the RNN planner per seed and over seeds, the probability of
    improvement; for agents the seeds, steps per run, training-time costs and the wall-clock per run), the
    planners' rows on the same seeds, each run's curves and per-task results, the planners' per-task
    results, per env its task (``task_of``) and the tasks' reach excess (``reach_excess``), the
    ``comparisons`` of COMPARISONS, and per env where and when it was evaluated (``records.provenance``:
    machine, date, commit, package versions)."""
    stamp = provenance()
    envs = sorted({entry["env"] for entry in [*records, *planners, *tasks]})
    settings = {"evaluation_seeds": [int(x) for x in seeds], "task_split": task_split, "reference": reference}
    return {**settings, "metrics": list(METRICS), "rows": rows, "runs": records, "planners": list(planners),
            "tasks": [{**entry, **settings} for entry in tasks], "provenance": dict.fromkeys(envs, stamp)}


def settings_of(data: dict, env_id: str) -> dict:
    """``env_id``'s ``task_split``, ``evaluation_seeds`` and ``reference`` (the planner group its paired
    differences are to) in ``data`` (module docstring): its ``tasks`` entry's, else the file's top-level ones
    (a file without any split was evaluated before the split existed, on the training stream's tasks:
    "train"; one without a reference against ``REFERENCE``, the RNN planner alone)."""
    entry = next((t for t in data.get("tasks", []) if t["env"] == env_id), {})
    return {"task_split": entry.get("task_split", data.get("task_split", "train")),
            "evaluation_seeds": [int(s) for s in entry.get("evaluation_seeds", data.get("evaluation_seeds", []))],
            "reference": entry.get("reference", data.get("reference", REFERENCE))}


def reference_of(data: dict | None, env_id: str) -> str:
    """The planner group ``env_id``'s paired differences and ratios in ``data`` are to (``settings_of``)."""
    return settings_of(data or {}, env_id)["reference"]


def evaluated_on(data: dict, env_id: str) -> str:
    """What ``data`` (rl_benchmark.json's content) records of the tasks ``env_id`` was evaluated on: the
    task, the split and their number (reset seeds); "not recorded" for what it lacks."""
    entry = next((t for t in data.get("tasks", []) if t["env"] == env_id), {})
    known = entry.get("task_split", data.get("task_split"))
    seeds = settings_of(data, env_id)["evaluation_seeds"]
    parts = [f"task {entry['task']}" if entry.get("task") else "task not recorded",
             f"split {known}" if known else "split not recorded"]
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


def run_key(record: dict) -> tuple:
    """What makes a run record one run of a benchmark: its env, group and training seed."""
    return record["env"], record["group"], record.get("seed")


def kept_runs(earlier: dict, data: dict, env_ids) -> list[dict]:
    """The run records of ``earlier`` in ``env_ids`` that ``data`` does not evaluate again (``run_key``): a
    grid evaluated in parts, whose earlier parts' run folders are gone. Each env must have been evaluated
    on the same tasks (split and seeds) in both, else the pooled rows would mix tasks: a ValueError says
    which."""
    new = {run_key(r) for r in data.get("runs", [])}
    kept = [r for r in earlier.get("runs", []) if r["env"] in env_ids and run_key(r) not in new]
    for env in sorted({r["env"] for r in kept}):
        was, now = settings_of(earlier, env), settings_of(data, env)
        if (was["task_split"], was["evaluation_seeds"]) != (now["task_split"], now["evaluation_seeds"]):
            raise ValueError(f"--keep-runs: {env}'s earlier runs were evaluated on split {was['task_split']!r}, "
                             f"seeds {was['evaluation_seeds']}; this evaluation on split {now['task_split']!r}, seeds "
                             f"{now['evaluation_seeds']}: evaluate on the same seeds (--seeds) or leave --keep-runs out")
    return kept


def merge_kept(data: dict, json_path, env_ids, keep_runs: bool = False) -> dict:
    """``data`` with the other envs' rows, runs, planners and tasks of the rl_benchmark.json at ``json_path``
    (a benchmark evaluated one robot at a time), each kept env with the split and seeds it was evaluated on
    (``settings_of``); the top-level settings stay only where every env shares them. With ``keep_runs``, also
    the file's runs of ``env_ids`` that ``data`` does not hold (``kept_runs``; a run evaluated again replaces
    its record)."""
    if json_path is None or not Path(json_path).is_file():
        return data
    earlier = read_data(json_path)
    if keep_runs:
        again = kept_runs(earlier, data, env_ids)
        if again:
            print(f"kept from {json_path}: {len(again)} earlier run(s) of {sorted({r['env'] for r in again})}", flush=True)
            data = {**data, "runs": again + data.get("runs", [])}
    kept = {key: [r for r in earlier.get(key, []) if r["env"] not in env_ids] for key in PER_ENV}
    if not any(kept.values()):
        return data
    kept_envs = sorted({r["env"] for key in PER_ENV for r in kept[key]})
    tasks = {t["env"]: t for t in kept["tasks"]}
    kept["tasks"] = [{**tasks.get(env, {"env": env}), **settings_of(earlier, env)} for env in kept_envs]
    print(f"kept from {json_path}: {kept_envs}", flush=True)
    new_envs = sorted({r["env"] for key in PER_ENV for r in data.get(key, [])})
    tasks = {t["env"]: t for t in data.get("tasks", [])}
    data = {**data, "tasks": [{**tasks.get(env, {"env": env}), **settings_of(data, env)} for env in new_envs]}
    merged = {key: kept[key] + data.get(key, []) for key in PER_ENV}
    merged["rows"].sort(key=lambda r: (r["env"], r["kind"] != "planner", r["group"]))
    merged["provenance"] = {**{env: stamp for env, stamp in earlier.get("provenance", {}).items() if env in kept_envs},
                            **data.get("provenance", {})}
    out = {key: value for key, value in data.items() if key not in ("task_split", "evaluation_seeds", "reference")}
    shared = {json.dumps(settings_of({"tasks": merged["tasks"]}, t["env"]), sort_keys=True) for t in merged["tasks"]}
    if len(shared) == 1:  # every env evaluated alike: the top-level keys say so
        out.update(json.loads(shared.pop()))
    return {**out, **merged}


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
