"""python -m evaluate: the paper's scenarios through every planner (no arguments), or one run.

    python -m evaluate [--out results] [--json [PATH]] [--readme [README.md]]
    python -m evaluate --from-json docs/results/paper_metrics.json --readme     # the README's table, no run
    python -m evaluate --robot modular --scenario tracking --planner rnn --duration 10 --out DIR [--noise SIGMA]
    python -m evaluate agents --runs runs/ [--out results/agents]
    python -m evaluate strip --run RUN_DIR [--planner rnn] [--seed S]     # one task: agent and planner side by side
    python -m evaluate --import examples.dual_iiwa --robot dual_iiwa --scenario circle --planner rnn   # your robot
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from dualarm_env import ROBOTS
from dualarm_env.plugins import import_robot_modules
from dualarm_env.records import provenance, read_block, write_blocks
from dualarm_env.validation import writable_folder
from evaluate import paper
from evaluate.paper import RunSpec, execute, paper_runs, run_one
from evaluate.scenarios import PAPER_SCENARIOS
from planners import planner_names
from planners.planner_registry import is_planner


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "agents":
        from evaluate.agents import main as agents_main

        return agents_main(argv[1:])
    if argv and argv[0] == "strip":
        from evaluate.agents.strip import main as strip_main

        return strip_main(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                        help="import this module first (repeatable): a robot module of your own registers its "
                             "robot, e.g. --import examples.dual_iiwa; without --robot its scenarios join the paper's")
    parser.add_argument("--robot", help=f"one run: the robot ({', '.join(ROBOTS)}, or one an --import module registers)")
    parser.add_argument("--scenario", help="one run: regulation | tracking (modular), circles | circles_right_first "
                                           "(baxter), a robot of your own's scenario")
    parser.add_argument("--planner", help=f"one run: the planner ({', '.join(planner_names())})")
    parser.add_argument("--duration", type=float, help="seconds (default: the scenario's, 10 modular, 15 Baxter)")
    parser.add_argument("--noise", type=float, default=0.0, help="std (rad/s) of joint-velocity feedback noise (RNN)")
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results/)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--json", type=Path, nargs="?", const=paper.PAPER_JSON, metavar="PATH",
                        help=f"also write every run's metrics, with the machine and commit, to PATH (default "
                             f"{paper.PAPER_JSON}); the main job only")
    parser.add_argument("--note", help="with --json: a note stored with the machine, e.g. what else ran beside it")
    parser.add_argument("--from-json", type=Path, metavar="PATH",
                        help="no runs: make the table from this paper_metrics.json (printed, or with --readme written)")
    parser.add_argument("--readme", type=Path, nargs="?", const=Path("README.md"), metavar="PATH",
                        help="write the table made from the --json or --from-json file into this markdown file "
                             "(default README.md), between its '<!-- paper table -->' and '<!-- /paper table -->' lines")
    args = parser.parse_args(argv)
    try:
        import_robot_modules(args.imports)  # before the names below are checked: they may register them
    except (ValueError, TypeError) as error:
        parser.error(f"--import: {error}")
    for name, value, allowed, ok in (("--robot", args.robot, tuple(ROBOTS), lambda v: v in ROBOTS),
                                     ("--planner", args.planner, planner_names(), is_planner)):
        if value is not None and not ok(value):
            parser.error(f"{name} must be one of {list(allowed)}, got {value!r} (one of your own: --import its module)")
    single = (args.robot, args.scenario, args.planner)
    if any(single) and not all(single):
        parser.error("a single run needs --robot, --scenario and --planner together")
    if args.robot and args.scenario not in PAPER_SCENARIOS[args.robot]:
        parser.error(f"--scenario must be one of {PAPER_SCENARIOS[args.robot]} for --robot {args.robot}")
    if args.duration is not None and not (math.isfinite(args.duration) and 0 < args.duration <= 3600):
        parser.error(f"--duration must be a number of seconds in (0, 3600], got {args.duration}")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        parser.error(f"--noise must be a finite standard deviation >= 0 (rad/s), got {args.noise}")
    if args.noise and args.planner not in (None, "rnn"):
        parser.error(f"--noise perturbs the RNN's velocity feedback: it needs --planner rnn, got {args.planner}")
    if args.readme is not None:
        if not args.readme.is_file():
            parser.error(f"--readme {args.readme} is not a file")
        try:  # before any run: a file without the markers (or with a begin but no end) is refused now
            if read_block(args.readme.read_text(), *paper.README_TABLE) is None:
                parser.error(f"--readme {args.readme} has no {paper.README_TABLE[0]!r} line")
        except ValueError as error:
            parser.error(f"--readme {args.readme}: {error}")
    if args.from_json is not None:
        if any(single) or args.json is not None:
            parser.error("--from-json makes the table from a file: not with a run (--robot ...) or --json")
        if not args.from_json.is_file():
            parser.error(f"--from-json {args.from_json} is not a file")
        data = json.loads(args.from_json.read_text())
        _write_readme(parser, args.readme, data, args.from_json)
        return 0
    if args.readme is not None and args.json is None:
        parser.error("--readme makes the table from the metrics: add --json (run, write them, then the table) "
                     "or --from-json FILE (no run)")
    if args.json is not None and any(single):
        parser.error("--json holds the paper scenarios: the main job, not a single run (its metrics.json is in --out)")
    if args.note is not None and args.json is None:
        parser.error("--note is stored in the --json file: add --json")
    problem = writable_folder(args.out)
    if problem:
        parser.error(f"--out {problem}")
    if args.json is not None:
        problem = writable_folder(args.json.parent)
        if problem:
            parser.error(f"--json {args.json}: its folder {problem}")
    if all(single):
        from dualarm_env import get_robot

        duration = args.duration or get_robot(args.robot).scenarios[args.scenario].duration
        spec = RunSpec(args.robot, args.scenario, args.planner, duration, args.noise)
        result = run_one(spec, args.out, not args.no_figures, _bar(duration, spec.name))
        print(json.dumps(result.metrics, indent=2))
        return 0
    machine, start = provenance(args.note), time.perf_counter()  # before the runs: commit, date, starting load
    results = execute(paper_runs(args.duration), args.out, figures_on=not args.no_figures)
    if args.json is not None:
        job = {"wall_clock_s": round(time.perf_counter() - start, 1), "figures": not args.no_figures}
        data = paper.write_paper_metrics(results, args.json, machine, job)
    _include_agents(args.out)
    print((args.out / "summary.md").read_text())
    print(f"wrote {args.out}/" + (f" and {args.json}" if args.json is not None else ""))
    if args.readme is not None:
        _write_readme(parser, args.readme, data, args.json)
    return 0


def _write_readme(parser, readme: Path, data: dict, source: Path):
    """The table made from ``data`` (paper_metrics.json's content) into ``readme``'s marked block."""
    if readme is None:
        print("\n".join(paper.paper_table(data["runs"])))
        return
    try:
        done = write_blocks(readme, paper.readme_blocks(data))
    except ValueError as error:
        parser.error(f"--readme {error}")
    print(f"table from {source} written into {readme}" if done else f"{readme}: no {paper.README_TABLE[0]!r} line")


def _bar(duration, name):
    from tqdm import tqdm

    from evaluate.scenarios import CONTROL_DT

    bar = tqdm(total=round(duration / CONTROL_DT), unit="tick", desc=name, mininterval=2.0)
    return bar.update


def _include_agents(out: Path, runs: Path = Path("runs")):
    """The main job also evaluates trained agents against the planners when ``runs/`` holds any."""
    if runs.is_dir() and any(runs.glob("*/*/config.yml")):
        from evaluate.agents import main as agents_main

        agents_main(["--runs", str(runs), "--out", str(out / "agents")])


if __name__ == "__main__":
    sys.exit(main())
