# The dynamic tracks (docs/tracks.md): learned methods behind the motor-aware shield against the RNN planner
# behind it, 5 seeds, with each method's configuration tuned on the track's base id (train/hyperparams/
# tuned.yml; a track takes its base id's choice).
#   python -m train sweep train/sweeps/tracks_dynamic.yml --workers 2      (resumable: run the same command again)
# Compute plan (docs/results/tracks/compute_plan.json, timed with the v1 entries' hyperparameters, two runs
# side by side on 2 cores), for the 5 seeds: ModularDynamic-v1 shielded PPO 0.3 h, residual PPO 0.7 h,
# PPO-Lagrangian 0.3 h, shielded SAC 1.3 h; BaxterDynamic-v1 1.2 h, 2.6 h, 0.5 h, 2.0 h (8.9 h in all).
log_dir: runs/tracks
envs: [dualarm/ModularDynamic-v1, dualarm/BaxterDynamic-v1]
seeds: [0, 1, 2, 3, 4]
methods:
  - {tuned: ppo_shielded}
  - {tuned: ppo_residual}
  - {tuned: ppo_lagrangian}
  - {tuned: sac_shielded}
budgets: {ppo: 1000000, sac: 200000}
overrides: {eval_freq: 50000, eval_episodes: 10, checkpoint_freq: 50000}
