# PPO hyperparameters per env id, in rl-baselines3-zoo's format (it reads this file as it is: docs/training.md),
# keys: SB3 PPO kwargs plus n_timesteps, n_envs, normalize, env_kwargs. `default` serves any other id.
# Chosen by hand on dualarm/Modular-v0 for a 2-core CPU: 4 envs, small MLPs, one torch thread.
default: &default
  n_timesteps: 500000
  n_envs: 4
  normalize: {norm_obs: true, norm_reward: false}  # tracking errors are ~1e-2 m, angles ~1 rad
  env_kwargs: {}           # DualArmEnv kwargs, e.g. {terminate_on_violation: false} for cost-based methods
  policy: MlpPolicy
  n_steps: 512             # x 4 envs = 2048 samples per update
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0     # std 0.37 of the [-1, 1] action: random joint-limit hits are rarer early on

dualarm/Modular-v0: *default

dualarm/Baxter-v0: *default

# The v1 ids: many sub-envs, for the batched vector env (python -m train's default --vec-env batched): the same
# 2048 samples per update as 32 envs x 64 steps, in minibatches of 512 (4 per epoch instead of 16).
dualarm/Modular-v1: &many
  <<: *default
  n_envs: 32
  n_steps: 64
  batch_size: 512

dualarm/Baxter-v1: *many

# The tracks (dualarm_env/tracks.py): their v1 base ids' entries
dualarm/BaxterCrossing-v1: *many
dualarm/ModularDynamic-v1: *many
dualarm/BaxterDynamic-v1: *many
