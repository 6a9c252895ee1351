# The dynamic tracks (docs/tracks.md): learned methods behind the motor-aware shield against the RNN planner
# behind it, 5 seeds, with each method's configuration tuned on the track's base id (train/hyperparams/
# tuned.yml; a track takes its base id's choice).
#   python -m train sweep train/sweeps/tracks_dynamic.yml --workers 2      (resumable: run the same command again)
#   python -m train sweep train/sweeps/tracks_dynamic.yml --plan --plan-json docs/results/plans/tracks_dynamic.json --readme docs/tracks.md
# Compute plan (--plan, docs/results/plans/tracks_dynamic.json, each group timed alone on a 2-core machine; its
# table is in docs/tracks.md): 40 runs, 5.9 h of the two cores at two runs side by side (ModularDynamic-v1
# 1.9 h, BaxterDynamic-v1 4.0 h).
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
