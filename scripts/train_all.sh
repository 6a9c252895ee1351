#!/usr/bin/env bash
# A one-hour version of the shield comparison (PPO and SAC, with and without the RNN shield, 3 seeds,
# modular env), as a sweep: two runs at a time, finished runs skipped and unfinished ones resumed when re-invoked.
set -eu
python -m train sweep train/sweeps/readme_small.yml --workers 2 "$@"
