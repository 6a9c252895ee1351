# The benchmark on dualarm/Modular-v0 (random tasks): every method against the planners, 3 seeds.
#   python -m train sweep train/sweeps/modular.yml            (resumable: run the same command again)
# Shielded PPO with early termination (max_tracking_error: training episodes end 0.3 m off target) beside
# shielded PPO without it. Budgets: PPO 500k, SAC 200k. Residual PPO: planner + 0.1 x policy, and at x1 as a
# group of its own.
log_dir: runs/benchmark
envs: [dualarm/Modular-v0]
seeds: [0, 1, 2]
methods:
  - {algo: ppo, shield: none}
  - {algo: ppo, shield: rnn}
  - {algo: ppo, constraint: lagrangian, cost_limit: 1.0}
  - {algo: ppo, constraint: penalty, cost_weight: 1.0}
  - {algo: ppo, shield: rnn, residual: true}
  - {algo: ppo, shield: rnn, residual: true, residual_scale: 0.1}   # planner + 0.1 x policy
  - {algo: sac, shield: none}
  - {algo: sac, shield: rnn}
  - {algo: sac, constraint: lagrangian, cost_limit: 1.0}
  - {algo: bc, bc_steps: 50000, bc_epochs: 30}
  - {algo: ppo, shield: rnn, pretrain: bc, bc_steps: 50000, bc_epochs: 30}
  - {algo: ppo, shield: rnn, max_tracking_error: 0.3}   # training episodes end 0.3 m off target
budgets: {ppo: 500000, sac: 200000}
overrides: {eval_freq: 20000, eval_episodes: 10, checkpoint_freq: 20000}
