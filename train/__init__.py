"""SB3 PPO/SAC training on the dual-arm envs: ``train.run(config) -> results`` and ``python -m train``.

    from train import run
    results = run({"env": "dualarm/Modular-v0", "algo": "ppo", "shield": "rnn", "seed": 0,
                   "timesteps": 200_000})
    results["run_dir"], results["train_collisions"], results["final_eval_return"]
"""

from train.core import ALGOS, DEFAULTS, SHIELDS, load_hyperparams, make_env, resolve_config, run, run_dir_of

__all__ = ["ALGOS", "DEFAULTS", "SHIELDS", "load_hyperparams", "make_env", "resolve_config", "run", "run_dir_of"]
