"""Sweeps: the grid a YAML file declares, one ``train.run(config)`` per trial, local or on Ray Tune.

    python -m train sweep SWEEP.yml [--backend local|ray] [--workers N] [--address ADDR] [--import MODULE ...]
    python -m train sweep SWEEP.yml --plan [--plan-json PATH [--readme PAGE]]   # time each group, print the grid's cost
    python -m train sweep SWEEP.yml --skip-evaluated FILE          # not the trials FILE already holds

The file (see ``train/sweeps/``)::

    log_dir: runs/benchmark          # every trial's run folder goes under it, exactly as one run writes it
    envs: [dualarm/Modular-v1]
    seeds: [0, 1, 2]
    methods:                         # one entry per method: any train config keys (algo, shield, ...)
      - {algo: ppo, shield: rnn}
      - {algo: sac, constraint: lagrangian}
      - {tuned: ppo_shielded}        # the config python -m train tune --best chose for each env
      - {tuned: sac, seeds: [0, 1]}  # a method's own seeds replace the file's
    budgets: {ppo: 500000, sac: 100000}   # timesteps per algorithm (optional)
    overrides: {eval_freq: 20000, eval_episodes: 10, progress_bar: false}   # every trial (optional)
    imports: [examples.dual_iiwa]    # modules that register the envs of your own robots (optional)

Trials = envs x methods x seeds. ``--plan`` trains nothing of the grid: it times each group (an env and a
method) at short budgets and prints the grid's compute plan (``train/compute_plan.py``), ``--plan-json PATH``
also writes it. Re-running the same command skips finished trials (their
``results.json`` reaches the budget) and resumes unfinished ones from their checkpoints, under either
backend. ``local`` (default) is a process pool with one torch thread per trial; ``ray`` runs the same
trials under Ray Tune on this machine or on the cluster at ``--address`` (``pip install -e
".[distributed]"``; multi-node clusters need the log_dir on storage every node sees).

``--skip-evaluated FILE`` leaves out the trials whose run an rl_benchmark.json already records (same env,
group and seed, trained to the budget): a grid trained and evaluated in parts (``python -m evaluate agents
--json FILE --keep-runs``) on machines whose run folders do not last.

``--import MODULE`` (repeatable) and the file's ``imports`` go into every trial's config (key ``imports``):
each trial, a fresh process under either backend, imports them before it resolves its env, and records
them in its run folder's config.yml and command.txt.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import yaml

BACKENDS = ("local", "ray")
SPEC_KEYS = ("log_dir", "envs", "seeds", "methods", "budgets", "overrides", "imports")


def packaged(path: Path) -> Path:
    """``path`` itself if it exists; else, for a path of the form ``train/...`` (as the docs name the shipped
    sweep and tuning files, relative to a clone's root), the installed package's file of that name if there
    is one, so that the documented commands work from any folder and from a wheel."""
    if path.exists() or path.is_absolute() or path.parts[:1] != ("train",):
        return path
    shipped = Path(__file__).resolve().parent.joinpath(*path.parts[1:])
    return shipped if shipped.is_file() else path


def read_spec(path, kind: str, keys: tuple) -> dict:
    """A sweep or tuning file (``kind``) as a mapping: a missing file, unknown keys and empty ``envs``,
    ``seeds`` or ``methods`` are errors naming what is allowed."""
    asked = Path(path)
    path = packaged(asked)
    if not path.is_file():
        looked = " (here nor among the installed train/ files)" if asked.parts[:1] == ("train",) else ""
        raise ValueError(f"{kind} file {path} does not exist{looked}")
    spec = yaml.safe_load(path.read_text()) or {}
    if not isinstance(spec, dict):
        raise TypeError(f"{path}: a {kind} file is a mapping with keys {keys}")
    unknown = set(spec) - set(keys)
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; allowed: {keys}")
    for key in ("envs", "seeds", "methods"):
        if not isinstance(spec.get(key), list) or not spec[key]:
            raise ValueError(f"{path}: {key!r} must be a non-empty list")
    return spec


def load_spec(path) -> dict:
    """The sweep file, checked: unknown keys and empty lists are errors naming what is allowed."""
    spec = read_spec(path, "sweep", SPEC_KEYS)
    if not all(isinstance(m, dict) for m in spec["methods"]):
        raise ValueError(f"{path}: every entry of 'methods' must be a mapping of train config keys")
    imports = spec.get("imports", [])
    if not isinstance(imports, list) or not all(isinstance(name, str) for name in imports):
        raise ValueError(f"{path}: 'imports' must be a list of module names, got {imports!r}")
    return {"log_dir": "runs/sweep", "budgets": {}, "overrides": {}, "imports": [], **spec}


def trials(spec: dict) -> list[dict]:
    """One train config per (env, method, seed), validated before anything runs (the spec's ``imports``
    first, then any a method or the overrides name, in each trial's ``imports``)."""
    from train.resolved import resolve

    out = []
    for env in spec["envs"]:
        for method in spec["methods"]:
            method, seeds = method_seeds(method, spec["seeds"])
            for seed in seeds:
                cfg = {**spec["overrides"], **tuned_method(env, method), "env": env, "seed": seed,
                       "log_dir": spec["log_dir"]}
                extra = cfg.get("imports", [])
                if spec.get("imports") and isinstance(extra, list):  # not a list: resolve_config names the error
                    cfg["imports"] = list(dict.fromkeys([*spec["imports"], *extra]))
                algo = cfg.get("algo", "ppo")
                if algo in spec["budgets"] and algo != "bc":  # bc takes no RL steps
                    cfg["timesteps"] = int(spec["budgets"][algo])
                resolve(cfg)  # a bad trial fails the sweep at once, naming the key
                out.append(cfg)
    return out


def method_seeds(method: dict, seeds: list) -> tuple[dict, list]:
    """A method entry without its own ``seeds`` key, and the seeds it runs: that key's (a non-empty list of
    ints) or the file's."""
    if "seeds" not in method:
        return method, seeds
    own = method["seeds"]
    if not (isinstance(own, list) and own and all(isinstance(s, int) and not isinstance(s, bool) for s in own)):
        raise ValueError(f"a method's 'seeds' must be a non-empty list of ints, got {own!r}")
    return {k: v for k, v in method.items() if k != "seeds"}, own


def tuned_method(env: str, method: dict) -> dict:
    """A method entry ``{tuned: NAME, ...}``: the config ``python -m train tune --best`` chose for ``env`` (a
    track without its own: its base id's, dualarm_env/tracks.py) and NAME (``train/hyperparams/tuned.yml``),
    the entry's other keys on top."""
    if "tuned" not in method:
        return method
    from dualarm_env.tracks import TRACKS
    from train.tune import TUNED_FILE

    table = (yaml.safe_load(TUNED_FILE.read_text()) if TUNED_FILE.is_file() else {}) or {}
    name, extra = method["tuned"], {k: v for k, v in method.items() if k != "tuned"}
    source = env if env in table or env not in TRACKS else TRACKS[env][0]  # a track: its base id's choice
    known = sorted(table.get(source, {}))
    if name not in known:
        raise ValueError(f"tuned method {name!r} has no entry for {source} in {TUNED_FILE.name}; known: {known}")
    chosen = {k: v for k, v in table[source][name].items() if k != "tuned_score"}
    return {**chosen, **extra, "hyperparams": {**chosen.get("hyperparams", {}), **extra.get("hyperparams", {})}}


def state_of(cfg: dict) -> str:
    """"done" (results reach the budget), "partial" (a checkpoint to resume) or "new"."""
    from train.resolved import resolve
    from train.run_folder import RunFolder

    resolved = resolve(cfg)
    folder = RunFolder.of(resolved)
    if folder.has_results() and (folder.results().get("timesteps", 0) >= resolved.timesteps
                                 or resolved.algo == "bc"):
        return "done"
    if folder.has_checkpoint():
        return "partial"
    return "new"


def evaluated(configs: list[dict], path) -> list[bool]:
    """Per trial, whether the rl_benchmark.json at ``path`` records its run: the same env, group
    (``run_data.group_of``) and seed, trained to at least the trial's budget."""
    from evaluate.agents.rl_benchmark import read_data, run_key
    from evaluate.agents.run_data import group_of
    from train.resolved import resolve

    if not Path(path).is_file():
        raise ValueError(f"--skip-evaluated {path} is not a file")
    steps = {}
    for r in read_data(path).get("runs", []):
        steps[run_key(r)] = max(steps.get(run_key(r), 0), r.get("timesteps", 0))
    done = []
    for cfg in configs:
        resolved = resolve(cfg)
        key = (resolved.env, group_of(resolved), resolved.seed)
        done.append(key in steps and (resolved.algo == "bc" or steps[key] >= resolved.timesteps))
    return done


def run_trial(cfg: dict, threads: int | None = None) -> dict:
    """One trial as ``train.run`` (resumed from its checkpoint if it has one, restarted if it has none);
    ``threads``: the batched env's compiled loop uses at most this many (trials side by side share the cores)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # two trials' torch threads would fight over 2 cores
    if threads is not None:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    from train.core import run
    from train.resolved import resolve
    from train.run_folder import RunFolder

    state = state_of(cfg)
    if state == "done":
        return {**RunFolder.of(resolve(cfg)).results(), "state": "skipped"}
    start = time.perf_counter()
    results = run({**cfg, "resume": state == "partial", "overwrite": state == "new", "progress_bar": False})
    results.pop("eval_history", None)
    return {**results, "state": "resumed" if state == "partial" else "trained", "trial_s": time.perf_counter() - start}


def _line(i: int, total: int, cfg: dict, result: dict) -> str:
    from train.compute_plan import method_label

    name = f"{cfg['env'].split('/')[-1]} {method_label(cfg)} s{cfg['seed']}"
    if result["state"] == "failed":
        return f"[{i}/{total}] {name:<42} failed   {result['error']}"
    return (f"[{i}/{total}] {name:<42} {result['state']:<8} steps {result.get('timesteps', 0):>8} "
            f"return {result.get('final_eval_return', float('nan')):8.1f} "
            f"collisions {result.get('train_collisions', 0):>5} limits {result.get('train_joint_limit_violations', 0):>5}")


def run_local(configs: list[dict], workers: int) -> list[dict]:
    """A fresh process per trial (nothing one trial imported or left behind reaches the next); a trial
    that fails is reported with its error and the others go on (re-running the sweep retries it)."""
    results = [None] * len(configs)
    threads = max(1, (os.cpu_count() or 1) // workers)  # each trial's share of the cores
    with ProcessPoolExecutor(max_workers=workers, max_tasks_per_child=1) as pool:
        futures = {pool.submit(run_trial, cfg, threads): i for i, cfg in enumerate(configs)}
        for done, future in enumerate(as_completed(futures), 1):
            i = futures[future]
            try:
                results[i] = future.result()
            except Exception as error:  # noqa: BLE001 - any failure of one trial is reported, not fatal
                results[i] = {"state": "failed", "error": f"{type(error).__name__}: {error}"}
            print(_line(done, len(configs), configs[i], results[i]), flush=True)
    return results


def run_ray(configs: list[dict], workers: int, address: str | None, log_dir: str) -> list[dict]:
    if not address:  # a local instance: no token authentication, no usage stats (set before ray is imported)
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
        from ray import tune
    except ImportError as error:
        raise ValueError("--backend ray needs Ray Tune: pip install -e \".[distributed]\"") from error
    root = Path(log_dir).resolve()
    if address:
        ray.init(address=address, include_dashboard=False, runtime_env={"working_dir": str(Path.cwd())})
    else:
        ray.init(num_cpus=workers, include_dashboard=False, _temp_dir=str(Path("/tmp") / "dualarm_ray"))
    try:
        def trainable(config):
            os.chdir(config["cwd"])
            tune.report({"result": json.dumps(run_trial(config["trial"], threads=1))})

        space = {"trial": tune.grid_search(configs), "cwd": str(Path.cwd())}
        tuner = tune.Tuner(tune.with_resources(trainable, {"cpu": 1}), param_space=space,
                           run_config=tune.RunConfig(storage_path=str(root / "ray"), name="sweep", verbose=0))
        grid = tuner.fit()
        by_trial = {}
        for result in grid:
            if result.error:
                raise RuntimeError(f"a trial failed under Ray: {result.error}")
            by_trial[json.dumps(result.config["trial"], sort_keys=True)] = json.loads(result.metrics["result"])
        results = [by_trial[json.dumps(cfg, sort_keys=True)] for cfg in configs]
        for i, (cfg, result) in enumerate(zip(configs, results), 1):
            print(_line(i, len(configs), cfg, result), flush=True)
        return results
    finally:
        ray.shutdown()


def summary(configs, results) -> str:
    lines = ["", f"{'trial':<50}{'state':>9}{'steps':>10}{'return':>9}{'collisions':>11}{'limits':>8}{'wall s':>9}"]
    for cfg, r in zip(configs, results):
        lines.append(f"{_line(0, 0, cfg, r).split('] ', 1)[1][:42]:<50}{r['state']:>9}{r.get('timesteps', 0):>10}"
                     f"{r.get('final_eval_return', float('nan')):>9.1f}{r.get('train_collisions', 0):>11}"
                     f"{r.get('train_joint_limit_violations', 0):>8}{r.get('wall_time', 0.0):>9.0f}")
    return "\n".join(lines)


def main(argv) -> int:
    p = argparse.ArgumentParser(prog="python -m train sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="the sweep's YAML file")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--workers", type=int, default=2, help="trials at a time (default 2)")
    p.add_argument("--address", help="ray: an existing cluster (ray://host:10001 or host:6379)")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="a module every trial imports first (repeatable), e.g. one that registers your robot")
    p.add_argument("--plan", action="store_true",
                   help="train nothing of the grid: time each group at short budgets and print the compute plan")
    p.add_argument("--plan-json", type=Path, metavar="PATH", help="with --plan: also write the plan there")
    p.add_argument("--readme", type=Path, metavar="PAGE",
                   help="with --plan-json: write the plan's table into this markdown page, between its "
                        "'<!-- plan table PATH -->' and '<!-- /plan table -->' lines")
    p.add_argument("--skip-evaluated", type=Path, metavar="FILE",
                   help="leave out the trials whose run this rl_benchmark.json records (env, group, seed, budget)")
    args = p.parse_args(argv)
    if args.plan_json and not args.plan:
        p.error("--plan-json needs --plan")
    if args.readme and not args.plan_json:
        p.error("--readme needs --plan-json PATH (the table is made from that file)")
    if args.readme and not args.readme.is_file():
        p.error(f"--readme {args.readme} is not a file")
    if args.workers < 1:
        p.error(f"--workers must be >= 1, got {args.workers}")
    if args.address and args.backend != "ray":
        p.error("--address needs --backend ray")
    try:
        spec = load_spec(args.spec)
        spec["imports"] = [*args.imports, *spec["imports"]]
        configs = trials(spec)
        if args.plan:
            from train.compute_plan import plan

            plan(configs, args.plan_json)
            if args.readme is not None:
                from train.compute_plan import PLAN_TABLE, write_plan_table

                if not write_plan_table(args.readme, args.plan_json):
                    print(f"{args.readme} has no {PLAN_TABLE[0].format(path=args.plan_json.as_posix())!r} line: "
                          "nothing written", file=sys.stderr)
            return 0
        if args.skip_evaluated is not None:
            recorded = evaluated(configs, args.skip_evaluated)
            print(f"{sum(recorded)} of {len(configs)} trials recorded in {args.skip_evaluated}: skipped", flush=True)
            configs = [cfg for cfg, done in zip(configs, recorded) if not done]
        states = [state_of(cfg) for cfg in configs]
        print(f"{len(configs)} trials: {states.count('done')} done, {states.count('partial')} to resume, "
              f"{states.count('new')} new ({args.backend}, {args.workers} at a time)", flush=True)
        if args.backend == "local":
            results = run_local(configs, args.workers)
        else:
            results = run_ray(configs, args.workers, args.address, spec["log_dir"])
    except (ValueError, TypeError) as error:
        print(f"python -m train sweep: error: {error}", file=sys.stderr)
        return 2
    print(summary(configs, results))
    failed = sum(r["state"] == "failed" for r in results)
    if failed:
        print(f"{failed} trial(s) failed (see above); run the same command again to retry them", file=sys.stderr)
    return 1 if failed else 0
