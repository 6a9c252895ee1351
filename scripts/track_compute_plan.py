"""The tracks' compute plan, from measured per-run speeds: each training group of docs/tracks.md trained for
two short budgets on its track (``python -m train``, one torch and one numba thread, as the sweeps run it),
its steps per second the difference of steps over the difference of wall-clock (start-up and the final
evaluation cancel), and the hours a full run of the planned budget takes, one run alone and two side by side
on two cores (1.98x PPO, 2.14x SAC: ``docs/results/speed.json`` key ``train``). A group that pretrains (BC
then shielded PPO) learns at its base group's rate, plus the fixed cost of its pretraining: its short run's
wall-clock less the base group's. ``--groups`` replaces those groups' rows of an existing ``--json`` file.

    python scripts/track_compute_plan.py [--groups LABEL ...] [--json [PATH]]     (~15 min, quiet machine)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_JSON = ROOT / "docs" / "results" / "tracks" / "compute_plan.json"
SIDE_BY_SIDE = {"ppo": 1.98, "sac": 2.14}  # two single-thread runs at once against one alone (speed.json train)
BUDGET = {"ppo": 1_000_000, "sac": 200_000}  # environment steps per run
SEEDS = 5
#: (short, longer) budgets timed: PPO in updates of 2,048 samples (32 sub-envs x 64 steps), SAC past learning_starts
PROBES = {"ppo": (4096, 12288), "sac": (3000, 6000)}
DYNAMIC = ("dualarm/ModularDynamic-v1", "dualarm/BaxterDynamic-v1")
CROSSING = ("dualarm/BaxterCrossing-v1",)
#: group label -> (algo, flags, the tracks it runs on, the group it pretrains for or None)
GROUPS = {
    "shielded PPO": ("ppo", ["--shield", "rnn"], DYNAMIC + CROSSING, None),
    "residual PPO": ("ppo", ["--shield", "rnn", "--residual"], DYNAMIC + CROSSING, None),
    "PPO-Lagrangian": ("ppo", ["--constraint", "lagrangian"], DYNAMIC, None),
    "shielded SAC": ("sac", ["--shield", "rnn"], DYNAMIC + CROSSING, None),
    "BC then shielded PPO": ("ppo", ["--shield", "rnn", "--pretrain", "bc"], CROSSING, "shielded PPO"),
}


def wall_clock(env_id: str, algo: str, flags: list, steps: int) -> float:
    """Seconds one ``python -m train`` run of ``steps`` takes, start to end."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as folder:
        command = [sys.executable, "-m", "train", "--env", env_id, "--algo", algo, *flags, "--seed", "0",
                   "--timesteps", str(steps), "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress-bar",
                   "--log-dir", folder]
        start = time.perf_counter()
        done = subprocess.run(command, check=False, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
    if done.returncode:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    return wall


def measure(label: str, env_id: str) -> dict:
    algo, flags, _, base = GROUPS[label]
    short, longer = PROBES[algo]
    learner = GROUPS[base][1] if base else flags  # what learns after any pretraining
    walls = [wall_clock(env_id, algo, learner, steps) for steps in (short, longer)]
    rate = (longer - short) / (walls[1] - walls[0])
    fixed = 0.0
    if base:
        pretrained = wall_clock(env_id, algo, flags, short)
        fixed = pretrained - walls[0]
        walls.append(pretrained)
    hours = (BUDGET[algo] / rate + fixed) / 3600
    return {"group": label, "env": env_id, "algo": algo, "flags": flags, "probe_steps": [short, longer],
            "probe_wall_s": walls, "steps_per_s": rate, "pretraining_s": fixed, "budget_steps": BUDGET[algo],
            "hours_per_run": hours, "seeds": SEEDS, "hours_all_seeds_two_at_once": SEEDS * hours / SIDE_BY_SIDE[algo]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--groups", nargs="+", choices=tuple(GROUPS), default=tuple(GROUPS), metavar="LABEL",
                        help=f"the groups to time (default: all of {tuple(GROUPS)})")
    parser.add_argument("--json", nargs="?", const=DEFAULT_JSON, type=Path, metavar="PATH",
                        help=f"write the rows there (default path: {DEFAULT_JSON.relative_to(ROOT)})")
    args = parser.parse_args(argv)
    from dualarm_env.records import provenance

    started = provenance()
    rows = []
    print("| group | track | steps/s | h per run | h, 5 seeds, 2 at once |\n|---|---|---|---|---|")
    for label in args.groups:
        for env_id in GROUPS[label][2]:
            row = measure(label, env_id)
            rows.append(row)
            print(f"| {label} | {env_id} | {row['steps_per_s']:,.0f} | {row['hours_per_run']:.2f} | "
                  f"{row['hours_all_seeds_two_at_once']:.1f} |", flush=True)
    if args.json and args.json.is_file():  # the groups not timed now keep their rows
        timed = {(row["group"], row["env"]) for row in rows}
        rows = [row for row in json.loads(args.json.read_text())["rows"] if (row["group"], row["env"]) not in timed] + rows
    total = sum(row["hours_all_seeds_two_at_once"] for row in rows)
    print(f"total: {total:.1f} h of two-core compute for {SEEDS} seeds of every group")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"provenance": started, "budget_steps": BUDGET, "seeds": SEEDS,
                                         "side_by_side": SIDE_BY_SIDE, "rows": rows, "total_hours": total},
                                        indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
