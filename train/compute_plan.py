"""A sweep's compute plan from measured per-run speeds: ``python -m train sweep FILE --plan [--plan-json PATH]``.

Each group of the sweep (one env and one method) trains its first seed four times for a short budget, each
in a fresh process with one torch and one numba thread, as the sweep runs its trials; every probe reports its
whole wall-clock and the part of it spent in ``model.learn`` (the periodic evaluations included):
- ``short`` and ``long`` steps (``PROBES``) without periodic evaluations: the steps per second is their
  difference of steps over their difference of learning time, so start-up, any pretraining (BC) and the final
  evaluation (whose episodes vary in length from one policy to the next) stay out of the rate; the group's
  fixed cost is the short run's wall-clock less its steps at that rate, its final evaluation included;
- ``short`` steps with evaluations every quarter of them: the extra learning time per evaluation.
A first, untimed ``short`` run before them compiles whatever numba has not cached yet.
A run of the sweep's budget then takes ``budget / rate + fixed + evaluations x cost per evaluation`` (one
evaluation too many where the last periodic one falls on the run's last step and replaces the final one). A BC
run (no RL steps) is timed once as the sweep configures it. Two trials side by side on two cores (the
sweep's default ``--workers 2``) make ``SIDE_BY_SIDE`` times the steps per second of one alone (measured:
``docs/results/speed.json`` key ``train``), so the grid's wall-clock is its runs' hours over that factor.
Time it on a quiet machine: anything else running slows the probes, and the plan with them.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

#: two single-thread runs at once against one alone, per algorithm (docs/results/speed.json key ``train``)
SIDE_BY_SIDE = {"ppo": 2.03, "sac": 1.96, "bc": 2.0}
#: (short, long) probe budgets: PPO in updates of 2,048 samples (32 sub-envs x 64 steps), SAC past learning_starts
PROBES = {"ppo": (4096, 12288), "sac": (3000, 6000)}
EVALUATIONS_PER_PROBE = 4


def _method(cfg: dict) -> dict:
    """A trial's method as a plan row records it: its config without the env, seed and log folder."""
    return {k: v for k, v in cfg.items() if k not in ("env", "seed", "log_dir")}


def _group_key(env: str, method: dict) -> str:
    return json.dumps({"env": env, "method": method}, sort_keys=True)


def _all_seeds(hours_per_run: float, seeds: int, algo: str) -> float:
    """Hours of ``seeds`` runs at two side by side on two cores."""
    return seeds * hours_per_run / SIDE_BY_SIDE[algo]


def groups(configs: list[dict]) -> list[tuple[dict, int]]:
    """The sweep's groups in order: the first seed's config of each (env, method) and its number of seeds."""
    seen: dict[str, list] = {}
    for cfg in configs:
        key = _group_key(cfg["env"], _method(cfg))
        if key in seen:
            seen[key][1] += 1
        else:
            seen[key] = [cfg, 1]
    return [(cfg, count) for cfg, count in seen.values()]


def _timed_run(cfg: dict) -> tuple[float, float]:
    """Seconds of one ``train.run(cfg)`` in this (fresh) process, one torch and one numba thread: the whole run
    and its ``model.learn`` part."""
    import numba
    import torch

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    from train.core import build_or_resume, finish, learn, prepare

    start = time.perf_counter()
    training = build_or_resume(prepare(cfg))
    steps0, learning = learn(training)
    finish(training, steps0, learning)
    return time.perf_counter() - start, learning


def wall_clock(cfg: dict, **changes) -> tuple[float, float]:
    """Seconds one run of ``cfg`` with ``changes`` takes, start to end and in ``model.learn``, in a fresh
    process, into a folder that is removed afterwards (no checkpoints)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as folder:
        probe = {**cfg, "checkpoint_freq": 0, "progress_bar": False, "overwrite": True, "resume": False,
                 **changes, "log_dir": folder}
        with ProcessPoolExecutor(max_workers=1, max_tasks_per_child=1) as pool:
            return pool.submit(_timed_run, probe).result()


def measure(cfg: dict, seeds: int) -> dict:
    """One group's row: its probes, rate, fixed and per-evaluation costs, hours per run and for its seeds (the
    budget and evaluation frequency the run resolves to: the sweep's, else the hyperparameter file's and the
    defaults)."""
    from train.resolved import resolve

    resolved = resolve(cfg)
    algo, budget, eval_freq = resolved.algo, int(resolved.timesteps), int(resolved.eval_freq or 0)
    row = {"env": cfg["env"], "method": _method(cfg), "algo": algo, "seeds": seeds}
    if algo == "bc":
        wall, _ = wall_clock(cfg)
        row.update(probe_wall_s=[wall], steps_per_s=None, fixed_s=wall, eval_s=0.0, evaluations=0, budget_steps=0)
        hours = wall / 3600
    else:
        short, long = PROBES[algo]
        wall_clock(cfg, timesteps=short, eval_freq=0)  # warm-up: a fresh install compiles numba's functions once
        probes = [wall_clock(cfg, timesteps=steps, eval_freq=0) for steps in (short, long)]
        probes.append(wall_clock(cfg, timesteps=short, eval_freq=short // EVALUATIONS_PER_PROBE))
        (wall, learning), (_, learning_long), (_, learning_evaluated) = probes
        if learning_long <= learning * 1.05:
            raise RuntimeError(f"{cfg['env']} {method_label(row['method'])}: the {long:,}-step probe learned for "
                               f"{learning_long:.2f} s against {learning:.2f} s for {short:,} steps, too close to "
                               "time a rate: the machine is too busy, or the probes (PROBES) are too short")
        rate = (long - short) / (learning_long - learning)
        fixed = wall - short / rate
        per_eval = max(0.0, (learning_evaluated - learning) / EVALUATIONS_PER_PROBE)
        evaluations = budget // eval_freq if eval_freq else 0
        hours = (budget / rate + fixed + evaluations * per_eval) / 3600  # the final evaluation is in ``fixed``
        row.update(probe_steps=[short, long, short], probe_wall_s=[total for total, _ in probes],
                   probe_learn_s=[learned for _, learned in probes], steps_per_s=rate, fixed_s=fixed,
                   eval_s=per_eval, evaluations=evaluations, budget_steps=budget)
    row.update(hours_per_run=hours, hours_all_seeds_two_at_once=_all_seeds(hours, seeds, algo))
    return row


def plan(configs: list[dict], out: Path | None = None, print_=print) -> dict:
    """Time every group of ``configs`` (the sweep's trials) and total the grid; write ``out`` if given.

    Groups that ``out`` already holds (the same env and method, budget included) keep their timed row and get
    only the sweep's seeds and the hours they make: a plan resumes after a stop, and a change of seeds re-totals
    without timing again (remove the file to time every group again)."""
    from dualarm_env.records import provenance

    started = provenance()
    timed = {}
    if out is not None and Path(out).is_file():
        timed = {_group_key(row["env"], row["method"]): row for row in json.loads(Path(out).read_text())["rows"]}
    rows = []
    result = {"provenance": started, "side_by_side": SIDE_BY_SIDE, "probes": PROBES}
    print_("| env | method | seeds | steps/s | h per run | h, all seeds, 2 at once |\n|---|---|---|---|---|---|")
    for cfg, seeds in groups(configs):
        known = timed.pop(_group_key(cfg["env"], _method(cfg)), None)
        if known is None:
            row = {**measure(cfg, seeds), "timed": {k: started[k] for k in ("date", "commit") if k in started}}
        else:
            row = {**known, "seeds": seeds,
                   "hours_all_seeds_two_at_once": _all_seeds(known["hours_per_run"], seeds, known["algo"])}
        rows.append(row)
        rate = "-" if row["steps_per_s"] is None else f"{row['steps_per_s']:,.0f}"
        print_(f"| {row['env']} | {method_label(row['method'])} | {seeds} | {rate} | {row['hours_per_run']:.2f} | "
               f"{row['hours_all_seeds_two_at_once']:.1f} |{' (timed before)' if known else ''}")
        if out is not None:  # after every group (the file's other timed groups kept), so a stopped plan resumes
            _write(out, {**result, "rows": rows + list(timed.values()), "complete": False})
    result = {**result, "rows": rows, "complete": True, "runs": len(configs),
              "total_hours": sum(row["hours_all_seeds_two_at_once"] for row in rows)}
    print_(f"total: {len(configs)} runs, {result['total_hours']:.1f} h of two-core compute at two runs side by side")
    if out is not None:
        _write(out, result)
        print_(f"wrote {out}")
    return result


def _write(out, result: dict):
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(result, indent=1) + "\n")


def method_label(method: dict) -> str:
    """A group's method in a few words: its algorithm and what it adds (method_tag)."""
    from train.methods import method_tag

    return f"{method.get('algo', 'ppo')} {method_tag({'shield': 'none', **method})}"


PLAN_TABLE = ("<!-- plan table {path} -->", "<!-- /plan table -->")  # a docs page's block made from a plan file


def plan_table(result: dict) -> list[str]:
    """A plan file's table in markdown: per group its env, evaluation group (``Method.label``), seeds, steps
    per second, hours per run and for all its seeds two side by side, then the total."""
    from train.methods import Method

    lines = ["| env | group | seeds | steps/s | hours per run | hours, all seeds, two runs side by side |",
             "|---|---|---|---|---|---|"]
    for row in result["rows"]:
        rate = "-" if row["steps_per_s"] is None else f"{row['steps_per_s']:,.0f}"
        label = Method.of({"algo": row["algo"], **row["method"]}).canonical().label
        lines.append(f"| {row['env']} | {label} | {row['seeds']} | {rate} | {row['hours_per_run']:.2f} | "
                     f"{row['hours_all_seeds_two_at_once']:.1f} |")
    lines.append(f"| all | {result['runs']} runs | | | | {result['total_hours']:.1f} |")
    return lines


def write_plan_table(page, plan_path) -> bool:
    """Write ``plan_path``'s table into the markdown file ``page`` between its ``PLAN_TABLE`` markers (the
    path as the marker names it); whether the page has them."""
    from dualarm_env.records import write_blocks

    begin, end = PLAN_TABLE[0].format(path=Path(plan_path).as_posix()), PLAN_TABLE[1]
    return bool(write_blocks(page, {(begin, end): plan_table(json.loads(Path(plan_path).read_text()))}))

