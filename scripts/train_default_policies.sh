#!/usr/bin/env bash
# Reproduce the shipped checkpoints (steer/assets/policies/{steer,rt1_baseline}) and their evaluation.
#
#   bash scripts/train_default_policies.sh [WORKDIR]      # default WORKDIR: data/default_policies
#
# 1. collect 480 scripted demonstrations (seed 3; the 8 default tasks x 60), 2. relabel them with STEER's
# primitives, 3. train the STEER policy (dense labels) and the RT-1-style baseline (the same frames with their
# original coarse tasks) side by side, one torch thread each, 4. evaluate both on every suite (steerability
# also on the seeds from 2000 and the held-out seeds from 3000; the scripted oracle beside them on pouring and
# the held-out steerability seeds). Commands end on the state-based success detector (steer eval's default
# --termination state). Each step is skipped when its output exists, so
# an interrupted run continues (`steer train --resume` picks up the last checkpoint). Copy the checkpoints
# (without train_state.pt) into steer/assets/policies/ to ship them.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-data/default_policies}
STEER=${STEER:-.venv/bin/steer}
export HF_HUB_OFFLINE=1
mkdir -p "$WORK"

[ -f "$WORK/sim/meta/info.json" ] || "$STEER" collect --episodes 480 --workers 2 --out "$WORK/sim" --seed 3
[ -f "$WORK/sim_steer/meta/info.json" ] || "$STEER" relabel "$WORK/sim" "$WORK/sim_steer" --score "$WORK/sim/groundtruth.jsonl"

train() {  # train OUT LABELS
  local resume=()
  [ -f "$WORK/$1/train_state.pt" ] && resume=(--resume)
  "$STEER" train --dataset "$WORK/sim_steer" --out "$WORK/$1" --labels "$2" --steps 5000 --seed 1 --threads 1 \
    --no-progress "${resume[@]}"
}
train steer dense > "$WORK/train_steer.log" 2>&1 &
train rt1_baseline original > "$WORK/train_rt1.log" 2>&1 &
wait
tail -n 4 "$WORK/train_steer.log" "$WORK/train_rt1.log"

"$STEER" eval --policy "$WORK/steer" --baseline "$WORK/rt1_baseline" --suite steerability --episodes 4 --seed 2000 \
  --workers 2 --no-progress --json "$WORK/eval_steerability_2000.json"
for suite in steerability new_objects naming; do
  "$STEER" eval --policy "$WORK/steer" --baseline "$WORK/rt1_baseline" --suite "$suite" --episodes 3 --seed 1000 \
    --workers 2 --no-progress --json "$WORK/eval_$suite.json"
done
"$STEER" eval --policy "$WORK/steer" --baseline "$WORK/rt1_baseline" --suite pouring --episodes 20 --seed 1000 \
  --oracle --workers 2 --no-progress --json "$WORK/eval_pouring.json"
# held out: run once, after every choice was made on the seeds above
"$STEER" eval --policy "$WORK/steer" --baseline "$WORK/rt1_baseline" --suite steerability --episodes 4 --seed 3000 \
  --oracle --workers 2 --no-progress --json "$WORK/eval_steerability_3000.json"
