# A quick look at the benchmark's shield comparison: PPO and SAC, with and without the RNN shield, 3 seeds,
# on the modular env the benchmark used (v0), PPO 61,440 and SAC 30,000 steps per run.
#   python -m train sweep train/sweeps/readme_small.yml      (re-running resumes)
log_dir: runs
envs: [dualarm/Modular-v0]
seeds: [0, 1, 2]
methods:
  - {algo: ppo, shield: none}
  - {algo: ppo, shield: rnn}
  - {algo: sac, shield: none}
  - {algo: sac, shield: rnn}
budgets: {ppo: 61440, sac: 30000}
overrides: {eval_freq: 10000, eval_episodes: 5}
