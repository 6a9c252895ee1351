# The benchmark on dualarm/Baxter-v1 (random tasks, whole body): every method at the configuration its tuning
# chose (train/hyperparams/tuned.yml, from python -m train tune train/tuning/baxter.yml, the same budget for
# every method), PPO 1M and SAC 300k environment steps per run, 10 seeds of every group.
#   python -m train sweep train/sweeps/baxter_v1.yml --workers 2    (resumable: run the same command again)
#   python -m train sweep train/sweeps/baxter_v1.yml --plan --plan-json docs/results/plans/baxter_v1.json --readme docs/benchmark.md
# Compute plan (--plan, docs/results/plans/baxter_v1.json, each group timed alone on a 2-core machine; its
# table is in docs/benchmark.md): steps/s PPO 2,441, PPO-Lagrangian 2,262, cost shaping 2,732, shielded 1,003,
# residual 905, BC then shielded 2,168; SAC 250, SAC-Lagrangian 170, shielded SAC 304; BC 36 s a run.
# 100 runs: 11.5 h of the two cores at two runs side by side (PPO family 5.8 h, SAC 5.6 h, BC 0.1 h).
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
  - {tuned: sac}
  - {tuned: sac_lagrangian}
  - {tuned: sac_shielded}
budgets: {ppo: 1000000, sac: 300000}
overrides: {eval_freq: 50000, eval_episodes: 10, checkpoint_freq: 50000}
