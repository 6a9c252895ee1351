# The benchmark on dualarm/Modular-v1 (random tasks, whole body): every method at the configuration its tuning
# chose (train/hyperparams/tuned.yml, from python -m train tune train/tuning/modular.yml, the same budget for
# every method), PPO 1M and SAC 300k environment steps per run, 10 seeds of every PPO-family group and of BC,
# 5 of the SAC family.
#   python -m train sweep train/sweeps/modular_v1.yml --workers 2    (resumable: run the same command again)
#   python -m train sweep train/sweeps/modular_v1.yml --plan         (the compute plan below)
# Compute plan (--plan, docs/results/plans/modular_v1.json: each group alone on a 2-core machine, two runs
# side by side at 1.98x PPO, 2.14x SAC the speed of one): steps/s PPO 3,825, PPO-Lagrangian 3,283, cost shaping
# 1,715, shielded 2,691, residual 1,006, BC then shielded 1,767; SAC 271, SAC-Lagrangian 243, shielded SAC 361
# (the tuned update-to-data ratio: 1 gradient step per 8 samples); BC 2 min a run. 85 runs: 7.1 h of the two
# cores (PPO family 4.8 h, SAC 2.1 h, BC 0.2 h).
log_dir: runs/benchmark_v1
envs: [dualarm/Modular-v1]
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
