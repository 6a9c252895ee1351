"""python -m train.zoo SCRIPT [ARGS...]: an rl-baselines3-zoo script (train, enjoy, record_video, ...)
with this library's environments registered, for the scripts that have no ``--gym-packages`` option.

    python -m train.zoo record_video --algo ppo --env dualarm/Modular-v1 -f logs/ -n 500
"""

from __future__ import annotations

import runpy
import sys

SCRIPTS = ("train", "enjoy", "record_video", "record_training")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in SCRIPTS:
        print(f"python -m train.zoo: error: the first argument must be one of {SCRIPTS}", file=sys.stderr)
        return 2
    try:
        import rl_zoo3  # noqa: F401
    except ImportError:
        print("python -m train.zoo: error: rl-baselines3-zoo is not installed (pip install rl_zoo3)", file=sys.stderr)
        return 2
    import dualarm_env  # noqa: F401  (registers the ids)

    sys.argv = [f"rl_zoo3.{argv[0]}", *argv[1:]]
    runpy.run_module(f"rl_zoo3.{argv[0]}", run_name="__main__")
    return 0


if __name__ == "__main__":
    sys.exit(main())
