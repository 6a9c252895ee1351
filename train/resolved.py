"""``ResolvedConfig``: a run's settings after ``TrainConfig.resolve()``, the one value that training
(``train.core``), its callbacks, ``RunFolder`` and evaluation read, by attribute.

Its fields are ``TrainConfig``'s (generated from that declaration, so the two cannot drift apart), frozen
and filled in: ``n_envs`` and ``timesteps`` from the hyperparameter file when not given, ``hyperparams``
the file's entry with the overrides on top, ``env_kwargs`` the file's with the run's on top and
``task_split="train"``, ``shield`` never None. ``method`` is its ``train.methods.Method``. Each field's
declared ``choices`` and ``allowed`` are checked, then the rules that join fields (``_check_pairs``).
"""

from __future__ import annotations

import copy
import inspect
import typing
from collections.abc import Mapping
from dataclasses import asdict, field, make_dataclass, replace

from train.config import DEFAULTS, FIELDS, TrainConfig, choices_of, load_hyperparams
from train.methods import Method, algo_class

NARROWED = {"timesteps": int, "n_envs": int, "shield": str}  # no None once resolved
EXTRA_KEYS = ("n_envs", "normalize", "policy", "n_timesteps", "env_kwargs")  # the zoo's keys, not the algorithm's


class _Resolved:
    """What a ResolvedConfig does besides holding its fields."""

    @property
    def method(self) -> Method:
        """What the run trains (names its folder and its evaluation group)."""
        return Method.of(self)

    @property
    def hp_algo(self) -> str:
        """The algorithm whose hyperparameter file the run reads (BC trains a PPO policy network)."""
        return "ppo" if self.algo == "bc" else self.algo

    def to_dict(self) -> dict:
        """Every field in declaration order (config.yml's keys and order)."""
        return copy.deepcopy(asdict(self))

    def replace(self, **changes):
        return replace(self, **changes)

    @classmethod
    def stored(cls, config: Mapping):
        """A run folder's config.yml (or a resolved dict) as it was recorded: a key added since takes its
        default (the run trained without it), a key no longer declared is dropped; not validated again (an
        old run may name a robot that is not registered now)."""
        known = {**copy.deepcopy(DEFAULTS), **{k: v for k, v in config.items() if k in FIELDS}}
        known["shield"] = "none" if known["shield"] is None else known["shield"]
        return cls(**known)


_HINTS = typing.get_type_hints(TrainConfig)
ResolvedConfig = make_dataclass(
    "ResolvedConfig", [(name, NARROWED.get(name, _HINTS[name]), field(metadata=f.metadata)) for name, f in FIELDS.items()],
    bases=(_Resolved,), frozen=True)
ResolvedConfig.__doc__ = "A validated, filled-in TrainConfig, frozen; its ``method`` (module docstring)."
ResolvedConfig.__module__ = __name__


def resolve(config: TrainConfig | Mapping) -> ResolvedConfig:
    """Defaults + ``config`` + hyperparameters, validated from the declaration: a bad value is a ValueError
    naming the key and what it allows."""
    from dualarm_env.plugins import import_robot_modules
    from dualarm_env.validation import writable_folder

    given = copy.deepcopy(config) if isinstance(config, TrainConfig) else TrainConfig.from_dict(config)
    # the imports first, before the env is looked up: they register robots
    given = replace(given, shield="none" if given.shield is None else given.shield,
                    imports=import_robot_modules(given.imports))
    for key, f in FIELDS.items():
        value, allowed = getattr(given, key), choices_of(key)  # read now: registries hold what imports registered
        if allowed is not None and value not in allowed:
            hint = " (a robot of your own: import its module, --import MODULE)" if key == "env" else ""
            raise ValueError(f"{key} must be one of {list(allowed)}, got {value!r}{hint}")
        if f.metadata["allowed"] is not None:
            f.metadata["allowed"].check(key, value)
    _check_pairs(given)
    problem = writable_folder(given.log_dir)
    if problem:
        raise ValueError(f"log_dir: {problem}")
    hp_algo = "ppo" if given.algo == "bc" else given.algo
    base = load_hyperparams(hp_algo, given.env)
    _check_overrides(hp_algo, base, given.hyperparams)
    hp = {**base, **given.hyperparams}
    n_envs = FIELDS["n_envs"].metadata["allowed"].check("n_envs", hp.get("n_envs", 1) if given.n_envs is None
                                                        else given.n_envs)
    hp["n_envs"] = n_envs
    env_kwargs = {**FIELDS["env_kwargs"].metadata["allowed"].check("env_kwargs", hp.pop("env_kwargs", {})),
                  **given.env_kwargs}
    if given.constraint != "none":  # cost-based methods learn from costs, not from episode endings
        env_kwargs.setdefault("terminate_on_violation", False)
    timesteps = int(hp.get("n_timesteps", 100_000)) if given.timesteps is None else given.timesteps
    return ResolvedConfig(**{**given.to_dict(), "n_envs": n_envs, "timesteps": timesteps, "hyperparams": hp,
                             "env_kwargs": training_split(env_kwargs), "log_dir": str(given.log_dir)})


def _check_pairs(cfg: TrainConfig):
    """The rules that join fields (one field's values are checked from its declaration)."""
    if cfg.algo == "bc" and (cfg.pretrain or cfg.constraint != "none" or cfg.residual):
        raise ValueError("algo 'bc' is imitation only: it takes no pretrain, constraint or residual")
    if cfg.residual and cfg.pretrain:
        raise ValueError("residual starts at zero correction: pretrain bc would teach it the expert twice")
    if cfg.algo == "bc" and cfg.action_penalty:
        raise ValueError("algo 'bc' is imitation only: it takes no action_penalty (a reward term)")
    algo_class(cfg.algo, cfg.constraint)  # an unsupported pair fails here, before any work


def training_split(env_kwargs: dict) -> dict:
    """``env_kwargs`` with ``task_split="train"`` recorded (the default): training, its evaluations and BC
    draw the training tasks only; ``"eval"`` (the held-out tasks ``python -m evaluate agents`` scores on)
    is refused."""
    split = env_kwargs.setdefault("task_split", "train")
    if split != "train":
        raise ValueError(f"env_kwargs task_split must be 'train' for training (the 'eval' tasks are held out for "
                         f"python -m evaluate agents), got {split!r}")
    return env_kwargs


def _check_overrides(algo: str, base: dict, overrides: dict):
    """Each override must name a keyword of the SB3 algorithm (or one of ``EXTRA_KEYS``) and, where the
    file sets the key to a number, be a number too: caught here, not deep inside SB3 after setup."""
    from stable_baselines3 import PPO, SAC

    allowed = set(inspect.signature({"ppo": PPO, "sac": SAC}[algo].__init__).parameters) - {"self", "env"}
    allowed |= set(EXTRA_KEYS)
    for key, value in overrides.items():
        if key not in allowed:
            raise ValueError(f"hyperparameter {key!r} is not a {algo.upper()} argument; allowed: {sorted(allowed)}")
        default = base.get(key)
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        if numeric and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise ValueError(f"hyperparameter {key!r} must be a number like {default!r}, got {value!r}")
