"""Tuning: one Optuna study (TPE sampler, median pruner) per env and method, every study on the same budget.

    python -m train tune TUNE.yml --trials N [--backend local|ray] [--workers N] [--address ADDR]
                                  [--best PATH] [--report-dir DIR]

The file (see ``train/tuning/``)::

    log_dir: runs/tuning               # one folder per study, one per trial under it (its seeds' run folders)
    envs: [dualarm/Modular-v1]
    seeds: [0, 1]                      # every trial trains each seed; its score is their mean validation return
    budget: {ppo: 200000, sac: 60000}  # environment steps per seed of one trial, per algorithm
    reports: 4                         # the score is reported (and the trial may be pruned) 4 times
    overrides: {eval_episodes: 10}     # train config keys of every trial (optional)
    space:                             # searched in every study (optional)
      learning_rate: {log: [1.0e-5, 1.0e-3]}
      net_arch: {choice: [[64, 64], [256, 256]]}
    methods:                           # one study per env and method: its config and its own knobs
      - name: ppo_shielded
        config: {algo: ppo, shield: rnn}
        space: {max_tracking_error: {choice: [null, 0.3]}}

A knob is a train config key (``max_tracking_error``, ``cost_limit``, ``residual_scale``, ``lambda_lr``,
...), ``net_arch`` (the policy's hidden layers) or any SB3 keyword of the algorithm (``learning_rate``,
``gradient_steps``, ...). Its range is ``{log: [lo, hi]}``, ``{uniform: [lo, hi]}``, ``{int: [lo, hi]}``
or ``{choice: [...]}``.

Scores are the training runs' own final evaluations: deterministic episodes on ``task_split="train"`` tasks
drawn from validation seeds (``seed + 10000`` on), never the evaluation split ``python -m evaluate agents``
scores. A trial trains its seeds in ``reports`` chunks (each a resume of the last) and reports their mean
after each; the median pruner stops a trial whose score is below the median of earlier trials at that point.

Every study gets ``--trials`` finished trials (complete or pruned) of at most ``len(seeds) x budget`` steps
each: the same budget in steps for every method of one algorithm, on every robot. Re-running the command
resumes: the studies live in ``log_dir/optuna.journal``; a trial cut off by a stopped run is tried again
with the same parameters, from its runs' checkpoints (so run one command per journal at a time;
``--summary-only`` runs nothing and may run beside it). ``--best PATH`` merges each study's best
configuration into a tuned-hyperparameters file (``train/hyperparams/tuned.yml``: sweep methods name
them as ``{tuned: NAME}``); ``--report-dir DIR`` writes every trial of each study (config, score, steps,
wall-clock) as ``DIR/{study}.json`` and a table of the folder's studies in ``DIR/README.md``. Both write a
study only once it has all ``--trials`` trials.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import multiprocessing
import os
import shutil
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

BACKENDS = ("local", "ray")
SPEC_KEYS = ("log_dir", "envs", "seeds", "budget", "reports", "overrides", "space", "methods", "imports",
             "sampler_seed", "startup_trials")
METHOD_KEYS = ("name", "config", "space")
RANGES = ("log", "uniform", "int", "choice")
TUNED_FILE = Path(__file__).parent / "hyperparams" / "tuned.yml"
JOURNAL = "optuna.journal"


# ---- the file -------------------------------------------------------------------------------------------
def _check_range(where: str, name: str, spec) -> None:
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in RANGES:
        raise ValueError(f"{where}: knob {name!r} must be one of {{log|uniform|int: [lo, hi]}} or "
                         f"{{choice: [...]}}, got {spec!r}")
    kind, values = next(iter(spec.items()))
    if not isinstance(values, list) or not values:
        raise ValueError(f"{where}: knob {name!r}: {kind} takes a non-empty list, got {values!r}")
    if kind == "choice":
        return
    if len(values) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values) \
            or not values[0] < values[1]:
        raise ValueError(f"{where}: knob {name!r}: {kind} takes [lo, hi] with lo < hi, got {values!r}")
    if kind == "log" and values[0] <= 0:
        raise ValueError(f"{where}: knob {name!r}: log needs lo > 0, got {values!r}")
    if kind == "int" and not all(isinstance(v, int) for v in values):
        raise ValueError(f"{where}: knob {name!r}: int takes integer bounds, got {values!r}")


def load_spec(path) -> dict:
    """The tuning file, checked: unknown keys, empty lists and bad ranges are errors naming what is allowed."""
    from train.sweep import read_spec

    spec = read_spec(path, "tuning", SPEC_KEYS)
    spec = {"log_dir": "runs/tuning", "budget": {}, "reports": 4, "overrides": {}, "space": {}, "imports": [],
            "sampler_seed": 0, "startup_trials": 5, **spec}
    if not isinstance(spec["budget"], dict) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in spec["budget"].values()):
        raise ValueError(f"{path}: 'budget' maps an algorithm to a positive number of steps, got {spec['budget']!r}")
    for key in ("reports", "startup_trials"):
        if not isinstance(spec[key], int) or isinstance(spec[key], bool) or spec[key] < (1 if key == "reports" else 0):
            raise ValueError(f"{path}: {key!r} must be a {'positive' if key == 'reports' else 'non-negative'} int, "
                             f"got {spec[key]!r}")
    names = []
    for method in spec["methods"]:
        if not isinstance(method, dict) or set(method) - set(METHOD_KEYS) or not isinstance(method.get("name"), str) \
                or not isinstance(method.get("config", {}), dict):
            raise ValueError(f"{path}: every method is a mapping with 'name' (text), 'config' (train config keys) "
                             f"and 'space' (knobs), got {method!r}")
        names.append(method["name"])
        for name, rng in {**spec["space"], **method.get("space", {})}.items():
            _check_range(f"{path}: method {method['name']!r}", name, rng)
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: method names must be unique, got {names}")
    for env in spec["envs"]:
        for method in spec["methods"]:
            algo = method.get("config", {}).get("algo", "ppo")
            if algo != "bc" and algo not in spec["budget"]:
                raise ValueError(f"{path}: method {method['name']!r} trains {algo}: 'budget' needs an {algo!r} entry")
            for values in _corner_values(spec, method):  # every knob's extremes resolve, before anything runs
                trial_configs(spec, env, method, values)
    return spec


def _corner_values(spec: dict, method: dict) -> list[dict]:
    space = {**spec["space"], **method.get("space", {})}
    low = {name: next(iter(r.values()))[0] for name, r in space.items()}
    high = {name: next(iter(r.values()))[-1] for name, r in space.items()}
    return [low, high]


def studies(spec: dict) -> list[tuple[str, str, dict]]:
    """(study name, env, method) for every env and method of the file."""
    return [(f"{env.split('/')[-1]}-{method['name']}", env, method) for env in spec["envs"] for method in spec["methods"]]


# ---- one trial's configs ----------------------------------------------------------------------------------
def method_config(env: str, method: dict, values: dict) -> dict:
    """The method's train config with knob ``values`` in place: config keys as themselves, ``net_arch`` in the
    policy's kwargs (over the hyperparameter file's), anything else as an SB3 hyperparameter."""
    from train.config import DEFAULTS, load_hyperparams

    cfg = copy.deepcopy(method.get("config", {}))
    algo = cfg.get("algo", "ppo")
    hyper = dict(cfg.get("hyperparams", {}))
    for name, value in values.items():
        if name == "net_arch":
            file_kwargs = load_hyperparams("ppo" if algo == "bc" else algo, env).get("policy_kwargs", {})
            hyper["policy_kwargs"] = {**file_kwargs, **hyper.get("policy_kwargs", {}), "net_arch": list(value)}
        elif name in DEFAULTS and name not in ("hyperparams", "env_kwargs"):
            cfg[name] = value
        else:
            hyper[name] = value
    if hyper:
        cfg["hyperparams"] = hyper
    return cfg


def trial_configs(spec: dict, env: str, method: dict, values: dict, log_dir: str | None = None) -> list[dict]:
    """The train config of each seed of a trial with knob ``values`` (validated with ``TrainConfig.resolve``)."""
    from train.resolved import resolve

    base = {**spec["overrides"], **method_config(env, method, values), "env": env}
    base["imports"] = list(dict.fromkeys([*spec["imports"], *base.get("imports", [])]))
    algo = base.get("algo", "ppo")
    if algo != "bc":
        base["timesteps"] = spec["budget"][algo]
    configs = []
    for seed in spec["seeds"]:
        cfg = {**copy.deepcopy(base), "seed": seed, "log_dir": log_dir or spec["log_dir"]}
        resolve(cfg)  # a bad knob fails here, naming the key
        configs.append(cfg)
    return configs


def trial_folder(spec: dict, study: str, values: dict) -> Path:
    """A trial's folder is named by its values: the same values (a trial retried after a stop) resume there."""
    digest = hashlib.sha1(json.dumps(values, sort_keys=True).encode()).hexdigest()[:10]
    return Path(spec["log_dir"]) / study / digest


def _encode(values: list):
    """Optuna's categorical choices are None, bool, int, float or str: lists go in as their JSON text."""
    return [v if v is None or isinstance(v, (bool, int, float, str)) else json.dumps(v) for v in values]


def suggest(trial, space: dict) -> dict:
    values = {}
    for name, rng in space.items():
        kind, bounds = next(iter(rng.items()))
        if kind == "choice":
            picked = trial.suggest_categorical(name, _encode(bounds))
            values[name] = bounds[_encode(bounds).index(picked)]
        elif kind == "int":
            values[name] = trial.suggest_int(name, bounds[0], bounds[1])
        else:
            values[name] = trial.suggest_float(name, bounds[0], bounds[1], log=kind == "log")
    return values


def decode(space: dict, params: dict) -> dict:
    """Optuna's stored params back to the knobs' values (choices from their JSON text)."""
    values = {}
    for name, value in params.items():
        bounds = space[name].get("choice")
        values[name] = bounds[_encode(bounds).index(value)] if bounds is not None else value
    return values


# ---- running ------------------------------------------------------------------------------------------------
def _storage(spec: dict):
    import optuna
    from optuna.storages.journal import JournalFileBackend

    root = Path(spec["log_dir"])
    root.mkdir(parents=True, exist_ok=True)
    return optuna.storages.JournalStorage(JournalFileBackend(str(root / JOURNAL)))


def _study(spec: dict, name: str, worker: int = 0):
    """The study, its sampler seeded ``sampler_seed + worker``: workers side by side draw different trials."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=spec["sampler_seed"] + worker, n_startup_trials=spec["startup_trials"])
    pruner = optuna.pruners.MedianPruner(n_startup_trials=spec["startup_trials"], n_warmup_steps=0)
    return optuna.create_study(study_name=name, storage=_storage(spec), direction="maximize", sampler=sampler,
                               pruner=pruner, load_if_exists=True)


def objective(trial, spec: dict, study: str, env: str, method: dict, threads: int) -> float:
    """Train the trial's seeds in ``reports`` chunks; report their mean validation return after each."""
    import optuna

    from dualarm_env.records import provenance
    from dualarm_env.safety import COUNT_NAMES, KINDS
    from train.sweep import run_trial

    space = {**spec["space"], **method.get("space", {})}
    values = suggest(trial, space)
    if trial.params in _finished_values(trial.study):
        trial.set_user_attr("duplicate", True)
        raise DuplicateTrial(f"trial {trial.number} drew the values of a finished trial: {values}")
    folder = trial_folder(spec, study, values)
    configs = trial_configs(spec, env, method, values, log_dir=str(folder))
    algo = configs[0].get("algo", "ppo")
    chunks = 1 if algo == "bc" else spec["reports"]
    trial.set_user_attr("folder", str(folder))
    trial.set_user_attr("commit", provenance()["commit"])  # the code that trains it
    for chunk in range(1, chunks + 1):
        steps = None if algo == "bc" else math.ceil(spec["budget"][algo] * chunk / chunks)
        results = [run_trial({**cfg, **({} if steps is None else {"timesteps": steps})}, threads) for cfg in configs]
        score = sum(r["final_eval_return"] for r in results) / len(results)
        trial.set_user_attr("seed_scores", [r["final_eval_return"] for r in results])
        trial.set_user_attr("steps", sum(r["timesteps"] for r in results))
        trial.set_user_attr("wall_time", round(sum(r["wall_time"] for r in results), 1))
        trial.set_user_attr("violations", sum(r.get(f"train_{COUNT_NAMES[kind]}", 0) for r in results for kind in KINDS))
        trial.report(score, chunk)
        if chunk < chunks and trial.should_prune():
            _drop_checkpoints(folder)
            raise optuna.TrialPruned()
    _drop_checkpoints(folder)
    return score


def _drop_checkpoints(folder: Path) -> None:
    """A finished trial's checkpoints (SAC's hold its replay buffer, ~80 MB) are not needed again."""
    for path in folder.glob("*/*/checkpoints"):
        shutil.rmtree(path, ignore_errors=True)


def _finished_values(study) -> list[dict]:
    """The values of the study's finished (complete or pruned) trials, each set once."""
    from optuna.trial import TrialState

    seen = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
        if trial.params not in seen:
            seen.append(trial.params)
    return seen


def _finished(study) -> int:
    """How many distinct sets of values the study has finished: a trial that drew the values of a finished
    one (a resumed command's sampler repeats its seed's first draws) adds nothing to the search."""
    return len(_finished_values(study))


MAX_DUPLICATE_DRAWS = 50  # draws in a row of finished values after which a worker stops


class DuplicateTrial(RuntimeError):
    """A trial drew the values of a finished trial: it fails at once (its runs' folder holds their results)
    and the study draws again."""


def retry_stopped(spec: dict, name: str) -> int:
    """Trials left running by a stopped command fail now, and their parameters are enqueued again: the retry
    lands in the same trial folder and resumes its runs' checkpoints. Returns how many."""
    from optuna.trial import TrialState

    study = _study(spec, name)
    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    retried = []
    for frozen in stale:
        study._storage.set_trial_state_values(frozen._trial_id, TrialState.FAIL)
        if frozen.params not in retried:  # one retry per set of values
            study.enqueue_trial(frozen.params, skip_if_exists=False)
            retried.append(frozen.params)
    return len(retried)


def work(spec: dict, name: str, env: str, method: dict, trials: int, threads: int, worker: int = 0) -> int:
    """Run trials of one study until it has ``trials`` distinct finished ones (several workers may share a
    study, each its own ``worker`` number), or until ``MAX_DUPLICATE_DRAWS`` draws in a row repeat finished
    values (a small space searched through)."""
    import numba

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    study = _study(spec, name, worker)
    if _finished(study) < trials:
        repeats = [0]

        def stop(study, trial):  # at ``trials`` distinct finished ones (a duplicate one fails)
            repeats[0] = repeats[0] + 1 if trial.user_attrs.get("duplicate") else 0
            if _finished(study) >= trials or repeats[0] >= MAX_DUPLICATE_DRAWS:
                study.stop()

        study.optimize(lambda t: objective(t, spec, name, env, method, threads), callbacks=[stop],
                       catch=(RuntimeError, FloatingPointError))
    return _finished(study)


def run_local(spec: dict, trials: int, workers: int) -> None:
    """``workers`` fresh processes per study (spawned: a fork of a process that ran OpenMP is unsafe)."""
    threads = max(1, (os.cpu_count() or 1) // workers)
    for name, env, method in studies(spec):
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            done = [f.result() for f in [pool.submit(work, spec, name, env, method, trials, threads, worker)
                                         for worker in range(workers)]]
        print(f"{name}: {max(done)} trials finished", flush=True)


def run_ray(spec: dict, trials: int, workers: int, address: str | None) -> None:
    """The same studies, their trials run as Ray Tune trials (one CPU each); the journal must be on storage
    every node sees."""
    if not address:
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
        from ray import tune
    except ImportError as error:
        raise ValueError("--backend ray needs Ray Tune: pip install -e \".[distributed]\"") from error
    root = Path(spec["log_dir"]).resolve()
    spec = {**spec, "log_dir": str(root)}
    if address:
        ray.init(address=address, include_dashboard=False, runtime_env={"working_dir": str(Path.cwd())})
    else:
        ray.init(num_cpus=workers, include_dashboard=False, _temp_dir=str(Path("/tmp") / "dualarm_ray"))
    try:
        def trainable(config):
            os.chdir(config["cwd"])
            (name, env, method), worker = config["study"]
            tune.report({"finished": work(spec, name, env, method, trials, threads=1, worker=worker)})

        space = {"study": tune.grid_search([[list(s), w] for s in studies(spec) for w in range(workers)]),
                 "cwd": str(Path.cwd())}
        tuner = tune.Tuner(tune.with_resources(trainable, {"cpu": 1}), param_space=space,
                           run_config=tune.RunConfig(storage_path=str(root / "ray"), name="tune", verbose=0))
        for result in tuner.fit():
            if result.error:
                raise RuntimeError(f"a tuning worker failed under Ray: {result.error}")
    finally:
        ray.shutdown()


# ---- what a study found -------------------------------------------------------------------------------------
def study_summary(spec: dict, name: str, env: str, method: dict, trials: int | None = None) -> dict:
    """Every trial of a study: state, knob values, score per report, per-seed scores, steps, wall-clock.
    The budget is the first ``trials`` finished trials with values of their own: the best is chosen among
    them; any finished after them (workers side by side can overshoot) and any that repeated a finished
    trial's values (``"duplicate_of"`` its number: its runs were not trained again) are listed with
    ``"within_budget": false``."""
    from optuna.trial import TrialState

    from dualarm_env.records import provenance

    study = _study(spec, name)
    space = {**spec["space"], **method.get("space", {})}
    ended = sorted((t for t in study.get_trials(deepcopy=False) if t.state in (TrialState.COMPLETE, TrialState.PRUNED)),
                   key=lambda t: t.datetime_complete)
    first, duplicate_of = {}, {}
    for t in ended:
        key = json.dumps(t.params, sort_keys=True)
        if key in first:
            duplicate_of[t.number] = first[key]
        else:
            first[key] = t.number
    distinct = [t for t in ended if t.number not in duplicate_of]
    budget = {t.number for t in (distinct if trials is None else distinct[:trials])}
    rows = []
    for t in study.get_trials(deepcopy=False):
        if t.state == TrialState.FAIL and not t.user_attrs.get("steps"):
            continue  # a trial cut off before its first report, retried under a new number
        rows.append({"number": t.number, "state": t.state.name.lower(), "values": decode(space, t.params),
                     "score": t.value, "reports": {str(k): v for k, v in sorted(t.intermediate_values.items())},
                     "within_budget": t.number in budget or t.state not in (TrialState.COMPLETE, TrialState.PRUNED),
                     **({"duplicate_of": duplicate_of[t.number]} if t.number in duplicate_of else {}),
                     **{k: t.user_attrs.get(k) for k in ("seed_scores", "steps", "wall_time", "violations", "commit")}})
    counted = [r for r in rows if r["within_budget"]]
    complete = [r for r in counted if r["state"] == "complete"]
    best = max(complete, key=lambda r: r["score"]) if complete else None
    algo = method.get("config", {}).get("algo", "ppo")
    return {"study": name, "machine": provenance(), "env": env, "method": method["name"],
            "config": method.get("config", {}), "space": space, "seeds": spec["seeds"],
            "steps_per_seed": spec["budget"].get(algo), "reports": spec["reports"],
            "finished": sum(r["state"] in ("complete", "pruned") for r in counted),
            "steps": sum(r["steps"] or 0 for r in counted), "wall_time": round(sum(r["wall_time"] or 0 for r in counted), 1),
            "best": best, "trials": rows}


def best_config(env: str, method: dict, summary: dict) -> dict | None:
    """The best trial's train config keys (the method's config and its knob values), without seed or paths."""
    if summary["best"] is None:
        return None
    return {**method_config(env, method, summary["best"]["values"]), "tuned_score": round(summary["best"]["score"], 2)}


def write_best(path: Path, entries: dict) -> None:
    """Merge {env: {method: config}} into the tuned-hyperparameters file (other entries kept)."""
    table = yaml.safe_load(path.read_text()) if path.is_file() else {}
    table = table or {}
    for env, methods in entries.items():
        table.setdefault(env, {}).update(methods)
    header = "# Chosen by python -m train tune (train/tuning/): per env id, the best trial's config of each method.\n"
    path.write_text(header + yaml.safe_dump(table, sort_keys=True))


def write_report(directory: Path, summaries: list[dict]) -> None:
    """``DIR/{study}.json`` per study; ``DIR/README.md`` tables every study whose JSON the folder holds."""
    directory.mkdir(parents=True, exist_ok=True)
    for s in summaries:
        (directory / f"{s['study']}.json").write_text(json.dumps(s, indent=1) + "\n")
    summaries = [json.loads(p.read_text()) for p in sorted(directory.glob("*.json"))]
    intro = ("Made by `python -m train tune FILE --trials N --report-dir DIR`: every study with all its trials "
             "finished. Each study's JSON records where and when its summary was written (`machine`) and each "
             "trial's commit (`commit`; null for a trial that ran before trials recorded it).")
    lines = ["# Tuning", "", intro, "", "| study | finished | steps | wall-clock (h) | best score | best values |",
             "|---|---|---|---|---|---|"]
    for s in summaries:
        score, values = ("-", "-") if s["best"] is None else (f"{s['best']['score']:.1f}", json.dumps(s["best"]["values"]))
        lines.append(f"| {s['study']} | {s['finished']} | {s['steps']:,} | {s['wall_time'] / 3600:.2f} | {score} | {values} |")
    (directory / "README.md").write_text("\n".join(lines) + "\n")


def _stop_workers(signum, frame):
    """SIGTERM: the local workers stop with the command (their trials are retried by the next one)."""
    for child in multiprocessing.active_children():
        child.terminate()
    os._exit(128 + signum)


def main(argv) -> int:
    p = argparse.ArgumentParser(prog="python -m train tune", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="the tuning YAML file")
    p.add_argument("--trials", type=int, required=True, help="finished trials (complete or pruned) per study")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--workers", type=int, default=1, help="trials at a time per study (default 1)")
    p.add_argument("--address", help="ray: an existing cluster (ray://host:10001 or host:6379)")
    p.add_argument("--best", type=Path, metavar="PATH", help=f"merge each study's best config into PATH "
                   f"(e.g. {TUNED_FILE.relative_to(TUNED_FILE.parents[2])})")
    p.add_argument("--report-dir", type=Path, metavar="DIR", help="write every trial of every study here")
    p.add_argument("--summary-only", action="store_true", help="run nothing: report and choose from the trials "
                   "the journal holds (safe beside a running command; without it, run one command per journal)")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="a module every trial imports first (repeatable)")
    args = p.parse_args(argv)
    for flag, value in (("--trials", args.trials), ("--workers", args.workers)):
        if value < 1:
            p.error(f"{flag} must be >= 1, got {value}")
    if args.address and args.backend != "ray":
        p.error("--address needs --backend ray")
    signal.signal(signal.SIGTERM, _stop_workers)
    try:
        spec = load_spec(args.spec)
        spec["imports"] = [*args.imports, *spec["imports"]]
        for name, _, _ in [] if args.summary_only else studies(spec):
            retried = retry_stopped(spec, name)
            print(f"{name}: {_finished(_study(spec, name))} of {args.trials} trials finished"
                  + (f", {retried} stopped one(s) to retry" if retried else ""), flush=True)
        if args.summary_only:
            pass
        elif args.backend == "local":
            run_local(spec, args.trials, args.workers)
        else:
            run_ray(spec, args.trials, args.workers, args.address)
    except (ValueError, TypeError) as error:
        print(f"python -m train tune: error: {error}", file=sys.stderr)
        return 2
    summaries = [study_summary(spec, *s, trials=args.trials) for s in studies(spec)]
    for s in summaries:
        best = "-" if s["best"] is None else f"{s['best']['score']:.1f} {json.dumps(s['best']['values'])}"
        print(f"{s['study']:<40} {s['finished']:>3} trials {s['steps']:>10,} steps  best {best}")
    done = [(s, study) for s, study in zip(summaries, studies(spec)) if s["finished"] >= args.trials]
    if args.report_dir and done:  # a study's trials are reported, and its best config chosen, once it has all
        write_report(args.report_dir, [s for s, _ in done])
    if args.best:
        entries = {}
        for s, (_, env, method) in done:
            chosen = best_config(env, method, s)
            if chosen is not None:
                entries.setdefault(env, {})[method["name"]] = chosen
        write_best(args.best, entries)
    return 0
