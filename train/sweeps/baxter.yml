# The benchmark on dualarm/Baxter-v0 (random tasks): every method against the planners, 3 seeds.
#   python -m train sweep train/sweeps/baxter.yml            (resumable: run the same command again)
# Shielded PPO with early termination (max_tracking_error): on Baxter, PPO behind the shield sat at
# returns 5-20 for 200k+ steps on 2 of 3 seeds (no violation ends an episode there, and far off target the
# reward is flat); a trial with episodes ending 0.3 m off target reached 211 by 140k steps (seed 2). PPO-
# Lagrangian and cost shaping (no termination by design) stalled the same way (returns 0-67): both also run
# with the same early termination.
# Budgets: PPO 500k (flat from ~200k on the modular robot), SAC 200k (at 100k its curves still rose).
# Order: the PPO groups first (the early-termination ones were added after the first Baxter results),
# then SAC and imitation; the evaluation sorts groups by name, so the order only decides what finishes first.
# Shielded SAC with early termination: added after shielded SAC (no termination) ended at 35 / 61 / 68
# (training-time evaluations at 200k; 39.5 on the 50 tasks) with the modular robot's SAC hyperparameters;
# it ran last: 161.3 on the 50 tasks (153-167 per run), 0 training violations; resumed to 400k
# (copies of the runs, --timesteps 400000 --resume): 213.4, still rising slowly.
# Residual PPO: planner + 0.1 x policy (on the modular robot x1 lost ~20 return to the policy's imperfect zero).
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
