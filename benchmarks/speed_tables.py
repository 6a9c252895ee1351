"""The README's speed tables, made from docs/results/speed.json (what the speed benchmarks write with --json).

    python benchmarks/speed_tables.py [--json PATH] [--readme [README.md]]    (no measurement; prints without --readme)

Each table lies between a ``<!-- speed table NAME -->`` line and the next ``<!-- /speed table -->`` line:
NAME ``env`` (benchmarks/env_speed.py), ``vector`` (vector_speed.py), ``train`` (train_speed.py), ``planner``
(planner_speed.py), ``shield``, ``attacks`` and ``latency`` (shield_speed.py). A table's first line names the
command, the machine, the date, the commit and the load.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dualarm_env.records import machine_line, write_blocks

SPEED_JSON = Path(__file__).resolve().parents[1] / "docs" / "results" / "speed.json"
END = "<!-- /speed table -->"


def marker(name: str) -> tuple[str, str]:
    return f"<!-- speed table {name} -->", END


def _caption(command: str, what: str, entry: dict) -> list[str]:
    return [f"`{command}` ({what}). Measured on {machine_line(entry['machine'])}.", ""]


FIELDS = {  # (speed.json key, section) -> the fields that name each of its rows
    ("env", "ours"): ("env", "mode", "physics"),
    ("vector", "rows"): ("env", "mode", "shield", "sub_envs", "physics"),
    ("train", "rows"): ("algo", "path"),
    ("shield", "results"): ("env", "mode", "shield"),
    ("shield", "attacks"): ("env", "mode", "attack"),
    ("shield", "latency"): ("env", "mode", "shield", "attack"),
}
MANY = "batched, many envs"  # train_speed.py's many-env path


def rows_of(entry: dict, key: str, section: str) -> list[dict]:
    """A section's rows (a dict of rows by name, in order), each with the fields FIELDS names. A speed.json
    written before the rows held them names them only in the row's name, the fields joined by spaces (the
    engine last, left out for PyBullet; train: ``algo path``, with ``, K side by side`` after the path):
    they are read from it here, the row's own fields first."""
    fields = FIELDS[key, section]
    rows = []
    for name, row in entry[section].items():
        named = dict(zip(fields, name.split(" ", len(fields) - 1)))
        if key == "vector" and named.get("sub_envs", "single") != "single":
            named["sub_envs"] = int(named["sub_envs"])
        if key == "train" and named["path"].endswith(" side by side"):
            path, together = named["path"].rsplit(", ", 1)
            named.update(path=path, side_by_side=int(together.split()[0]))
        rows.append({**named, **row})
    return rows


def _stat(stat: dict, digits: int = 0) -> str:
    return f"{stat['median']:.{digits}f} / {stat['p95']:.{digits}f}"


def env_table(entry: dict) -> list[str]:
    """benchmarks/env_speed.py's results: steps per second (and as a multiple of PandaReach-v3's in the same
    run), reset and load times, per env and mode."""
    panda = entry.get("panda_reach")
    s = entry["settings"]
    lines = _caption("python benchmarks/env_speed.py --json",
                     f"{s['steps']:,} random-action steps per env at the default rates, 20 physics substeps of "
                     f"2 ms per step; reset: median of {s['resets']}; load: `gym.make` + first reset, median of "
                     f"{s['loads']}", entry)
    rows = rows_of(entry, "env", "ours")
    engines = {r.get("physics") or "pybullet" for r in rows} != {"pybullet"}  # a column if two
    lines += ["| env | mode | " + ("physics | " if engines else "") + "steps/s | x PandaReach-v3 | reset (ms) | load (ms) |",
              "|---|---|" + ("---|" if engines else "") + "---|---|---|---|"]
    for r in rows:
        ratio = f"{r['x_panda']:.2f}" if panda is not None else "not measured"
        engine = f"{r.get('physics') or 'pybullet'} | " if engines else ""
        lines.append(f"| {r['env']} | {r['mode']} | {engine}{r['steps_per_s']:,.0f} | {ratio} | {r['reset_ms']:.2f} "
                     f"| {r['load_ms']:.1f} |")
    if panda is None:
        lines.append("| PandaReach-v3 (panda-gym) | - | " + ("pybullet | " if engines else "")
                     + "not measured (panda-gym not installed) | - | - | - |")
    else:
        lines.append("| PandaReach-v3 (panda-gym) | - | " + ("pybullet | " if engines else "")
                     + f"{panda['steps_per_s']:,.0f} | 1.00 | {panda['reset_ms']:.2f} | {panda['load_ms']:.1f} |")
    return lines


def planner_table(entry: dict) -> list[str]:
    """benchmarks/planner_speed.py's results: the tick of each planner along each paper scenario, in parts,
    against the daqp planner's and a bare daqp.solve of the RNN's own QPs."""
    lines = _caption("python benchmarks/planner_speed.py --json",
                     f"{entry['settings']['duration_s']:g} s of each paper scenario at 1 kHz in kinematic mode; microseconds, "
                     "median / p95 over the ticks; kinematics evaluated fresh each tick", entry)
    lines += [("| robot / scenario | planner | tick (us) | kinematics (us) | composing the QP (us) | solver (us) "
              "| x daqp planner's tick | x bare daqp.solve | collision rows kept (mean) | solver iterations (mean) |"),
              "|---|---|---|---|---|---|---|---|---|---|"]
    by_scenario = {}
    for r in entry["ticks"]:
        by_scenario.setdefault(f"{r['robot']}/{r['scenario']}", []).append(r)
    for key, rows in by_scenario.items():
        for r in rows:
            lines.append(f"| {key} | {r['planner']} | {_stat(r['tick'])} | {_stat(r['kinematics'])} | "
                         f"{_stat(r['problem'])} | {_stat(r['solver'])} | {r['x_daqp_planner']:.2f} | "
                         f"{r['x_bare_daqp']:.2f} | {r['collision_rows_mean']:.1f} | {r['iterations_mean']:.1f} |")
        if key in entry["bare_daqp"]:
            lines.append(f"| {key} | bare `daqp.solve` of the RNN's QPs | {_stat(entry['bare_daqp'][key])} "
                         "| - | - | - | - | 1.00 | - | - |")
    return lines


def shield_table(entry: dict) -> list[str]:
    """benchmarks/shield_speed.py's rollouts: RL steps per second with and without the shield, and what each
    filter call cost and did."""
    lines = _caption("python benchmarks/shield_speed.py --json",
                     f"random actions, {entry['settings']['steps']:,} RL steps of 20 physics steps per rollout; filter call: "
                     "one shield call per physics step, microseconds, median / p95, in a second, instrumented "
                     "rollout", entry)
    lines += [("| env | mode | shield | RL steps/s | x unshielded | filter call (us) | calls with a collision row "
              "| RNN iterations (mean / p95) | RNN fallbacks | action changed | episodes ended by a violation |"),
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows_of(entry, "shield", "results"):
        env_id, mode, shield = r["env"], r["mode"], r["shield"]
        if shield == "None":
            cells = ["none", f"{r['steps_per_s']:,.0f}", "1.00", *["-"] * 5]
        else:
            rnn = shield == "rnn"
            cells = [shield, f"{r['steps_per_s']:,.0f}", f"{r['x_none']:.2f}", _stat(r["call"], 1),
                     f"{r['with_rows_rate']:.1%}",
                     f"{r['iterations_mean']:.1f} / {r['iterations_p95']:.0f}" if rnn else "-",
                     f"{r['fallback_rate']:.2%}" if rnn else "-", f"{r['active_rate']:.1%}"]
        lines.append(f"| {env_id} | {mode} | " + " | ".join(cells) + f" | {r['violations']} |")
    return lines


def attacks_table(entry: dict) -> list[str]:
    """benchmarks/shield_speed.py's chosen actions (``planners/attacks.py``) against the RNN shield."""
    steps = max(100, entry["settings"]["steps"] // 4)
    lines = _caption("python benchmarks/shield_speed.py --json",
                     f"the RNN shield under chosen actions, {steps} RL steps each, no termination", entry)
    lines += [("| env | mode | attack | RNN fallbacks | infeasible steps | collisions | limit violations "
              "| worst gap (m) |"), "|---|---|---|---|---|---|---|---|"]
    for r in rows_of(entry, "shield", "attacks"):
        lines.append(f"| {r['env']} | {r['mode']} | {r['attack']} | {r['fallback_rate']:.2%} | {r['infeasible_steps']} | "
                     f"{r['collisions']} | {r['limit_violations']} | {r['worst_gap_m']:.1e} |")
    return lines


def latency_table(entry: dict) -> list[str]:
    """benchmarks/shield_speed.py's latency section: the per-call latency distribution of each backend under
    every attack, the calls longer than the physics period, the fallbacks and violations, and the shielded /
    unshielded speed on the same actions."""
    vector_envs, rows = entry["settings"]["vector_envs"], entry["latency"]
    period = next(iter(rows.values()))["period_ms"]
    lines = _caption("python benchmarks/shield_speed.py --json",
                     "each backend under each attack of `planners/attacks.py`, 250 RL steps = 5,000 filter calls, "
                     f"the first 200 dropped; milliseconds per call; over the period: calls longer than the {period:g} "
                     "ms physics step they filter; max CPU time: the largest call's CPU time (its own work, not the time the "
                     "operating system gave other processes); x unshielded: the shielded env's speed over the unshielded env's "
                     f"on the same actions, one env and the batched env of {vector_envs} sub-envs", entry)
    lines += [("| env | mode | shield | attack | p50 (ms) | p99 (ms) | p99.9 (ms) | max (ms) | over the period | max CPU time (ms) "
               f"| RNN fallbacks | violating steps | x unshielded (one env) | x unshielded ({vector_envs} sub-envs) |"),
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows_of(entry, "shield", "latency"):
        fallbacks = f"{r['fallback_rate']:.1%}" if r["shield"] == "rnn" else "-"
        lines.append(f"| {r['env']} | {r['mode']} | {r['shield']} | {r['attack']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | "
                     f"{r['p999_ms']:.3f} | {r['max_ms']:.2f} | {r['over_period_calls']} | {r['max_cpu_ms']:.2f} | {fallbacks} | "
                     f"{r['violating_steps']} | {r['x_unshielded']:.2f} | {r['x_unshielded_vector']:.2f} |")
    return lines


def vector_table(entry: dict) -> list[str]:
    """benchmarks/vector_speed.py's results: the batched vector env's steps per second against one DualArmEnv,
    shielded and not, and its memory."""
    s = entry["settings"]
    lines = _caption("python benchmarks/vector_speed.py --json",
                     f"random actions at the default rates, {s['seconds']:g} s per row after "
                     f"{s['warmup_steps']} vector steps, each row in its own process", entry)
    rows = rows_of(entry, "vector", "rows")
    engines = {r.get("physics") or "pybullet" for r in rows} != {"pybullet"}  # a column if two
    lines += [("| env | mode | " + ("physics | " if engines else "") + "shield | sub-envs | steps/s | x one DualArmEnv "
               "| x unshielded | RSS (MB) | MB per added sub-env | PyBullet clients |"),
              "|---|---|" + ("---|" if engines else "") + "---|---|---|---|---|---|---|---|"]
    for r in rows:
        single = r["sub_envs"] == "single"
        cells = ["one DualArmEnv" if single else str(r["sub_envs"]), f"{r['steps_per_s']:,.0f}",
                 "1.0" if single else f"{r['x_single']:.1f}", "-" if single else f"{r['x_unshielded']:.2f}",
                 f"{r['rss_mb']:.0f}", "-" if r.get("rss_mb_per_sub_env") is None else f"{r['rss_mb_per_sub_env']:.1f}",
                 str(r["pybullet_clients"])]
        engine = f"{r.get('physics') or 'pybullet'} | " if engines else ""
        lines.append(f"| {r['env']} | {r['mode']} | {engine}{r['shield']} | " + " | ".join(cells) + " |")
    return lines


def train_table(entry: dict) -> list[str]:
    """benchmarks/train_speed.py's results: end-to-end training steps per second of shielded PPO and SAC on
    SB3's DummyVecEnv and on the batched vector env, and the share of time spent stepping the envs."""
    s = entry["settings"]
    lines = _caption("python benchmarks/train_speed.py --json",
                     f"shielded (rnn) training on {s['env']}, timed from a third of the budget (SAC: from "
                     f"learning_starts); many envs: the hyperparameters of {s['many_from']}", entry)
    lines += ["| algorithm | envs stepped by | sub-envs | steps/s | x DummyVecEnv | time stepping envs |",
              "|---|---|---|---|---|---|"]
    for r in rows_of(entry, "train", "rows"):
        how = {"dummy": "DummyVecEnv", "batched": "batched vector env",
               MANY: "batched vector env, many-env hyperparameters"}[r["path"]]
        if r.get("side_by_side"):  # K runs side by side, one thread each: their summed steps/s
            how = (f"{r['side_by_side']} many-env runs side by side, 1 thread each ({r['x_alone']:.2f}x one alone at "
                   f"{r['alone_steps_per_s']:,.0f})")
        lines.append(f"| {r['algo'].upper()} | {how} | {r['n_envs']} | {r['steps_per_s']:,.0f} | {r['x_dummy']:.2f} | "
                     f"{r['env_share']:.0%} |")
    return lines


TABLES = {"env": ("env", env_table), "vector": ("vector", vector_table), "train": ("train", train_table),
          "planner": ("planner", planner_table), "shield": ("shield", shield_table), "attacks": ("shield", attacks_table),
          "latency": ("shield", latency_table)}  # marker name -> (speed.json key, table function)


def tables_of(key: str, result: dict, machine: dict) -> str:
    """The markdown tables of one benchmark's ``result`` (what it writes under ``key`` of speed.json, measured
    on ``machine``): what the script prints, the same text its README blocks get."""
    entry = {"machine": machine, **result}
    return "\n\n".join("\n".join(function(entry)) for name, (of, function) in TABLES.items() if of == key)


def readme_blocks(data: dict) -> dict:
    """The README's marked blocks made from speed.json's content (its keys that are present)."""
    return {marker(name): function(data[key]) for name, (key, function) in TABLES.items() if key in data}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=SPEED_JSON, help="the speed.json to read (default: the committed one)")
    parser.add_argument("--readme", type=Path, nargs="?", const=Path("README.md"),
                        help="write the tables into this markdown file's marked blocks (default README.md)")
    args = parser.parse_args(argv)
    if not args.json.is_file():
        parser.error(f"--json {args.json} is not a file")
    if args.readme is not None and not args.readme.is_file():
        parser.error(f"--readme {args.readme} is not a file")
    blocks = readme_blocks(json.loads(args.json.read_text()))
    if args.readme is None:
        for (begin, end), lines in blocks.items():
            print("\n".join([begin, *lines, end, ""]))
        return 0
    try:
        done = write_blocks(args.readme, blocks)
    except ValueError as error:
        parser.error(f"--readme {error}")
    print(f"tables in {args.readme}: {', '.join(done) or 'none (no speed table markers)'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
