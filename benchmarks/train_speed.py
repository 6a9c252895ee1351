"""End-to-end training speed of shielded PPO and SAC: SB3 on DummyVecEnv against the batched vector env.

For each algorithm, ``train.run`` trains a shielded (RNN) agent on one env id for a fixed budget, three
ways, each in its own process: ``dummy`` (SB3's DummyVecEnv of DualArmEnvs, the hyperparameter file's
``default`` entry), ``batched`` (the batched vector env, the same hyperparameters) and ``batched, many envs``
(the batched env with the hyperparameter file's entry for the ``--many-from`` id: many sub-envs and the
learner settings for them). ``--side-by-side K`` also trains K copies of the many-env run at once, each in
its own process with one torch and one numba thread: their summed steps per second against one alone says
whether runs in parallel use the cores better than one run does. Steps per second are timed from the end of the first third of the budget (SAC:
after ``learning_starts``) to the end, and split by where the time went: stepping the envs (the VecEnv's
``step_wait`` and ``reset``) or the rest (the learner, SB3's bookkeeping, callbacks).

    python benchmarks/train_speed.py [--env ID] [--many-from ID] [--ppo-steps N] [--sac-steps N]   (~6 min)
                                     [--algos ppo sac] [--side-by-side K] [--json [PATH] [--note TEXT] [--readme [README.md]]]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _util import add_record_arguments, checked_record_arguments, print_tables, quiet, record, write_readme

PATHS = ("dummy", "batched", "batched, many envs")
MANY = "batched, many envs"


def measure_one(algo: str, path: str, env_id: str, many_from: str, steps: int) -> dict:
    """Train once in this process; return the timed steps per second and the share spent stepping envs."""
    from stable_baselines3.common.callbacks import BaseCallback

    from train import core
    from train.config import ZOO_KEYS, load_hyperparams

    with quiet():
        import dualarm_env  # noqa: F401
    clock = {"env": 0.0}

    def timed(method):
        def call(*args, **kwargs):
            start = time.perf_counter()
            out = method(*args, **kwargs)
            clock["env"] += time.perf_counter() - start
            return out

        return call

    make = core._vec_env

    def timed_vec_env(cfg, n_envs, folder=None, normalize=False, training=True):
        venv = make(cfg, n_envs, folder, normalize=normalize, training=training)
        if training:  # the envs' own stepping, inside VecNormalize (wrappers stay as they are)
            inner = getattr(venv, "venv", venv)
            inner.step_wait, inner.reset = timed(inner.step_wait), timed(inner.reset)
        return venv

    core._vec_env = timed_vec_env
    from_step = max(steps // 3, load_hyperparams(algo, env_id).get("learning_starts", 0))

    class Mark(BaseCallback):
        def _on_step(self):
            if "t0" not in clock and self.num_timesteps >= from_step:
                clock.update(t0=time.perf_counter(), steps0=self.num_timesteps, env0=clock["env"])
            return True

    learn = core.algo_class(algo).learn

    def learn_with_mark(self, *args, callback=None, **kwargs):
        callbacks = [*(callback or []), Mark()]
        return learn(self, *args, callback=callbacks, **kwargs)

    core.algo_class(algo).learn = learn_with_mark
    config = {"env": env_id, "algo": algo, "shield": "rnn", "seed": 0, "timesteps": steps, "eval_freq": 0,
              "eval_episodes": 1, "checkpoint_freq": 0, "progress_bar": False,
              "vec_env": "dummy" if path == "dummy" else "batched"}
    if path == "batched, many envs":
        entry = load_hyperparams(algo, many_from)
        config["n_envs"] = entry["n_envs"]
        config["hyperparams"] = {k: v for k, v in entry.items() if k not in (*ZOO_KEYS, "normalize", "policy")}
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        results = core.run({**config, "log_dir": folder})
        end = time.perf_counter()
    wall = end - clock["t0"]
    timed_steps = results["timesteps"] - clock["steps0"]
    env_share = (clock["env"] - clock["env0"]) / wall
    return {"steps_per_s": timed_steps / wall, "env_share": env_share, "timed_steps": timed_steps,
            "n_envs": core.resolve_config(config)["n_envs"], "total_wall_s": end - start,
            "hyperparams": config.get("hyperparams", {})}


def _one(algo: str, path: str, args, steps: int, env: dict | None = None) -> subprocess.Popen:
    """One ``--one`` run started in its own process (``env``: extra environment variables)."""
    import os

    command = [sys.executable, str(Path(__file__).resolve()), "--one", algo, path, args.env, args.many_from, str(steps)]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})})


def _measured(processes: list[subprocess.Popen]) -> list[dict]:
    """The rows of runs started by ``_one`` (all running at once), once each has finished."""
    rows = []
    for process in processes:
        out, err = process.communicate()
        if process.returncode:
            raise RuntimeError(f"a timed run failed:\n{err[-3000:]}")
        rows.append(json.loads(out.strip().splitlines()[-1]))
    return rows


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "--one":
        algo, path, env_id, many_from, steps = argv[1], argv[2], argv[3], argv[4], int(argv[5])
        print(json.dumps(measure_one(algo, path, env_id, many_from, steps)))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="dualarm/Baxter-v0", help="the env id trained on (default dualarm/Baxter-v0)")
    parser.add_argument("--many-from", default="dualarm/Baxter-v1",
                        help="the hyperparameter entry of the many-env runs (default dualarm/Baxter-v1)")
    parser.add_argument("--ppo-steps", type=int, default=24576, help="PPO's budget per run (default 24576)")
    parser.add_argument("--sac-steps", type=int, default=6000, help="SAC's budget per run (default 6000)")
    parser.add_argument("--algos", nargs="+", choices=("ppo", "sac"), default=["ppo", "sac"],
                        help="the algorithms to time (default both)")
    parser.add_argument("--side-by-side", type=int, default=1, metavar="K",
                        help="also train K many-env runs at once, one thread each (default 1: not measured)")
    add_record_arguments(parser)
    args = parser.parse_args(argv)
    if args.side_by_side < 1:
        parser.error(f"--side-by-side must be >= 1, got {args.side_by_side}")
    machine = checked_record_arguments(parser, args)
    rows = {}
    budgets = {"ppo": args.ppo_steps, "sac": args.sac_steps}
    for algo in args.algos:
        steps = budgets[algo]
        for path in PATHS:
            rows[f"{algo} {path}"] = {"algo": algo, "path": path, **_measured([_one(algo, path, args, steps)])[0]}
        base = rows[f"{algo} dummy"]["steps_per_s"]
        for path in PATHS:
            rows[f"{algo} {path}"]["x_dummy"] = rows[f"{algo} {path}"]["steps_per_s"] / base
        if args.side_by_side > 1:
            threads = {"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
            alone = _measured([_one(algo, MANY, args, steps, threads)])[0]
            runs = _measured([_one(algo, MANY, args, steps, threads) for _ in range(args.side_by_side)])
            total = sum(r["steps_per_s"] for r in runs)
            rows[f"{algo} {MANY}, {args.side_by_side} side by side"] = {
                "algo": algo, "path": MANY, "side_by_side": args.side_by_side, **runs[0], "steps_per_s": total, "per_run_steps_per_s": [r["steps_per_s"] for r in runs],
                "alone_steps_per_s": alone["steps_per_s"], "x_alone": total / alone["steps_per_s"],
                "x_dummy": total / base, "env_share": sum(r["env_share"] for r in runs) / len(runs)}
    settings = {"env": args.env, "many_from": args.many_from, "algos": args.algos, "ppo_steps": args.ppo_steps,
                "sac_steps": args.sac_steps, "side_by_side": args.side_by_side}
    result = {"settings": settings, "rows": rows}
    print_tables("train", result, machine)
    if args.json is not None:
        data = record(args.json, "train", result, machine)
        if args.readme is not None:
            write_readme(args.readme, data)


if __name__ == "__main__":
    main()
