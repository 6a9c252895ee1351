# PPO hyperparameters per env id (keys: SB3 PPO kwargs, plus n_envs, normalize, policy_kwargs).
# Tuned on dualarm/Modular-v0 for a 2-core CPU: 4 DummyVecEnv workers, small MLPs, one torch thread.
# Eval return 27 -> 155 in 50k steps (gamma 0.99), 28 -> 168 (gamma 0.98); n_steps 256 / batch 64 was slower.
dualarm/Modular-v0:
  n_envs: 4
  normalize: true          # VecNormalize on observations (tracking errors are ~1e-2 m, angles ~1 rad)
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

dualarm/Baxter-v0:
  n_envs: 4
  normalize: true
  policy: MlpPolicy
  n_steps: 512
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
    log_std_init: -1.0
