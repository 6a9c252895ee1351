#!/usr/bin/env bash
# The benchmark of the README ("Benchmark"): both sweeps, then every run and planner on the same 50
# held-out evaluation tasks -> results/benchmark/ (rl_benchmark.json, agents.md, figures); the committed
# docs/results/rl_benchmark.json holds an evaluation on training-split tasks, which this one does not extend.
# Resumable: after an interruption run it again (finished trials are skipped, the others resume from
# their checkpoints). About 12 h on a 2-core machine, two trials at a time (docs/benchmark.md). Extra
# arguments go to the sweeps.
set -euo pipefail
cd "$(dirname "$0")/.."
for robot in modular baxter; do
    python -m train sweep "train/sweeps/$robot.yml" --workers 2 "$@"
done
python -m evaluate agents --runs runs/benchmark --episodes 50 --json results/benchmark/rl_benchmark.json \
    --out results/benchmark --figures results/benchmark
