# SAC hyperparameters per env id, in rl-baselines3-zoo's format (it reads this file as it is: docs/training.md),
# keys: SB3 SAC kwargs plus n_timesteps, n_envs, normalize, env_kwargs. `default` serves any other id.
# Chosen by hand on dualarm/Modular-v0 for a 2-core CPU: 4 gradient steps every 8 samples (an update-to-data
# ratio of 0.5), gamma 0.98, observations normalised.
default: &default
  n_timesteps: 100000
  n_envs: 1
  normalize: {norm_obs: true, norm_reward: false}
  env_kwargs: {}
  policy: MlpPolicy
  buffer_size: 200000      # covers a 200k-step run; the checkpointed buffer is ~80 MB
  learning_starts: 2000
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.98
  tau: 0.005
  train_freq: 8
  gradient_steps: 4
  ent_coef: auto_0.1     # start at 0.1, not 1: rewards are <= 1 per step
  policy_kwargs:
    net_arch: [256, 256]

dualarm/Modular-v0: *default

dualarm/Baxter-v0: *default

# The v1 ids: 8 sub-envs of the batched vector env (python -m train's default --vec-env batched), one
# update round per vector step (8 samples) of 4 gradient steps: the default entry's update-to-data ratio (0.5).
dualarm/Modular-v1: &many
  <<: *default
  n_envs: 8
  train_freq: 1
  gradient_steps: 4

dualarm/Baxter-v1: *many

# The tracks (dualarm_env/tracks.py): their v1 base ids' entries
dualarm/BaxterCrossing-v1: *many
dualarm/ModularDynamic-v1: *many
dualarm/BaxterDynamic-v1: *many
