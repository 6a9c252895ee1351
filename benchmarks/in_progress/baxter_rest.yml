# train/tuning/baxter.yml with only the studies not yet reported in docs/results/tuning/.
log_dir: runs/tuning/baxter
envs:
- dualarm/Baxter-v1
seeds:
- 0
- 1
budget:
  ppo: 150000
  sac: 45000
reports: 4
startup_trials: 4
overrides:
  eval_freq: 0
  eval_episodes: 10
  checkpoint_freq: 37500
methods:
- name: sac_lagrangian
  config:
    algo: sac
    constraint: lagrangian
  space:
    learning_rate:
      log:
      - 5.0e-05
      - 0.001
    net_arch:
      choice:
      - - 64
        - 64
      - - 128
        - 128
      - - 256
        - 256
    max_tracking_error:
      choice:
      - null
      - 0.3
      - 0.6
    gradient_steps:
      choice:
      - 1
      - 2
      - 4
    cost_limit:
      log:
      - 0.1
      - 5.0
    lambda_lr:
      log:
      - 0.005
      - 0.2
