"""How each group's crossing episodes end: through the crossing without a stall, stalled and back on target
by the end, stalled and off target at the end, off target at the end without a stall, or ended by a
violation (whatever came before it). From a grid's data file alone.

    python scripts/crossing_outcomes.py [docs/results/grids/tracks_crossing.json] [--env dualarm/BaxterCrossing-v1]
    python scripts/crossing_outcomes.py --readme docs/tracks.md     # the table into a page, between its markers

A stall is a hand 5 cm behind its target (``eval_stalled``); on target at the end is the evaluation's
success (both hands within 20 mm over the final second, ``eval_success``); a violation ends the episode
early (``eval_collisions``, ``eval_joint_limit_violations``). A planner is one deterministic run over the
tasks; a learned group's counts are summed over its runs and its per-seed fractions listed, so that its
"through without a stall" and "recovered" fractions read beside the planner's on the same tasks.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dualarm_env.records import read_block, write_blocks

OUTCOMES = ("through, no stall", "stalled, recovered", "stalled, off target at the end", "no stall, off target at the end",
            "ended by a violation")
TABLE = ("<!-- crossing outcomes -->", "<!-- /crossing outcomes -->")  # the page's marker lines (``--readme``)
DEFAULT = Path(__file__).resolve().parents[1] / "docs" / "results" / "grids" / "tracks_crossing.json"


def outcomes(record: dict) -> np.ndarray:
    """Per episode of a run or planner record, the index of its outcome in OUTCOMES."""
    stalled = np.asarray(record["eval_stalled"], dtype=bool)
    success = np.asarray(record["eval_success"], dtype=bool)
    violated = (np.asarray(record["eval_collisions"]) + np.asarray(record["eval_joint_limit_violations"])) > 0
    return np.select([violated, ~stalled & success, stalled & success, stalled], [4, 0, 1, 2], default=3)


def outcome_table(data: dict, env: str) -> list[str]:
    """A markdown table: per group (planners first) the episodes of each outcome, and for a learned group
    each seed's fraction of episodes through without a stall and recovered."""
    lines = ["| group | runs | episodes | " + " | ".join(OUTCOMES) + " | per seed: through / recovered |",
             "|---|---|---|" + "---|" * len(OUTCOMES) + "---|"]
    groups: dict[str, list[dict]] = {}
    for record in data["planners"] + data["runs"]:
        if record["env"] == env:
            groups.setdefault(record["group"], []).append(record)
    if not groups:
        raise ValueError(f"env {env!r} has no records in this file; it holds {sorted({r['env'] for r in data['runs']})}")
    for group, records in sorted(groups.items(), key=lambda item: (not item[0].startswith("planner"), item[0])):
        per_run = [outcomes(r) for r in sorted(records, key=lambda r: r.get("seed", 0))]
        counts = np.bincount(np.concatenate(per_run), minlength=len(OUTCOMES))
        seeds = "-" if group.startswith("planner") else ", ".join(
            f"{np.mean(o == 0):.2f} / {np.mean(o == 1):.2f}" for o in per_run)
        lines.append(f"| {group} | {len(per_run)} | {counts.sum()} | " + " | ".join(map(str, counts)) + f" | {seeds} |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("path", nargs="?", type=Path, default=DEFAULT, help="a grid's data file")
    parser.add_argument("--env", default="dualarm/BaxterCrossing-v1")
    parser.add_argument("--readme", type=Path, default=None, metavar="PATH",
                        help=f"write the table into this page between its {TABLE[0]} and {TABLE[1]} lines")
    args = parser.parse_args(argv)
    if not args.path.is_file():
        parser.error(f"{args.path} is not a file")
    try:
        table = outcome_table(json.loads(args.path.read_text()), args.env)
        if args.readme is None:
            print("\n".join(table))
        elif not args.readme.is_file() or read_block(args.readme.read_text(), *TABLE) is None:
            parser.error(f"--readme {args.readme} must be a file with a {TABLE[0]} line and a {TABLE[1]} line after it")
        else:
            write_blocks(args.readme, {TABLE: table})
    except ValueError as error:
        parser.error(str(error))


if __name__ == "__main__":
    main()
