# Tuning on dualarm/Modular-v1 (random tasks, whole body): one Optuna study per method, the same budget each.
#   python -m train tune train/tuning/modular.yml --trials 10 --best train/hyperparams/tuned.yml \
#       --report-dir docs/results/tuning                      (resumable: run the same command again)
# Budget: 10 finished trials x 2 seeds x (PPO 150k | SAC 45k) steps = 3M PPO / 0.9M SAC steps per study, at
# most (pruned trials stop early): each trial seed gets 15% of the benchmark's budget (PPO 1M, SAC 300k).
# Every study searches the learning rate and the network size and the method's own knobs; every method may
# end its training episodes early (max_tracking_error, null: never). Scores: the mean over both seeds of 10
# deterministic episodes on training-split tasks from validation seeds (seed + 10000 on).
# Two workers (--workers 2): two single-thread runs side by side make about twice the steps per second of
# one (docs/results/speed.json key `train`). Each study's trials, steps and wall-clock: docs/results/tuning/.
log_dir: runs/tuning/modular
envs: [dualarm/Modular-v1]
seeds: [0, 1]
budget: {ppo: 150000, sac: 45000}
reports: 4
startup_trials: 4
overrides: {eval_freq: 0, eval_episodes: 10, checkpoint_freq: 37500}
methods:
  - name: ppo
    config: {algo: ppo, shield: none}
    space: &ppo
      learning_rate: {log: [5.0e-5, 1.0e-3]}
      net_arch: {choice: [[64, 64], [128, 128], [256, 256]]}
      max_tracking_error: {choice: [null, 0.3, 0.6]}
  - name: ppo_lagrangian
    config: {algo: ppo, constraint: lagrangian}
    space:
      <<: *ppo
      cost_limit: {log: [0.1, 5.0]}
      lambda_lr: {log: [0.005, 0.2]}
  - name: ppo_penalty
    config: {algo: ppo, constraint: penalty}
    space:
      <<: *ppo
      cost_weight: {log: [0.1, 20.0]}
  - name: ppo_shielded
    config: {algo: ppo, shield: rnn}
    space: *ppo
  - name: ppo_residual
    config: {algo: ppo, shield: rnn, residual: true}
    space:
      <<: *ppo
      residual_scale: {log: [0.02, 1.0]}
  - name: bc_ppo_shielded
    config: {algo: ppo, shield: rnn, pretrain: bc}
    space:
      <<: *ppo
      bc_steps: {choice: [20000, 50000]}
      bc_epochs: {int: [10, 40]}
  - name: bc
    config: {algo: bc}
    space:
      net_arch: {choice: [[64, 64], [128, 128], [256, 256]]}
      bc_steps: {choice: [20000, 50000, 100000]}
      bc_epochs: {int: [10, 60]}
  - name: sac
    config: {algo: sac, shield: none}
    space: &sac
      learning_rate: {log: [5.0e-5, 1.0e-3]}
      net_arch: {choice: [[64, 64], [128, 128], [256, 256]]}
      max_tracking_error: {choice: [null, 0.3, 0.6]}
      gradient_steps: {choice: [1, 2, 4]}   # 8 sub-envs, train_freq 1: update-to-data 0.125-0.5
  - name: sac_lagrangian
    config: {algo: sac, constraint: lagrangian}
    space:
      <<: *sac
      cost_limit: {log: [0.1, 5.0]}
      lambda_lr: {log: [0.005, 0.2]}
  - name: sac_shielded
    config: {algo: sac, shield: rnn}
    space: *sac
