# SAC hyperparameters per env id (keys: SB3 SAC kwargs, plus n_envs, normalize, policy_kwargs).
# One gradient step per sample runs at ~60-90 fps here; train_freq 8 with 4 gradient steps is ~2x faster.
dualarm/Modular-v0:
  n_envs: 1
  normalize: true
  policy: MlpPolicy
  buffer_size: 200000      # covers a 200k-step run; the checkpointed buffer is ~80 MB
  learning_starts: 5000
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  tau: 0.005
  train_freq: 8
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]

dualarm/Baxter-v0:
  n_envs: 1
  normalize: true
  policy: MlpPolicy
  buffer_size: 200000
  learning_starts: 5000
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  tau: 0.005
  train_freq: 8
  gradient_steps: 4
  ent_coef: auto
  policy_kwargs:
    net_arch: [256, 256]
