# The benchmark on dualarm/Baxter-v0 (random tasks): every method against the planners, 3 seeds.
#   python -m train sweep train/sweeps/baxter.yml            (resumable: run the same command again)
# Early termination (max_tracking_error: 0.3, training episodes end 0.3 m off target) for shielded PPO,
# PPO-Lagrangian, cost shaping and shielded SAC beside the same methods without it: on Baxter no violation
# ends a shielded episode and far off target the reward is flat, so without it PPO can sit at low returns
# for the whole budget (docs/benchmark.md has both rows of each).
# Budgets: PPO 500k, SAC 200k. Residual PPO: planner + 0.1 x policy.
log_dir: runs/benchmark
envs: [dualarm/Baxter-v0]
seeds: [0, 1, 2]
methods:
  - {algo: ppo, shield: none}
  - {algo: ppo, shield: rnn}
  - {algo: ppo, constraint: lagrangian, cost_limit: 1.0}
  - {algo: ppo, constraint: penalty, cost_weight: 1.0}
  - {algo: ppo, shield: rnn, residual: true, residual_scale: 0.1}   # planner + 0.1 x policy
  - {algo: ppo, shield: rnn, max_tracking_error: 0.3}   # training episodes end 0.3 m off target
  - {algo: ppo, constraint: lagrangian, cost_limit: 1.0, max_tracking_error: 0.3}  # the cost methods stalled too
  - {algo: ppo, constraint: penalty, cost_weight: 1.0, max_tracking_error: 0.3}
  - {algo: sac, shield: none}
  - {algo: sac, shield: rnn}
  - {algo: sac, constraint: lagrangian, cost_limit: 1.0}
  - {algo: bc, bc_steps: 50000, bc_epochs: 30}
  - {algo: ppo, shield: rnn, pretrain: bc, bc_steps: 50000, bc_epochs: 30}
  - {algo: sac, shield: rnn, max_tracking_error: 0.3}   # shielded SAC stalled at 35-68
budgets: {ppo: 500000, sac: 200000}
overrides: {eval_freq: 20000, eval_episodes: 10, checkpoint_freq: 20000}
