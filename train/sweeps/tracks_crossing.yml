# The crossing track (docs/tracks.md): the hands swap sides; learned methods behind the shield against the
# planners, 5 seeds, each method at the configuration tuned on the track's base id, dualarm/Baxter-v1
# (train/hyperparams/tuned.yml; a track takes its base id's choice).
#   python -m train sweep train/sweeps/tracks_crossing.yml --workers 2    (resumable: run the same command again)
# Compute plan (docs/results/tracks/compute_plan.json, timed with the v1 entries' hyperparameters, two runs
# side by side on 2 cores): shielded PPO 0.3 h, residual PPO 4.4 h, BC then shielded PPO 0.4 h, shielded
# SAC 1.6 h for the 5 seeds (6.7 h in all).
log_dir: runs/tracks
envs: [dualarm/BaxterCrossing-v1]
seeds: [0, 1, 2, 3, 4]
methods:
  - {tuned: ppo_shielded}
  - {tuned: ppo_residual}
  - {tuned: bc_ppo_shielded}
  - {tuned: sac_shielded}
budgets: {ppo: 1000000, sac: 200000}
overrides: {eval_freq: 50000, eval_episodes: 10, checkpoint_freq: 50000}
