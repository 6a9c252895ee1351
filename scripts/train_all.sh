#!/usr/bin/env bash
# The README's RL result: PPO and SAC, with and without the RNN shield, 3 seeds each, on the modular env.
# Two runs at a time (2 cores); each run resumes from its checkpoint when re-invoked with the same budget.
set -u
PPO_STEPS=${PPO_STEPS:-60000}
SAC_STEPS=${SAC_STEPS:-30000}
LOG_DIR=${LOG_DIR:-runs}
mkdir -p "$LOG_DIR"
for seed in 0 1 2; do
  for shield in none rnn; do
    echo "--algo ppo --shield $shield --seed $seed --timesteps $PPO_STEPS"
    echo "--algo sac --shield $shield --seed $seed --timesteps $SAC_STEPS"
  done
done | xargs -P 2 -I{} sh -c "python -m train --env dualarm/Modular-v0 {} --log-dir $LOG_DIR --resume \
  --eval-freq 10000 --eval-episodes 5 --no-progress-bar >> $LOG_DIR/train_all.log 2>&1"
