"""SB3 PPO/SAC training on the dual-arm envs: ``train.run(config) -> results`` and ``python -m train``.

    from train import run
    results = run({"env": "dualarm/Modular-v1", "algo": "ppo", "shield": "rnn", "seed": 0,
                   "timesteps": 200_000})
    results["run_dir"], results["train_collisions"], results["final_eval_return"]
"""

from train.config import ALGOS, DEFAULTS, TrainConfig, load_hyperparams
from train.core import make_vec_env, resolve_config, run, run_dir_of
from train.methods import Method
from train.resolved import ResolvedConfig
from train.run_folder import RunFolder

__all__ = ["ALGOS", "DEFAULTS", "SHIELDS", "Method", "ResolvedConfig", "RunFolder", "TrainConfig", "load_hyperparams", "make_vec_env",
           "resolve_config", "run", "run_dir_of"]


def __getattr__(name):
    if name == "SHIELDS":  # read at use, as train.core.SHIELDS
        from train.config import shield_choices

        return shield_choices()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
