#!/usr/bin/env bash
# Reproduce the shipped models: the shared free-driving policy, one car-following policy per style,
# each pair packed (with the gate's verdict) into sumo_rlcf/models/NAME.safetensors.
# About 5 minutes (free) + 10-13 minutes (each follow) of one CPU core; the follow runs may go in parallel.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m sumo_rlcf.train free --config training/default_free.toml --out runs/default_free
for style in default T1.0 T2.0; do
  python -m sumo_rlcf.train follow --config "training/${style}_follow.toml" --out "runs/${style}_follow" &
done
wait
for style in default T1.0 T2.0; do
  python -m sumo_rlcf.pack --free runs/default_free/policy.safetensors \
    --follow "runs/${style}_follow" --name "$style" --out "sumo_rlcf/models/${style}.safetensors"
done
