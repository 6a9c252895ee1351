"""python -m train: one training run into runs/{algo}/{envname}_{shield}_s{seed}/.

    python -m train --env dualarm/Modular-v1 --algo sac --shield rnn --seed 0 --timesteps 200000
    python -m train --algo ppo --shield none --timesteps 100000 --n-envs 4 --pretrain bc
    python -m train --algo ppo --shield rnn --timesteps 400000 --resume      # continue a run in chunks
    python -m train --algo sac -p learning_rate=0.0001 -p gradient_steps=8  # override hyperparameters
    python -m train --algo ppo --constraint penalty --cost-weight 10          # cost shaping (no termination)
    python -m train --algo ppo --shield rnn --residual                        # residual RL on the planner
    python -m train --algo bc --bc-steps 20000                                # imitation of the planner only
    python -m train sweep train/sweeps/modular.yml [--backend local|ray] [--workers N] [--address ADDR]
    python -m train tune train/tuning/modular.yml --trials 12 [--backend local|ray] [--best PATH] [--report-dir DIR]
    python -m train --import examples.dual_iiwa --env dualarm/DualIiwa-v0 --shield rnn   # a robot of your own
    python -m train options [--readme docs/training.md]     # every config key and flag, as a markdown table
"""

from __future__ import annotations

import argparse
import json
import sys

from train.config import build_parser, config_of_args
from train.core import run


def parse_args(argv):
    """The flags of ``argv`` (``train.config.TrainConfig`` declares them)."""
    parser = build_parser(prog="python -m train", description=__doc__,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(argv)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "sweep":
        from train.sweep import main as sweep_main

        return sweep_main(argv[1:])
    if argv and argv[0] == "tune":
        from train.tune import main as tune_main

        return tune_main(argv[1:])
    if argv and argv[0] == "options":
        return options_main(argv[1:])
    config = config_of_args(parse_args(argv), argv)
    try:
        results = run(config)
    except (ValueError, TypeError, FileExistsError) as error:
        print(f"python -m train: error: {error}", file=sys.stderr)
        return 2
    results.pop("eval_history")
    print(json.dumps(results, indent=2))
    return 0


def options_main(argv) -> int:
    """Print the options table, or with ``--readme PATH`` write it between PATH's train options markers."""
    from pathlib import Path

    from dualarm_env.records import write_blocks
    from train.config import OPTIONS_TABLE, options_table

    parser = argparse.ArgumentParser(prog="python -m train options", description=options_main.__doc__)
    parser.add_argument("--readme", type=Path, metavar="PATH", help="a markdown file with the markers "
                        f"{OPTIONS_TABLE[0]!r} ... {OPTIONS_TABLE[1]!r}")
    args = parser.parse_args(argv)
    if args.readme is None:
        print("\n".join(options_table()))
        return 0
    if not args.readme.is_file():
        parser.error(f"--readme {args.readme} is not a file")
    try:
        done = write_blocks(args.readme, {OPTIONS_TABLE: options_table()})
    except ValueError as error:
        parser.error(f"--readme {error}")
    if not done:
        parser.error(f"--readme {args.readme} has no {OPTIONS_TABLE[0]!r} line")
    print(f"options table written into {args.readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
