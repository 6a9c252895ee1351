"""``TrainConfig``: the one declaration of a training run's settings. Each field's default, help, flag and
allowed values give at once

- ``DEFAULTS`` (``TrainConfig().to_dict()``), the keys of a ``train.run`` config, config.yml and a sweep
  file's ``methods`` and ``overrides``;
- the flags of ``python -m train`` (``build_parser``): ``--cost-weight`` for ``cost_weight`` unless the
  field names another, the type from the field's annotation;
- the command that trains a resolved config again (``command_of``), from each field's ``record`` kind.

Allowed values that registries hold (env ids, solvers) are read when checked, never copied at import: a
robot or solver that an ``--import`` module registers is allowed.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import shlex
import typing
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import yaml

from train.methods import CONSTRAINTS

ALGOS = ("ppo", "sac", "bc")  # bc: imitation of the RNN planner only (a PPO policy, no RL)
PRETRAIN = (None, "bc")
VEC_ENVS = ("batched", "dummy")  # the batched vector env behind SB3's VecEnv (train/vec_env.py), or a DummyVecEnv
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
# how a field enters command_of's command, in this order: always written; written when it differs from its
# default; a switch written when True; KEY=VALUE pairs against the hyperparameter file; last (--resume).
# Fields of no kind (runtime flags, the command itself) are not recorded.
RECORD_KINDS = ("always", "differs", "switch", "mapping", "last")


def env_choices() -> tuple:
    """every registered env id, as registered now."""
    from dualarm_env import env_ids  # importing dualarm_env registers the ids

    return tuple(env_ids())


def shield_choices() -> tuple:
    """none or a registered solver or alias (each serves as a shield backend), as registered now."""
    from planners import solver_names

    return ("none", *solver_names(aliases=True))


@dataclass(frozen=True)
class Allowed:
    """A field's allowed values beyond ``choices``, checked by ``TrainConfig.resolve()``: ``kind`` "int"
    (bool refused), "number" (int or float, finite), "bool" or "mapping"; ``low``/``high`` bound a number
    (``low_open``: low excluded); ``none``: None is allowed too."""

    kind: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    none: bool = False

    def __str__(self) -> str:
        what = {"int": "an int", "number": "a number", "bool": "True or False", "mapping": "a mapping"}[self.kind]
        if self.kind == "int" and self.low in (0, 1) and self.high is None:
            what = "a positive int" if self.low else "a non-negative int"
        elif self.low is not None and self.high is not None:
            what += f" in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]"
        elif self.low is not None:
            what += f" {'>' if self.low_open else '>='} {self.low:g}"
        return what + (" or None" if self.none else "")

    def check(self, name: str, value):
        """``value`` if allowed, else a ValueError naming ``name`` and what it allows."""
        if value is None and self.none:
            return value
        ok = {"int": lambda: isinstance(value, int) and not isinstance(value, bool),
              "number": lambda: isinstance(value, (int, float)) and not isinstance(value, bool)
              and math.isfinite(value),
              "bool": lambda: isinstance(value, bool), "mapping": lambda: isinstance(value, dict)}[self.kind]()
        if ok and self.low is not None:
            ok = value > self.low if self.low_open else value >= self.low
        if ok and self.high is not None:
            ok = value <= self.high
        if not ok:
            raise ValueError(f"{name} must be {self}, got {value!r}")
        return value


POSITIVE, NON_NEGATIVE = Allowed("int", 1), Allowed("int", 0)


def option(default, help: str, *, record: str | None = "differs", flag: str | None = "", short: str | None = None,
           choices=None, cli_choices: bool = True, metavar: str | None = None, allowed: Allowed | None = None):
    """A TrainConfig field. ``flag``: the CLI flag ("" derives ``--name-with-dashes``, None: no flag);
    ``choices``: the allowed values, or a function that reads them from a registry; ``cli_choices``: argparse
    enforces them (False: ``TrainConfig.resolve`` does, after the run's imports); ``allowed``: the type and
    range ``resolve`` checks."""
    if record not in (*RECORD_KINDS, None):
        raise ValueError(f"record must be one of {RECORD_KINDS} or None, got {record!r}")
    meta = {"help": help, "record": record, "flag": flag, "short": short, "choices": choices,
            "cli_choices": cli_choices, "metavar": metavar, "allowed": allowed}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class TrainConfig:
    """One training run as ``train.run`` takes it (``TrainConfig.from_dict(config)``, ``.to_dict()``)."""

    imports: list = option([], "import this module first (repeatable): a robot module of your own registers its "  # noqa: RUF009
                           "env (register_robot), e.g. --import examples.dual_iiwa; the run records it",
                           record="always", flag="--import", metavar="MODULE")
    env: str = option("dualarm/Modular-v1", "a registered env id, or one an --import module registers",
                      record="always", choices=env_choices, cli_choices=False, metavar="ENV_ID")
    algo: str = option("ppo", "the SB3 algorithm (bc: imitation of the RNN planner only)", record="always",
                       choices=ALGOS)
    shield: str = option("none", "the safety shield's solver (none: unshielded)", record="always",
                         choices=shield_choices, cli_choices=False)
    pretrain: str | None = option(None, "behaviour cloning from the RNN planner", choices=PRETRAIN)
    constraint: str = option("none", "how costs enter training: none, penalty (reward - cost_weight * cost) or "
                             "lagrangian (PPO-Lagrangian toward --cost-limit)", choices=CONSTRAINTS)
    cost_weight: float = option(1.0, "penalty per unit cost", allowed=Allowed("number", 0))
    cost_limit: float = option(1.0, "lagrangian: allowed expected cost per episode (cost: 1 per step and "
                               "violation kind)", allowed=Allowed("number", 0))
    lambda_lr: float = option(0.035, "lagrangian: the multiplier's Adam learning rate (OmniSafe's default)",
                               allowed=Allowed("number", 0))
    bc_steps: int = option(10_000, "expert transitions collected for behaviour cloning",
                           allowed=POSITIVE)
    bc_epochs: int = option(20, "behaviour cloning epochs", allowed=POSITIVE)
    residual: bool = option(False, "the policy's action adds to the RNN planner's", record="switch",
                            allowed=Allowed("bool"))
    residual_scale: float = option(1.0, "residual: the planner's action + this times the policy's, in (0, 1]",
                                   allowed=Allowed("number", 0, 1, low_open=True))
    action_penalty: float = option(0.0, "training reward - this * mean(a^2) of the policy's action (with "
                                   "--residual: the correction), e.g. 0.1", allowed=Allowed("number", 0))
    max_tracking_error: float | None = option(None, "training episodes end once the summed tracking error "
                                              "exceeds this (m), e.g. 0.3",
                                              allowed=Allowed("number", 0, low_open=True, none=True))
    env_kwargs: dict = option({}, "a DualArmEnv argument for training (repeatable) on top of the hyperparameter "  # noqa: RUF009
                              "file's, e.g. -e terminate_on_violation=false", record="mapping", short="-e",
                              metavar="KEY=VALUE", allowed=Allowed("mapping"))
    seed: int = option(0, "the run's seed", record="always", allowed=NON_NEGATIVE)
    timesteps: int | None = option(None, "target total timesteps (default: n_timesteps of the hyperparameter file)",
                                   record="always", allowed=Allowed("int", 1, none=True))
    n_envs: int | None = option(None, "parallel envs (default: from the hyperparameters)", record="always",
                                 allowed=Allowed("int", 1, none=True))
    vec_env: str = option("batched", "how the envs are stepped: batched (one compiled call for all, "
                          "dualarm_env.vector) or dummy (SB3's DummyVecEnv of single "
                          "envs); both give the same transitions", choices=VEC_ENVS)
    log_dir: str = option("runs", "root of the run folders", record="always")
    eval_freq: int = option(10_000, "timesteps between evaluations (0: only the final one)",
                             allowed=NON_NEGATIVE)
    eval_episodes: int = option(5, "episodes per evaluation", allowed=POSITIVE)
    checkpoint_freq: int = option(25_000, "timesteps between checkpoints (the last one is always saved)",
                                 allowed=NON_NEGATIVE)
    resume: bool = option(False, "continue the run folder's checkpoint to --timesteps", record="last")
    overwrite: bool = option(False, "delete an existing run folder first", record=None)
    progress_bar: bool = option(True, "hide the progress bar", record=None, flag="--no-progress-bar")
    verbose: int = option(0, "SB3's verbosity", record=None)
    device: str = option("cpu", "torch device", record=None, flag=None)
    n_threads: int = option(1, "torch threads", record=None, flag=None, allowed=POSITIVE)
    hyperparams: dict = option({}, "override one hyperparameter of the YAML entry (repeatable)", record="mapping",  # noqa: RUF009
                               short="-p", metavar="KEY=VALUE", allowed=Allowed("mapping"))
    command: str | None = option(None, "the command line, recorded in command.txt", record=None, flag=None)

    @classmethod
    def from_dict(cls, config: dict) -> TrainConfig:
        """A config dict (a ``train.run`` config, config.yml, a sweep trial); unknown keys are a ValueError
        naming the allowed ones."""
        unknown = set(config) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown config keys {sorted(unknown)}; allowed: {sorted(DEFAULTS)}")
        return cls(**copy.deepcopy(dict(config)))

    def to_dict(self) -> dict:
        return copy.deepcopy(asdict(self))

    def resolve(self):
        """The run this config asks for, validated and filled in (``train.resolved.ResolvedConfig``)."""
        from train.resolved import resolve

        return resolve(self)


FIELDS = {f.name: f for f in fields(TrainConfig)}
DEFAULTS = TrainConfig().to_dict()


def choices_of(name: str) -> tuple | None:
    """The allowed values of field ``name`` now (a registry's are read at this call), None if any."""
    choices = FIELDS[name].metadata["choices"]
    return choices() if callable(choices) else choices


def flag_of(name: str) -> str | None:
    flag = FIELDS[name].metadata["flag"]
    return "--" + name.replace("_", "-") if flag == "" else flag


OPTIONS_TABLE = "<!-- train options -->", "<!-- /train options -->"  # docs/training.md's marked block


def options_table() -> list[str]:
    """Every field as a markdown table row: its config key, its flag, its default, what it does and the
    values it allows (``python -m train options`` prints it; docs/training.md shows it)."""
    def shown(value):
        return "-" if value is None or value in ([], {}) else f"`{value}`"

    lines = ["| config key | flag | default | what |", "|---|---|---|---|"]
    for name, f in FIELDS.items():
        meta, flag = f.metadata, flag_of(name)
        flags = ", ".join(f"`{x}`" for x in (meta["short"], flag) if x) or "(config only)"
        choices = meta["choices"]
        if callable(choices):
            allowed = f"; allowed: {(choices.__doc__ or 'registered values').splitlines()[0].rstrip('.')}"
        else:
            allowed = f"; allowed: {', '.join('-' if c is None else f'`{c}`' for c in choices)}" if choices else ""
        help_ = meta["help"].replace("|", "\\|")
        lines.append(f"| `{name}` | {flags} | {shown(DEFAULTS[name])} | {help_}{allowed} |")
    return lines


def key_value(text: str) -> tuple:
    """One ``KEY=VALUE`` argument as (key, value), the value read as YAML (``3``, ``0.5``, ``null``, ``[1, 2]``)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key, yaml.safe_load(value)


def build_parser(**kwargs) -> argparse.ArgumentParser:
    """The ``python -m train`` parser: one option per field with a flag, its type from the annotation."""
    p = argparse.ArgumentParser(**kwargs)
    hints = typing.get_type_hints(TrainConfig)
    for name, f in FIELDS.items():
        flag, meta = flag_of(name), f.metadata
        if flag is None:
            continue
        default = f.default if f.default is not MISSING else f.default_factory()
        flags = [meta["short"], flag] if meta["short"] else [flag]
        extra = {"metavar": meta["metavar"]} if meta["metavar"] else {}
        choices = choices_of(name)
        help_text = meta["help"]
        if choices is not None and not meta["cli_choices"]:
            help_text += f": {', '.join(map(str, choices))} (default: {default})"
        elif default not in (None, [], {}, False, True):
            help_text += f" (default: {default})"
        hint = hints[name]
        if hint is bool:
            p.add_argument(*flags, dest=name, action="store_false" if default else "store_true", help=help_text)
        elif hint is list:
            p.add_argument(*flags, dest=name, action="append", default=[], help=help_text, **extra)
        elif hint is dict:
            p.add_argument(*flags, dest=name, type=key_value, action="append", default=[], help=help_text, **extra)
        else:
            kind = next(t for t in (int, float, str) if t in (hint, *typing.get_args(hint)))
            if choices is not None and meta["cli_choices"]:
                extra["choices"] = [c for c in choices if c is not None]
            p.add_argument(*flags, dest=name, type=None if kind is str else kind, default=default, help=help_text,
                           **extra)
    return p


def config_of_args(args: argparse.Namespace, argv=None) -> dict:
    """The ``train.run`` config of parsed flags (KEY=VALUE lists as dicts; ``argv``: the recorded command)."""
    config = {**vars(args), "hyperparams": dict(args.hyperparams), "env_kwargs": dict(args.env_kwargs)}
    if argv is not None:
        config["command"] = shlex.join(["python", "-m", "train", *argv])
    return config


def load_hyperparams(algo: str, env_id: str) -> dict:
    """The YAML entry ``train/hyperparams/{algo}.yml[env_id]``, else its ``default`` entry (as the zoo)."""
    table = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yml").read_text())
    if env_id not in table and "default" not in table:
        raise ValueError(f"no {algo} hyperparameters for {env_id!r}; known: {sorted(table)}")
    return copy.deepcopy(table.get(env_id, table.get("default")))


ZOO_KEYS = ("n_envs", "n_timesteps", "env_kwargs")  # hyperparameter file keys the command sets otherwise


def _pairs(mapping: dict, name: str, base: dict) -> list[tuple[str, object]]:
    """The KEY=VALUE pairs of mapping field ``name`` that the hyperparameter file ``base`` does not give."""
    if name == "env_kwargs":
        file_env = base.get("env_kwargs", {})
        return [(k, v) for k, v in mapping.items()
                if (k not in file_env or file_env[k] != v) and (k, v) != ("task_split", "train")]  # the default
    return [(k, v) for k, v in mapping.items() if k not in ZOO_KEYS and base.get(k) != v]


def command_of(cfg) -> str:
    """The command line that trains a resolved config (a ``ResolvedConfig``, or its dict) again (recorded
    when ``run`` is called from Python, e.g. by a sweep): each field as its ``record`` kind says."""
    if isinstance(cfg, dict):
        from train.resolved import ResolvedConfig

        cfg = ResolvedConfig.stored(cfg)
    base = load_hyperparams("ppo" if cfg.algo == "bc" else cfg.algo, cfg.env)
    parts = ["python", "-m", "train"]
    for kind in RECORD_KINDS:
        for name, f in FIELDS.items():
            if f.metadata["record"] != kind:
                continue
            flag, value = f.metadata["short"] or flag_of(name), getattr(cfg, name)
            if kind == "always":
                parts += [x for item in value for x in (flag, item)] if isinstance(value, list) else [flag, str(value)]
            elif kind == "differs" and value != DEFAULTS[name]:
                parts += [flag, str(value)]
            elif kind in ("switch", "last") and value:
                parts.append(flag)
            elif kind == "mapping":
                parts += [x for k, v in _pairs(value, name, base) for x in (flag, f"{k}={json.dumps(v)}")]
    return shlex.join(parts)
