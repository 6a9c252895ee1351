#!/usr/bin/env bash
# The benchmark of the README ("Benchmark"): both sweeps, then every run and planner on the same 50
# evaluation tasks -> docs/results/rl_benchmark.json, docs/results/agents.md, docs/figures/*.png.
# Resumable: after an interruption run it again (finished trials are skipped, the others resume from
# their checkpoints). ~10 h on a 2-core machine, two trials at a time. Extra arguments go to the sweeps.
set -euo pipefail
cd "$(dirname "$0")/.."
for robot in modular baxter; do
    python -m train sweep "train/sweeps/$robot.yml" --workers 2 "$@"
done
python -m evaluate agents --runs runs/benchmark --episodes 50 --json docs/results/rl_benchmark.json \
    --out docs/results --figures docs/figures --readme README.md
