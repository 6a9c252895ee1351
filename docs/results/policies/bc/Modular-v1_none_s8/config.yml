imports: []
env: dualarm/Modular-v1
algo: bc
shield: none
pretrain: null
constraint: none
cost_weight: 1.0
cost_limit: 1.0
lambda_lr: 0.035
bc_steps: 100000
bc_epochs: 35
residual: false
residual_scale: 1.0
action_penalty: 0.0
max_tracking_error: null
env_kwargs:
  task_split: train
seed: 8
timesteps: 500000
n_envs: 32
vec_env: batched
log_dir: runs/benchmark_v1
eval_freq: 50000
eval_episodes: 10
checkpoint_freq: 50000
resume: false
overwrite: true
progress_bar: false
verbose: 0
device: cpu
n_threads: 1
hyperparams:
  n_timesteps: 500000
  n_envs: 32
  normalize:
    norm_obs: true
    norm_reward: false
  policy: MlpPolicy
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    log_std_init: -1.0
    net_arch:
    - 128
    - 128
