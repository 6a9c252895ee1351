# The crossing track (docs/tracks.md): the hands swap sides; learned methods behind the shield against the
# planners, 5 seeds, each method at the configuration tuned on the track's base id, dualarm/Baxter-v1
# (train/hyperparams/tuned.yml; a track takes its base id's choice).
#   python -m train sweep train/sweeps/tracks_crossing.yml --workers 2    (resumable: run the same command again)
#   python -m train sweep train/sweeps/tracks_crossing.yml --plan --plan-json docs/results/plans/tracks_crossing.json --readme docs/tracks.md
# Compute plan (--plan, docs/results/plans/tracks_crossing.json, each group timed alone on a 2-core machine; its
# table is in docs/tracks.md): 20 runs, 5.2 h of the two cores at two runs side by side (residual PPO 3.4 h).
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
