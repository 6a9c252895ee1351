"""``run(config) -> results``: one SB3 training run into its own folder (rl-baselines3-zoo layout).

    runs/{algo}/{envname}_{shield}_s{seed}/
        config.yml  command.txt  results.json   the exact resolved config, every command line, the metrics
        model.zip  [vecnormalize.pkl]           the final model (and observation normalisation)
        best_model.zip  evaluations.npz         EvalCallback: deterministic, same shield, separate env
        monitor/{rank}.monitor.csv              per-episode return, length, cost columns, ep_* safety sums
        safety.csv                              cumulative training-time collisions / limit violations
        checkpoints/                            last checkpoint (+ replay buffer for SAC, progress record) for ``resume``
        tb/                                     TensorBoard logs (incl. safety/*)

``train.run_folder.RunFolder`` owns this layout and reads and writes its files. ``run`` is four stages:
``prepare`` (resolve the config, ready the folder), ``build_or_resume`` (envs, model, BC), ``learn`` and
``finish`` (save, evaluate, results). No global state beyond ``torch.set_num_threads``: the same function
runs under a CLI, a process pool or a sweep.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import dualarm_env  # noqa: F401  (importing it registers the env ids)
from dualarm_env.plugins import import_robot_modules
from dualarm_env.records import provenance
from train.config import (  # noqa: F401  (ALGOS, HYPERPARAMS_DIR, PRETRAIN, load_hyperparams: importable here too)
    ALGOS,
    HYPERPARAMS_DIR,
    PRETRAIN,
    TrainConfig,
    command_of,
    load_hyperparams,
    shield_choices,
)
from train.methods import algo_class
from train.resolved import ResolvedConfig, resolve, training_split
from train.run_folder import RunFolder
from train.vec_transforms import (  # noqa: F401  (EPISODE_SUMS: importable from here too)
    EPISODE_SUMS,
    MONITOR_KEYS,
    ActionPenalty,
    CostPenalty,
    EndOnDivergence,
    EpisodeMonitor,
    EpisodeSafety,
)


def __getattr__(name):
    if name == "SHIELDS":  # read at use: a solver registered after import (an --import module's) is a shield
        return shield_choices()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def resolve_config(config: dict | TrainConfig) -> dict:
    """``TrainConfig.resolve()`` as a dict (config.yml's keys), for callers that read keys."""
    return resolve(config).to_dict()


def run_dir_of(cfg) -> Path:
    """The run folder's path, ``RunFolder.of(cfg).path``."""
    return RunFolder.of(cfg).path


# ------------------------------------------------------------------------------------------------------
class EnvFactory:
    """``gym.make(env_id, **kwargs)`` after importing ``imports``: a vector env's env function, whose worker
    may be a fresh process (an AsyncVectorEnv's) that has not imported the modules registering the robot."""

    def __init__(self, imports, env_id: str, kwargs):
        self.imports, self.env_id, self.kwargs = list(imports), env_id, dict(kwargs)

    def __call__(self):
        import_robot_modules(self.imports)
        return gym.make(self.env_id, **self.kwargs)


def training_transforms(n_envs: int, monitor_files=None, cost_weight: float | None = None,
                        action_penalty: float = 0.0, max_tracking_error: float | None = None,
                        env_id: str | None = None) -> list:
    """ActionPenalty (when ``action_penalty``) -> EndOnDivergence (when ``max_tracking_error``) ->
    CostPenalty (with ``cost_weight``) -> EpisodeSafety -> EpisodeMonitor (a CSV per sub-env when
    ``monitor_files`` are given), applied in this order to each vector step (``train.vec_transforms``)."""
    transforms = []
    if action_penalty:
        transforms.append(ActionPenalty(action_penalty))
    if max_tracking_error is not None:
        transforms.append(EndOnDivergence(max_tracking_error))
    if cost_weight is not None:
        transforms.append(CostPenalty(cost_weight))
    return [*transforms, EpisodeSafety(n_envs), EpisodeMonitor(n_envs, monitor_files, MONITOR_KEYS, env_id)]


def make_vec_env(cfg: ResolvedConfig, n_envs: int, monitor_files=None, training: bool = True):
    """The run's envs as SB3's VecEnv (``train.vec_env.TrainingVecEnv``): the batched vector env
    (``--vec-env batched``) or a SyncVectorEnv of single envs (``dummy``), with the residual on the planner
    if the method has it and, in training, its transforms. Evaluation (EvalCallback's, during training)
    steps the standard env, as every method's, on training tasks, its episodes to their end."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from train.vec_env import TrainingVecEnv
    from train.vec_transforms import Residual

    env_kwargs = cfg.env_kwargs if training else {"task_split": "train"}
    shield = None if cfg.shield == "none" else cfg.shield
    if cfg.vec_env == "batched":
        vector = gym.make_vec(cfg.env, num_envs=n_envs, vectorization_mode="vector_entry_point",
                              autoreset_mode=AutoresetMode.DISABLED, shield=shield, **env_kwargs)
    else:
        vector = SyncVectorEnv([EnvFactory(cfg.imports, cfg.env, {"shield": shield, **env_kwargs})
                                for _ in range(n_envs)], autoreset_mode=AutoresetMode.DISABLED)
    transforms = training_transforms(
        n_envs, monitor_files, cost_weight=cfg.cost_weight if training and cfg.constraint == "penalty" else None,
        action_penalty=cfg.action_penalty if training else 0.0,  # evaluation scores the task's reward
        max_tracking_error=cfg.max_tracking_error if training else None, env_id=cfg.env)
    residual = Residual(vector, cfg.residual_scale) if cfg.residual else None
    return TrainingVecEnv(vector, transforms, residual)


def _vec_env(cfg: ResolvedConfig, n_envs, folder: RunFolder | None = None, normalize=False, training=True):
    """``make_vec_env`` with the folder's Monitor CSVs, in VecNormalize when ``normalize``: False, True
    (observations only) or VecNormalize kwargs (the zoo's dict form)."""
    from stable_baselines3.common.vec_env import VecNormalize

    files = None if folder is None else [folder.monitor_file(rank) for rank in range(n_envs)]
    venv = make_vec_env(cfg, n_envs, files, training=training)
    if normalize:
        options = {"norm_obs": True, "norm_reward": False, **(normalize if isinstance(normalize, dict) else {})}
        venv = VecNormalize(venv, training=training, **options)
    return venv


# ------------------------------------------------------------------------------------------------------
def _callbacks(cfg: ResolvedConfig, folder: RunFolder, eval_env, progress: dict | None, wall_offset: float,
               record: dict):
    """Safety counters, periodic evaluation and checkpoints, each resuming from what the folder holds
    (``progress``: the checkpoint's record, None for a fresh run; ``record``: kept in every new one)."""
    from train.callbacks import FixedSeedEval, LastCheckpoint, SafetyCallback

    n = cfg.n_envs
    safety = SafetyCallback(folder.safety_file)
    evaluation = FixedSeedEval(eval_env, n_eval_episodes=cfg.eval_episodes, seed=cfg.seed + 10_000,
                              eval_freq=max(cfg.eval_freq // n, 1) if cfg.eval_freq else 10**12,
                              log_path=str(folder.path), best_model_save_path=str(folder.path), deterministic=True,
                              verbose=cfg.verbose)
    if progress is not None:  # keep the evaluations up to the checkpoint: EvalCallback rewrites the file
        data = folder.evaluations(up_to=progress["timesteps"])
        evaluation.evaluations_timesteps = list(data["timesteps"])
        evaluation.evaluations_results = [list(r) for r in data["results"]]
        evaluation.evaluations_length = [list(r) for r in data["ep_lengths"]]
        if len(data["timesteps"]):
            evaluation.best_mean_reward = float(np.max(np.mean(data["results"], axis=1)))
    checkpoint = LastCheckpoint(
        save_freq=max(cfg.checkpoint_freq // n, 1) if cfg.checkpoint_freq else 10**12,
        save_path=str(folder.checkpoints), name_prefix=folder.CHECKPOINT_PREFIX, save_replay_buffer=True,
        save_vecnormalize=True, monitor_dir=folder.monitor_dir, wall_offset=wall_offset, record=record)
    return safety, evaluation, checkpoint


RESUME_KEEPS = ("timesteps", "resume", "progress_bar", "verbose", "log_dir")  # a resume's own, not the run's


def _prepare_folder(cfg: ResolvedConfig, folder: RunFolder) -> tuple[ResolvedConfig, bool]:
    """Resume: the stored config wins except for the budget and runtime flags (a key added to DEFAULTS
    after the run began takes its default: the run was trained without it). Refuse to clobber a run."""
    run_dir, checkpoint = folder.path, folder.checkpoint
    if cfg.resume and checkpoint.exists():
        stored = folder.config()
        imports = import_robot_modules([*stored.get("imports", []), *cfg.imports])  # the run's, and any new
        merged = ResolvedConfig.stored(stored).replace(**{k: getattr(cfg, k) for k in RESUME_KEEPS},
                                                       imports=imports, command=cfg.command)
        # a run from before the split drew these
        return merged.replace(env_kwargs=training_split(dict(merged.env_kwargs))), True
    if cfg.resume and not cfg.overwrite:
        raise ValueError(f"resume: no checkpoint at {checkpoint}; start the run without --resume (or pass "
                         "--overwrite to start it again)")
    if run_dir.exists() and any(run_dir.iterdir()):
        if cfg.overwrite:
            shutil.rmtree(run_dir)
        else:
            raise FileExistsError(f"{run_dir} already holds a run; pass resume=True (--resume) to continue "
                                  "it or overwrite=True (--overwrite) to start again")
    return cfg, False


def _recorded_imports(config: dict) -> list[str]:
    """Resuming: the imports the run folder's config.yml recorded (so a run of a robot of your own resumes
    without ``--import`` again); [] for a fresh run, or when there is no such folder or record."""
    if not config.get("resume") or not isinstance(config.get("imports", []), list):
        return []
    try:
        stored = RunFolder.of(config).config()
        return [name for name in stored.get("imports", []) if isinstance(name, str)]
    except (OSError, TypeError, KeyError, AttributeError, ValueError, yaml.YAMLError):  # FileNotFoundError: OSError
        return []


@dataclass
class Training:
    """One run between its stages (``run``): the config, the folder and what resuming found, then the envs,
    the model, its BC record and the callbacks."""

    cfg: ResolvedConfig
    folder: RunFolder
    resuming: bool
    progress: dict | None = None  # the checkpoint's record (resuming)
    earlier: dict = field(default_factory=dict)  # results.json of a finished run resumed to a larger budget
    wall_offset: float = 0.0  # the run's earlier chunks (and its BC)
    env: object = None
    eval_env: object = None
    normalize: object = False
    model: object = None
    bc: dict | None = None
    callbacks: tuple = ()
    learned: bool = False  # learn() ran (a checkpoint already at its budget has nothing new)


def prepare(config: dict | TrainConfig) -> Training:
    """Resolve the config, make (or check, or roll back) the run folder and record config and command."""
    import torch

    config = config.to_dict() if isinstance(config, TrainConfig) else config
    recorded = _recorded_imports(config)
    cfg = resolve({**config, "imports": [*recorded, *config.get("imports", [])]} if recorded else config)
    folder = RunFolder.of(cfg)
    cfg, resuming = _prepare_folder(cfg, folder)
    folder.path.mkdir(parents=True, exist_ok=True)
    training = Training(cfg, folder, resuming)
    if resuming:
        training.progress = folder.checkpoint_progress()
        clock = folder.roll_back_logs(training.progress, cfg.n_envs)
        if folder.has_results():  # a finished run resumed to a larger budget
            training.earlier = folder.results()
        training.wall_offset = training.progress.get("wall_time") or training.earlier.get("wall_time") or clock or 0.0
    folder.write_config(cfg)
    folder.append_command(cfg.command or command_of(cfg))
    torch.set_num_threads(cfg.n_threads)
    return training


def build_or_resume(training: Training) -> Training:
    """The envs and the model: loaded from the checkpoint, or new (and BC-pretrained if asked)."""
    from stable_baselines3.common.vec_env import VecNormalize

    cfg, folder = training.cfg, training.folder
    algo_cls = algo_class(cfg.algo, cfg.constraint)
    hp = {k: v for k, v in cfg.hyperparams.items() if k not in ("n_envs", "n_timesteps", "env_kwargs")}
    normalize, policy = hp.pop("normalize", False), hp.pop("policy", "MlpPolicy")
    env = _vec_env(cfg, cfg.n_envs, folder, normalize=normalize)
    training.eval_env = _vec_env(cfg, 1, normalize=normalize, training=False)
    tb = str(folder.tb)
    if training.resuming:
        if normalize:
            env = VecNormalize.load(str(folder.checkpoint_vecnormalize), env.venv)
        model = algo_cls.load(folder.checkpoint, env=env, device=cfg.device, tensorboard_log=tb)
        if hasattr(model, "replay_buffer") and folder.checkpoint_replay_buffer.exists():
            model.load_replay_buffer(folder.checkpoint_replay_buffer)
        env.seed(cfg.seed + model.num_timesteps)  # fresh tasks, not a replay of the first chunk
    else:
        if cfg.constraint == "lagrangian":
            hp.update(cost_limit=cfg.cost_limit, lambda_lr=cfg.lambda_lr)
        model = algo_cls(policy, env, seed=cfg.seed, device=cfg.device, tensorboard_log=tb, verbose=cfg.verbose, **hp)
        if cfg.pretrain == "bc" or cfg.algo == "bc":
            from train.bc import collect_expert, pretrain

            bc_start = time.perf_counter()
            obs, actions = collect_expert(cfg.env, cfg.bc_steps, seed=cfg.seed + 20_000,
                                          task_split=cfg.env_kwargs["task_split"])
            training.bc = pretrain(model, obs, actions, epochs=cfg.bc_epochs, seed=cfg.seed)
            training.bc["wall_time"] = round(time.perf_counter() - bc_start, 2)  # expert rollouts + fitting
            training.wall_offset = training.bc["wall_time"]
    # a resumed run keeps its first chunk's BC record
    training.bc = training.bc or (training.progress or {}).get("bc") or training.earlier.get("bc")
    training.env, training.normalize, training.model = env, normalize, model
    training.callbacks = _callbacks(cfg, folder, training.eval_env, training.progress, training.wall_offset,
                                    {"bc": training.bc} if training.bc else {})
    return training


def learn(training: Training) -> tuple[int, float]:
    """Train to the budget; (the timesteps the model started at, the wall-clock it took)."""
    cfg, model = training.cfg, training.model
    remaining = 0 if cfg.algo == "bc" else max(cfg.timesteps - model.num_timesteps, 0)
    if not remaining:  # no learn() (imitation only, or a checkpoint already at the target): the logger it sets up
        from stable_baselines3.common.logger import configure

        model.set_logger(configure(str(training.folder.tb), ["csv", "tensorboard"]))
    start, steps0 = time.perf_counter(), model.num_timesteps
    if remaining:
        model.learn(remaining, callback=list(training.callbacks), tb_log_name=cfg.algo, progress_bar=cfg.progress_bar,
                    reset_num_timesteps=not training.resuming)
    training.learned = bool(remaining)
    return steps0, time.perf_counter() - start


def finish(training: Training, steps0: int, wall: float) -> dict:
    """Save the model, evaluate the final policy, write results.json and close the envs; the results."""
    cfg, folder, model = training.cfg, training.folder, training.model
    safety, evaluation, saver = training.callbacks
    if training.learned or not training.resuming or not folder.model.exists():  # a finished run resumed: nothing new
        model.save(folder.model)
        if training.normalize:
            model.get_vec_normalize_env().save(str(folder.vecnormalize))
        saver.save_now(model)
    if not evaluation.evaluations_timesteps or evaluation.evaluations_timesteps[-1] != model.num_timesteps:
        evaluation.evaluate_now(model)  # the final policy is always evaluated (and in evaluations.npz)
    returns = evaluation.evaluations_results[-1]
    results = {
        "run_dir": str(folder.path),
        "env": cfg.env, "algo": cfg.algo, "shield": cfg.shield, "seed": cfg.seed,
        "pretrain": cfg.pretrain, "constraint": cfg.constraint, "residual": cfg.residual,
        "residual_scale": cfg.residual_scale, "action_penalty": cfg.action_penalty,
        "max_tracking_error": cfg.max_tracking_error,
        "timesteps": int(model.num_timesteps),
        "wall_time": round(training.wall_offset + wall, 2),  # every chunk of the run (resumed ones added up) and BC
        "fps": round((model.num_timesteps - steps0) / wall, 1) if model.num_timesteps > steps0 else None,
        **safety.totals(),
        "final_eval_return": float(np.mean(returns)),
        "final_eval_return_std": float(np.std(returns)),
        "eval_history": {"timesteps": [int(t) for t in evaluation.evaluations_timesteps],
                         "mean_return": [float(np.mean(r)) for r in evaluation.evaluations_results]},
        "provenance": provenance(),  # the machine, date, commit and package versions of this chunk
    }
    if hasattr(model, "multiplier"):
        results["lagrange_multiplier"] = model.multiplier.value
    if training.bc is not None:
        results["bc"] = training.bc
    folder.write_results(results)
    training.env.close()
    training.eval_env.close()
    return results


def run(config: dict | TrainConfig) -> dict:
    """Train one agent as ``config`` says (a dict of ``TrainConfig``'s keys, or one); return the run folder
    and its metrics: prepare, build or resume, learn, finish."""
    training = build_or_resume(prepare(config))
    return finish(training, *learn(training))
