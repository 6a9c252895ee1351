# The benchmark on dualarm/Baxter-v1 (random tasks, whole body): every method at the configuration its tuning
# chose (train/hyperparams/tuned.yml, from python -m train tune train/tuning/baxter.yml, the same budget for
# every method), PPO 1M and SAC 300k environment steps per run, 10 seeds of every PPO-family group and of BC,
# 5 of the SAC family.
#   python -m train sweep train/sweeps/baxter_v1.yml --workers 2    (resumable: run the same command again)
#   python -m train sweep train/sweeps/baxter_v1.yml --plan --plan-json docs/results/plans/baxter_v1.json --readme docs/benchmark.md
# Compute plan (--plan, docs/results/plans/baxter_v1.json): docs/benchmark.md.
log_dir: runs/benchmark_v1
envs: [dualarm/Baxter-v1]
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
methods:
  - {tuned: ppo}
  - {tuned: ppo_lagrangian}
  - {tuned: ppo_penalty}
  - {tuned: ppo_shielded}
  - {tuned: ppo_residual}
  - {tuned: bc_ppo_shielded}
  - {tuned: bc}
  - {tuned: sac, seeds: [0, 1, 2, 3, 4]}
  - {tuned: sac_lagrangian, seeds: [0, 1, 2, 3, 4]}
  - {tuned: sac_shielded, seeds: [0, 1, 2, 3, 4]}
budgets: {ppo: 1000000, sac: 300000}
overrides: {eval_freq: 50000, eval_episodes: 10, checkpoint_freq: 50000}
