"""python -m evaluate agents: trained agents against the planners, on the same fixed evaluation seeds.

    python -m evaluate agents --runs runs/ [--out results/agents] [--episodes 10] [--seeds 1 2 3] [--json FILE]
                              [--envs dualarm/Modular-v0 ...]      (one robot at a time: --json keeps the others)
    ... --json FILE --keep-runs  (a grid in parts: FILE's runs not under --runs stay, pooled into the rows)
    python -m evaluate agents --from-json docs/results/rl_benchmark.json --out DIR [--figures DIR]   (no rollouts)
    ... --readme README.md      (also: each env's summary table into the README's marked block)
    ... --import examples.dual_iiwa      (a robot module of your own; a run's recorded imports are imported too)
    ... --export-median DIR     (also: each group's median run, actor weights only, as run folders under DIR)
    ... --export-median DIR --retrain-missing LOG_DIR   (a median run whose folder is gone: trained again, checked)
    ... --export-median DIR --export-min-runs 10        (only the groups with at least 10 runs)
    ... --on physics=pybullet   (every env made with these arguments on top: agents trained on one engine run
                                 on the other, their rows under "ENV_ID[physics=pybullet]")

Every run folder under ``--runs`` holding ``model.zip`` and ``config.yml`` (``python -m train``) is
rolled out deterministically with the shield it was trained with; the planners (ExpertPolicy rnn, qp,
jmpi, no shield) run on the same env and seeds (the env's random task, drawn from the held-out
evaluation stream: ``task_split="eval"``, which no training seed draws from). Writes

    rl_benchmark.json       the data: per group the summary row, per run its curves (``--json`` copies it)
    agents.md, agents.csv   per group (algo x shield over training seeds; planners): IQM, mean and 95% bootstrap interval
    episodes.csv            one row per evaluated episode
    learning_curves_{env}.png   eval return and cumulative training violations against timesteps

The unit of evidence is the run (a training seed): a run's score on a metric is its mean over the
evaluation episodes, and a group's row holds the IQM (``return``) and mean of its runs' scores with
rliable's 95% bootstrap interval over the runs (a runs x 1 score matrix: the evaluation episodes are draws
from one task distribution, not tasks), every run's score (``run_means``, ``seeds``), the paired
difference to the RNN planner per seed (``return_vs_rnn_runs``: the mean over the same tasks of the run
minus the planner) with its interval over seeds, and rliable's probability of improvement over the planner
(``poi_vs_rnn``) and between the pairs of ``COMPARISONS`` (``comparisons``). With 3 runs the bootstrap has
10 distinct resamples, and its percentile interval is in effect the range of the three scores. A planner is
one deterministic run: its row's intervals are over the tasks (``ci_over: "tasks"``). Curve bands:
percentile bootstrap over seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import dualarm_env  # registers the env ids
from dualarm_env.plugins import import_robot_modules
from dualarm_env.tasks import TASK_SPLITS
from evaluate.agents.evaluation import checked_envs, evaluate_all, render
from evaluate.agents.metrics import REFERENCE
from evaluate.agents.rl_benchmark import write_data
from evaluate.agents.rollouts import SEED_BASE, TASK_SPLIT, default_planners, planner_group, planner_spec
from evaluate.agents.rows import remade
from evaluate.agents.run_data import find_runs
from evaluate.agents.tables import update_readme
from planners import planner_names
from planners.planner_registry import is_planner
from train.config import key_value


def main(argv=None):
    """``python -m evaluate agents ARGS``: rollouts (or ``--from-json`` a file's records), then the file, the
    tables, the figures and, with ``--readme``, the README's tables; 0 on success."""
    p = argparse.ArgumentParser(prog="python -m evaluate agents", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=Path, default=Path("runs"), help="root of the run folders (default: runs/)")
    p.add_argument("--out", type=Path, default=Path("results/agents"), help="output folder")
    p.add_argument("--episodes", type=int, default=10, help="episodes per run and planner (without --seeds)")
    p.add_argument("--seeds", type=int, nargs="+", help="evaluation reset seeds (default: 100000 + i)")
    p.add_argument("--task-split", choices=TASK_SPLITS, default=TASK_SPLIT,
                   help="the task stream the evaluation tasks come from: eval (held out from training, the default) "
                        "or train (the tasks training draws from, as the v0 grid was evaluated)")
    p.add_argument("--planners", nargs="*", metavar="PLANNER",
                   help=f"planner baselines to include (default: all registered, {', '.join(default_planners())}; "
                        "any of planners.planner_names(), those an --import module registers too; NAME+shield: "
                        "the planner behind the RNN shield, e.g. rnn+shield)")
    p.add_argument("--json", type=Path,
                   help="also write rl_benchmark.json here (e.g. docs/results/rl_benchmark.json); an existing file "
                        "keeps its other envs, with --from-json too (a grid's file joins the benchmark's)")
    p.add_argument("--keep-runs", action="store_true",
                   help="with --json: keep that file's runs of the evaluated envs that --runs does not hold (keyed "
                        "by env, group and seed; a run found again replaces its record), e.g. a grid trained and "
                        "evaluated in parts whose earlier run folders are gone; every part on the same --seeds")
    p.add_argument("--from-json", type=Path,
                   help="no rollouts: the rows, tables and figures from this rl_benchmark.json's per-task records "
                        "(the file with its rows remade is written to --out; with --json, joined to that file's "
                        "other envs, written there and to --out)")
    p.add_argument("--fresh", action="store_true",
                   help="roll every run out again (default: reuse a run's evaluation.json made from the same "
                        "model and seeds; pass it after changing the env or the evaluation code)")
    p.add_argument("--figures", type=Path, help="folder for the figures (default: --out), e.g. docs/figures")
    p.add_argument("--envs", nargs="+", metavar="ENV_ID",
                   help=f"only these envs' runs and planners (default: all; registered: {', '.join(dualarm_env.env_ids())}"
                        ", and those of --import modules and of the runs' recorded imports); --json keeps the file's "
                        "other envs")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="import this module first (repeatable), e.g. one that registers your robot")
    p.add_argument("--readme", type=Path,
                   help="a markdown file whose '<!-- agents table ENV -->' ... '<!-- /agents table -->' blocks get "
                        "ENV's summary table (e.g. README.md)")
    p.add_argument("--reference", metavar="GROUP",
                   help=f"the planner row the paired differences and ratios are to (default: {REFERENCE!r}; "
                        "e.g. 'planner rnn / shield rnn' with --planners ... rnn+shield); one of the planners' groups")
    p.add_argument("--on", nargs="+", type=key_value, metavar="KEY=VALUE", default=[],
                   help="make every evaluated env (agents' and planners') with these arguments on top of its own, "
                        "e.g. physics=pybullet (the transfer rows); its rows are keyed ENV_ID[KEY=VALUE,...]")
    p.add_argument("--export-median", type=Path, metavar="DIR",
                   help="also write each group's median run as a small run folder under DIR (actor weights only; "
                        "evaluate/agents/export.py), which --runs DIR rolls out as the original")
    p.add_argument("--export-min-runs", type=int, default=1, metavar="K",
                   help="with --export-median: only the groups with at least K runs (a grid still training: the "
                        "complete ones; default 1)")
    p.add_argument("--retrain-missing", type=Path, metavar="LOG_DIR",
                   help="with --export-median: a median run whose folder is gone is trained again from its record's "
                        "command into LOG_DIR, and exported only if it scores the record's returns on every task")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        import_robot_modules(args.imports)
    except (ValueError, TypeError) as error:
        p.error(f"--import: {error}")
    planners = list(default_planners()) if args.planners is None else args.planners
    unknown = [name for name in planners if not is_planner(planner_spec(name)[0])]  # the registry now, after --import
    if unknown:
        p.error(f"--planners: unknown {unknown}; allowed: {list(planner_names())} (one of your own: --import its module)")
    groups = [planner_group(name) for name in planners]
    if args.reference is not None and args.from_json is None and args.reference not in groups:
        p.error(f"--reference {args.reference!r} is not among the planners' groups {groups}")
    if args.keep_runs and (args.json is None or args.from_json is not None):
        p.error("--keep-runs needs --json FILE (the file whose runs it keeps) and rollouts (not --from-json)")
    if args.retrain_missing is not None and args.export_median is None:
        p.error("--retrain-missing needs --export-median DIR")
    if args.export_min_runs < 1:
        p.error(f"--export-min-runs must be >= 1, got {args.export_min_runs}")
    if args.export_min_runs > 1 and args.export_median is None:
        p.error("--export-min-runs needs --export-median DIR")
    if args.readme is not None and not args.readme.is_file():
        p.error(f"--readme {args.readme} is not a file")
    if args.from_json is not None:
        if not args.from_json.is_file():
            p.error(f"--from-json {args.from_json} is not a file")
        written = args.out / "rl_benchmark.json"
        if args.json is not None and _same_file(written, args.from_json) and not _same_file(args.json, args.from_json):
            p.error(f"--out {args.out}: its rl_benchmark.json is the --from-json file, which the join with --json "
                    f"{args.json} would overwrite with both files' envs; give another --out")
        data = remade(args.from_json, args.json)
        write_data(data, [args.out / "rl_benchmark.json", args.json])
        render(data, args.out, args.figures)
        return _report(args, data, p)
    if args.episodes < 1:
        p.error("--episodes must be >= 1")
    if not args.runs.is_dir():
        p.error(f"--runs {args.runs} is not a folder")
    try:
        checked_envs(find_runs(args.runs), args.envs)  # before any rollout
    except ValueError as error:
        p.error(str(error))
    seeds = args.seeds or [SEED_BASE + i for i in range(args.episodes)]
    on = dict(args.on)
    try:
        data = evaluate_all(args.runs, args.out, seeds, planners, args.json, args.envs, args.figures, args.fresh, on,
                            args.reference or REFERENCE, args.keep_runs, args.task_split)
    except ValueError as error:
        p.error(str(error))
    return _report(args, data, p)


def _same_file(a: Path, b: Path) -> bool:
    return Path(a).resolve() == Path(b).resolve()


def _report(args, data, parser) -> int:
    """Print agents.md; with ``--readme`` write each env's summary table into that file's marked blocks; with
    ``--export-median`` export each group's median run."""
    print((args.out / "agents.md").read_text())
    print(f"wrote {args.out}/")
    if args.export_median is not None:
        from evaluate.agents.export import export_median_runs

        try:
            written = export_median_runs(data, args.export_median, args.retrain_missing, args.export_min_runs)
        except ValueError as error:
            parser.error(f"--export-median: {error}")
        size = sum(f.stat().st_size for folder in written for f in folder.iterdir()) / 2**20
        print(f"median runs of {len(written)} groups in {args.export_median}/ ({size:.1f} MiB); roll them out with "
              f"python -m evaluate agents --runs {args.export_median} --planners --episodes N")
    if args.readme is not None:
        done = update_readme(args.readme, data["rows"], data.get("comparisons", ()), data)
        print(f"tables in {args.readme}: {done or 'none (no markers)'}")
    return 0
