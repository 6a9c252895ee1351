"""How stable the whole-body collision model's rule is in its number of samples N (dualarm_env/body.py):
per robot and N, over several seeds, the checked pairs and how many differ from the default's (N = 10,000,
seed 0), and the time one derivation takes.

    python benchmarks/collision_model.py [--samples 1000 2000 5000 10000 20000] [--seeds 1 2 3]
                                         [--json PATH] [--import MODULE] [--robots NAME ...]   (~3 min)
"""

from __future__ import annotations

import argparse
import json
import time

from _util import add_robot_arguments, chosen, provenance, quiet

with quiet():  # pybullet's import banner
    import dualarm_env
    from dualarm_env.body import SAMPLES, SEED, collision_model


def measure(robot, samples: int, seed: int, reference: set) -> dict:
    start = time.perf_counter()
    model = collision_model(robot, samples=samples, seed=seed)
    seconds = time.perf_counter() - start
    checked = set(model.checked)
    return {"samples": samples, "seed": seed, "checked": len(checked), "differ": len(checked ^ reference),
            "only_here": sorted(map(list, checked - reference)), "missing": sorted(map(list, reference - checked)),
            "derive_s": seconds}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", nargs="+", type=int, default=[1000, 2000, 5000, 10000, 20000])
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--json", help="also write the results to this file")
    add_robot_arguments(parser, "--robots", "robots")
    args = parser.parse_args(argv)
    names = chosen(parser, args, "--robots", lambda: dualarm_env.ROBOTS)
    results = {}
    print(f"{'robot':<12}{'N':>7}{'seed':>6}{'checked':>9}{'differ':>8}{'derive (s)':>12}")
    for name in names:
        robot = dualarm_env.get_robot(name)
        reference = set(collision_model(robot, samples=SAMPLES, seed=SEED).checked)
        rows = results[name] = [measure(robot, n, seed, reference) for n in args.samples for seed in args.seeds]
        for row in rows:
            print(f"{name:<12}{row['samples']:>7}{row['seed']:>6}{row['checked']:>9}{row['differ']:>8}"
                  f"{row['derive_s']:>12.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"provenance": provenance(), "reference": {"samples": SAMPLES, "seed": SEED},
                       "robots": results}, f, indent=1)


if __name__ == "__main__":
    main()
