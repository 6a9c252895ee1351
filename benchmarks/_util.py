"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dualarm_env.plugins import import_robot_modules
from dualarm_env.records import load_average, provenance, read_block, write_blocks
from dualarm_env.sim import silenced_output

SPEED_JSON = Path(__file__).resolve().parents[1] / "docs" / "results" / "speed.json"  # the committed results


def stats(seconds) -> dict:
    """Median and p95 of durations given in seconds, in microseconds."""
    us = np.asarray(seconds, dtype=float) * 1e6
    return {"median": float(np.median(us)), "p95": float(np.percentile(us, 95))}


quiet = silenced_output  # PyBullet's C-level banner and argv[0]= lines


def add_robot_arguments(parser, flag: str, what: str, default: str = "every registered one"):
    """``--import MODULE`` (repeatable) and ``flag`` (``--envs`` or ``--robots``: which of the registered
    ``what`` to measure, by default ``default``)."""
    parser.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                        help="import this module first (repeatable): a robot module of your own registers its "
                             "robot, which is then measured too, e.g. --import examples.dual_iiwa")
    parser.add_argument(flag, nargs="+", metavar="NAME", help=f"only these {what} (default: {default})")


def one_id_per_robot() -> list[str]:
    """The first registered env id of each robot (the v0 ids: arm against arm, the paper's scope); pass
    ``--envs`` for the v1 ids, which also check and shield the whole body (docs/performance.md has both)."""
    from dualarm_env.robots.registry import ENV_ROBOTS

    first = {}
    for env_id, robot in ENV_ROBOTS.items():
        first.setdefault(robot, env_id)
    return list(first.values())


def chosen(parser, args, flag: str, registered, default=None) -> list[str]:
    """Import ``args.imports``, then the names ``flag`` chose (default: ``default()``, else all) checked against
    ``registered()`` (the live registry: it includes the robots the imports registered); a bad one is the
    parser's error."""
    try:
        import_robot_modules(args.imports)
    except (ValueError, TypeError) as error:
        parser.error(f"--import: {error}")
    allowed = list(registered())
    names = getattr(args, flag.lstrip("-").replace("-", "_")) or (list(default()) if default else allowed)
    unknown = [name for name in names if name not in allowed]
    if unknown:
        parser.error(f"{flag} must be among {allowed}, got {unknown} (a robot of your own: --import its module)")
    return list(names)


def add_record_arguments(parser):
    """``--json [PATH]`` (this benchmark's key of a speed.json, default the committed one), ``--note`` (stored
    with the machine) and ``--readme [PATH]`` (the tables that file makes, into a README's marked blocks)."""
    parser.add_argument("--json", type=Path, nargs="?", const=SPEED_JSON, metavar="PATH",
                        help=f"also write the results, with the machine and commit, under this benchmark's key of "
                             f"PATH (default {SPEED_JSON.relative_to(SPEED_JSON.parents[2])}; its other keys are kept)")
    parser.add_argument("--note", help="with --json: a note stored with the machine, e.g. what else ran beside it")
    parser.add_argument("--readme", type=Path, nargs="?", const=Path("README.md"), metavar="PATH",
                        help="with --json: write the tables made from that file into this markdown file (default "
                             "README.md), between its '<!-- speed table NAME -->' and '<!-- /speed table -->' lines")


def checked_record_arguments(parser, args) -> dict:
    """Refuse inconsistent --json / --note / --readme before any measurement; the machine's record, taken now."""
    if args.note is not None and args.json is None:
        parser.error("--note is stored in the --json file: add --json")
    if args.readme is not None:
        if args.json is None:
            parser.error("--readme makes the tables from the --json file: add --json")
        if not args.readme.is_file():
            parser.error(f"--readme {args.readme} is not a file")
        from speed_tables import TABLES, marker

        try:  # a begin marker without its end is refused before the measurement, not after it
            for name in TABLES:
                read_block(args.readme.read_text(), *marker(name))
        except ValueError as error:
            parser.error(f"--readme {args.readme}: {error}")
    if args.json is not None:
        if args.json.exists() and not args.json.is_file():
            parser.error(f"--json {args.json} is not a file")
        if args.json.is_file():
            try:
                json.loads(args.json.read_text())
            except ValueError as error:
                parser.error(f"--json {args.json} holds no JSON ({error}); its other keys would be lost")
    return provenance(args.note)


def record(path: Path, key: str, result: dict, machine: dict) -> dict:
    """Write ``result`` with ``machine`` (its load average at the end added) under ``key`` of the JSON file
    at ``path``, keeping the file's other keys; returns the file's content."""
    data = json.loads(path.read_text()) if path.is_file() else {}
    data[key] = {"machine": {**machine, "load_average_end": load_average()}, **result}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    print(f"\nwrote {key!r} into {path}")
    return data


def print_tables(key: str, result: dict, machine: dict):
    """Print the markdown tables of ``result`` (what the benchmark writes under ``key`` of speed.json):
    the console shows the tables the README's blocks get, made by the one renderer (speed_tables.py)."""
    from speed_tables import tables_of  # a sibling script: benchmarks/ is sys.path[0]

    print(tables_of(key, result, machine))


def write_readme(readme, data: dict):
    """The tables ``data`` (speed.json's content) makes, into the marked blocks of ``readme``."""
    from speed_tables import readme_blocks  # a sibling script: benchmarks/ is sys.path[0]

    done = write_blocks(readme, readme_blocks(data))
    print(f"tables in {readme}: {', '.join(done) or 'none (no speed table markers)'}")
