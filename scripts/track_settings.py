"""What model errors cost the RNN planner: its return, as a policy behind the motor-aware shield and alone,
at candidate settings of the dynamic track (``mode="dynamic"``, ``physics="mujoco"``).

    python scripts/track_settings.py [--episodes 16] [--robots Modular Baxter] [--json PATH] [--readme PATH]
    python scripts/track_settings.py --from-json docs/results/tracks/dynamic_settings.json --readme docs/tracks.md

``--readme`` writes the table (every row's difference to the nominal planner behind the shield, paired per
task with a seeded bootstrap: ``evaluate.agents.statistics.paired_difference``) between the page's
``<!-- settings table -->`` and ``<!-- /settings table -->`` lines; without it the table is printed.

Each setting is one fixed draw of the model errors (dualarm_env/model_errors.py), declared as its own
range so that the shield's motor model is the setting's. Episodes run on the v1 ids' held-out evaluation
tasks (``task_split="eval"``, reset seeds 100000 + i), as ``python -m evaluate agents`` rolls planners out.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import dualarm_env  # noqa: F401  (registers the ids)
from dualarm_env.records import provenance, write_blocks
from evaluate.agents.statistics import paired_difference
from planners.policy import ExpertPolicy

SETTINGS = {  # name -> model errors
    "nominal": {},
    "delay 2": {"control_delay": 2},
    "delay 4": {"control_delay": 4},
    "effort 0.3": {"effort_scale": 0.3},
    "payload": {"payload": "robot"},
    "delay 2, effort 0.5, payload": {"control_delay": 2, "effort_scale": 0.5, "payload": "robot"},
    "track: delay 4, effort 0.5, payload": {"control_delay": 4, "effort_scale": 0.5, "payload": "robot"},
}
PAYLOAD = {"Modular": 0.2, "Baxter": 1.0}  # kg per hand: a tenth-ish of what each arm's motors can hold
TRACK = "track: delay 4, effort 0.5, payload"  # the setting the dynamic tracks run at (bold in the table)
TABLE = "<!-- settings table -->", "<!-- /settings table -->"


def episodes(robot: str, errors: dict, shield, seeds) -> dict:
    errors = {k: PAYLOAD[robot] if v == "robot" else v for k, v in errors.items()}
    env = gym.make(f"dualarm/{robot}-v1", mode="dynamic", physics="mujoco", task_split="eval", shield=shield,
                   **errors)
    policy = ExpertPolicy(env, "rnn")
    returns, ended, start = [], [], time.perf_counter()
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        first, done, total = True, False, 0.0
        while not done:
            action, _ = policy.predict(obs, episode_start=np.array([first]))
            first = False
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        returns.append(total)
        ended.append(info["termination_reason"])
    env.close()
    return {"errors": errors, "shield": shield or "none", "returns": returns, "mean_return": float(np.mean(returns)),
            "violations": [r for r in ended if r], "seconds": time.perf_counter() - start}


def settings_table(data: dict) -> list[str]:
    """The markdown table of a results file: per row its mean return and its difference to the same robot's
    nominal planner behind the shield on the same tasks, with a 95% bootstrap interval over the tasks."""
    header = ("| robot | setting | shield | mean return | vs nominal behind the shield [95% CI over tasks] | "
              "episodes ended by a violation |")
    lines = [header, "|---|---|---|---|---|---|"]
    nominal = {r["robot"]: r["returns"] for r in data["rows"] if r["setting"] == "nominal" and r["shield"] == "rnn"}
    for row in data["rows"]:
        robot, setting = row["robot"], row["setting"]
        if (setting == "nominal" and row["shield"] == "rnn") or robot not in nominal:  # no nominal row: no difference
            versus = "-"
        else:
            mean, lo, hi = paired_difference(row["returns"], nominal[robot])
            versus = f"{mean:+.1f} [{lo:+.1f}, {hi:+.1f}]"
        bold = setting == TRACK and row["shield"] == "rnn"
        if bold:
            robot, setting, versus = f"**{robot}**", f"**{setting}**", f"**{versus}**"
        lines.append(f"| {robot} | {setting} | {row['shield']} | {row['mean_return']:.1f} | {versus} | "
                     f"{len(row['violations'])} of {len(row['returns'])} |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--robots", nargs="+", default=["Modular", "Baxter"], choices=sorted(PAYLOAD))
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS), metavar="NAME",
                        help=f"the settings to run (default all: {', '.join(SETTINGS)})")
    parser.add_argument("--json", default=None, help="write the results here")
    parser.add_argument("--from-json", default=None, metavar="PATH", help="run nothing: the table of this file")
    parser.add_argument("--readme", default=None, metavar="PATH",
                        help=f"write the table between this page's {TABLE[0]} and {TABLE[1]} lines")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.readme is not None:  # before any episode: a bad page fails now, not after the run
        lines = Path(args.readme).read_text().split("\n") if Path(args.readme).is_file() else None
        if lines is None or TABLE[0] not in lines or TABLE[1] not in lines[lines.index(TABLE[0]):]:
            parser.error(f"--readme {args.readme} must be a file with a {TABLE[0]} line and a {TABLE[1]} line after it")
    if args.from_json:
        if not Path(args.from_json).is_file():
            parser.error(f"--from-json {args.from_json} is not a file")
        return _table(json.loads(Path(args.from_json).read_text()), args.readme, parser)
    seeds = [100000 + i for i in range(args.episodes)]
    out = {"provenance": provenance(), "episodes": args.episodes, "rows": []}
    for robot in args.robots:
        for name in args.settings:
            errors = SETTINGS[name]
            for shield in ("rnn", None):
                row = {"robot": robot, "setting": name, "seeds": seeds, **episodes(robot, errors, shield, seeds)}
                out["rows"].append(row)
                print(f"{robot:8s} {name:32s} shield {row['shield']:4s} return {row['mean_return']:6.1f} "
                      f"violations {len(row['violations'])}/{args.episodes} ({row['seconds']:.0f} s)", flush=True)
                if args.json:
                    with open(args.json, "w") as handle:
                        json.dump(out, handle, indent=1)
    _table(out, args.readme, parser)


def _table(data: dict, readme, parser):
    """Print the table, or write it into ``readme`` between the TABLE lines (checked by ``main``)."""
    table = settings_table(data)
    if readme is None:
        print("\n".join(table))
    else:
        write_blocks(readme, {TABLE: table})


if __name__ == "__main__":
    main()
