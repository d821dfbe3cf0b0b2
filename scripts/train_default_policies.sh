#!/usr/bin/env bash
# Reproduce the shipped checkpoints (steer/assets/policies/{steer,rt1_baseline}) and their evaluation.
#
#   bash scripts/train_default_policies.sh [WORKDIR]      # default WORKDIR: data/default_policies
#
# 1. collect 1440 scripted demonstrations, half their places pressed onto the table (three collections of the
# 8 default tasks x 60, seeds 3, 5, 7), and 120 top-down picks of the blue bowl and the green block (seed 9),
# 2. relabel them with STEER's primitives, 3. train the STEER policy (dense labels) and the RT-1-style
# baseline (the same frames with their original coarse tasks) on all four as one, one after the other, each
# with the weights of a one-thread run on two threads (steer_stage1, rt1_stage1), 4. collect 1160 more (240 picks of
# the pink cup and the red can, the demonstrator coming from the lower neighbour's side where both sides are
# blocked, `--lower-blockers`, seed 11; 480 of the 8 default tasks, seed 11; 200 stand-ups of the cup and the
# can, three in four lying with the top towards the midline, seed 13; 240 side picks of the cup and the can
# with --lower-blockers, seed 21), relabel them naming each side grasp's side (`--name-sides`), and continue
# both checkpoints for 4000 steps (`--init`) on them and stage 1's bowl and block picks, each demonstrated
# close extended back over the frames already at the closing pose (close_radius 0.012), the named side given
# its own direction in the instruction embedding (side_code 1.0; steer_stage2, rt1_stage2), 5. collect 320 more of
# the 8 default tasks (seed 31) and continue both for 3000 steps on stage 2's data, these and the bowl and
# block picks, with the object names made to matter (name_swap, pointer_loss, name_match): the shipped steer
# and rt1_baseline, 6. evaluate those on every suite (steerability also on the seeds from 2000 and 3000 and
# the held-out seeds from 6000 and 8000, pouring also on the seeds from 4000 and the held-out ones from 5000,
# 7000, 9000, 10000, 11000, 12000 and 13000; the pour's grasp names the side with room for STEER, `steer eval
# --pour-side auto`; the scripted oracle beside them on pouring and steerability from 3000; the named sides
# followed, `--suite sides`; objects carried near the bowl, `--suite move_near`). Commands end on the
# state-based success detector (steer eval's default --termination state). The options of each training stage
# are in recipes/{steer,rt1}_stage{1,2,3}.yaml; this script gives them their data. Each collection and
# training is skipped when its output exists, so an interrupted run continues (`steer train --resume` picks up
# the last checkpoint). Copy the checkpoints (without train_state.pt) into steer/assets/policies/ to ship
# them. About 3.8 h on 2 cores, 2.7 h of it collecting.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK=${1:-data/default_policies}
STEER=${STEER:-.venv/bin/steer}
export HF_HUB_OFFLINE=1
mkdir -p "$WORK"

collect() {  # collect NAME SEED [--name-sides] [steer collect options...]
  local name=$1 seed=$2 relabel=()
  shift 2
  if [ "${1:-}" = "--name-sides" ]; then relabel=(--name-sides); shift; fi
  [ -f "$WORK/$name/meta/info.json" ] || "$STEER" collect --workers 2 --out "$WORK/$name" --seed "$seed" "$@"
  [ -f "$WORK/${name}_steer/meta/info.json" ] ||
    "$STEER" relabel "$WORK/$name" "$WORK/${name}_steer" --score "$WORK/$name/groundtruth.jsonl" "${relabel[@]}"
}
collect sim3 3 --episodes 480 --press-prob 0.5
collect sim5 5 --episodes 480 --press-prob 0.5
collect sim7 7 --episodes 480 --press-prob 0.5
collect sim_picks 9 --episodes 120 --press-prob 0.5 --tasks "pick blue bowl" "pick green block"
DATA=("$WORK/sim3_steer" "$WORK/sim5_steer" "$WORK/sim7_steer" "$WORK/sim_picks_steer")

train() {  # train OUT RECIPE [steer train options...]
  local out=$1 recipe=$2 resume=()
  shift 2
  [ -f "$WORK/$out/train_state.pt" ] && resume=(--resume)
  "$STEER" train --config "recipes/$recipe.yaml" --dataset "${DATA[@]}" --out "$WORK/$out" --no-progress \
    "${resume[@]}" "$@"
}
# Stages 1 and 2 were trained on one torch thread each, the two checkpoints side by side. LayerNorm's
# backward is the one kernel whose sums depend on the thread count: run on one thread (reduce_threads 1),
# it gives two-thread runs the one-thread weights bit for bit, and each run, one after the other, gets both
# cores.
train steer_stage1 steer_stage1 > "$WORK/train_steer_stage1.log" 2>&1
train rt1_stage1 rt1_stage1 > "$WORK/train_rt1_stage1.log" 2>&1
tail -n 4 "$WORK/train_steer_stage1.log" "$WORK/train_rt1_stage1.log"

# stage 2 (session 31): each side grasp's side named in its instruction (relabel --name-sides), where
# neighbours block both sides the demonstrator coming from the lower one's (--lower-blockers, session 30)
collect cupcan_lb 11 --name-sides --episodes 240 --press-prob 0.5 --lower-blockers \
  --tasks "pick pink cup" "pick red can"
collect sim11 11 --name-sides --episodes 480 --press-prob 0.5
# 200 stand-ups, three in four of a cup or can lying with its top towards the midline (session 23)
collect upright13 13 --name-sides --episodes 200 --press-prob 0.5 --lying-inward 0.75 \
  --tasks "place pink cup upright" "place red can upright"
# 240 side picks of the cup and the can (session 30), listed twice below: drawn twice as often
collect side_lb 21 --name-sides --episodes 240 --press-prob 0.5 --approach side --lower-blockers \
  --tasks "pick pink cup" "pick red can"
DATA=("$WORK/cupcan_lb_steer" "$WORK/sim11_steer" "$WORK/upright13_steer" "$WORK/side_lb_steer"
  "$WORK/side_lb_steer" "$WORK/sim_picks_steer")
# 4000 steps on from the first runs, keeping their action bins and normalization (the configs then say
# 14,000); the named side given a direction of its own in the instruction embedding (side_code); both
# checkpoints close their gripper at p(close) > 0.6 (close_threshold, inference only)
train steer_stage2 steer_stage2 --init "$WORK/steer_stage1" > "$WORK/train_steer_stage2.log" 2>&1
train rt1_stage2 rt1_stage2 --init "$WORK/rt1_stage1" > "$WORK/train_rt1_stage2.log" 2>&1
tail -n 4 "$WORK/train_steer_stage2.log" "$WORK/train_rt1_stage2.log"

# stage 3 (sessions 33-36): the object's name made to matter, so that a new object is grasped by its own name.
# 320 more of the 8 default tasks (seed 31); then 3000 steps on from stage 2 on stage 2's data, these, and
# stage 1's bowl and block picks twice (their relabel is the same with --name-sides: top-down grasps name no
# side), half the samples' objects renamed to made-up names in instruction and tokens alike (name_swap 0.5),
# a cross-entropy term teaching the target pointer which object the instruction aims at (pointer_loss 1.0:
# the object acted on, or the destination of "place X near Y"), and the sentence encoder's instruction-to-name
# similarity added to that pointer (name_match 10). Two torch threads with their own LayerNorm sums
# (reduce_threads 0), one run after the other: the shipped weights were trained so.
collect sim31 31 --name-sides --episodes 320 --press-prob 0.5
DATA=("$WORK/cupcan_lb_steer" "$WORK/sim11_steer" "$WORK/sim31_steer" "$WORK/upright13_steer"
  "$WORK/side_lb_steer" "$WORK/side_lb_steer" "$WORK/sim_picks_steer" "$WORK/sim_picks_steer")
train steer steer_stage3 --init "$WORK/steer_stage2" > "$WORK/train_steer.log" 2>&1
train rt1_baseline rt1_stage3 --init "$WORK/rt1_stage2" > "$WORK/train_rt1.log" 2>&1
tail -n 4 "$WORK/train_steer.log" "$WORK/train_rt1.log"

# stage 4 (a candidate, not shipped: docs/policy.md): the carry a pour into a bowl needs. 360 "move X over Y" demonstrations of the cup and the can over
# the bowl (240 with any grasp, seed 41; 120 from the side, seed 43), whose relabeled carry after the lift
# says "move the pink cup over the blue bowl", and 240 more of the 8 default tasks (seed 45) so that what the
# earlier stages learned stays; 2000 steps on from stage 3 at lr 1e-4, stage 3's options otherwise
collect over41 41 --name-sides --episodes 240 --press-prob 0.5 --other-side 0.5 --lower-blockers \
  --tasks "move pink cup over blue bowl" "move red can over blue bowl"
collect overside43 43 --name-sides --episodes 120 --approach side --other-side 0.5 --lower-blockers \
  --tasks "move pink cup over blue bowl" "move red can over blue bowl"
collect replay45 45 --name-sides --episodes 240 --press-prob 0.5
DATA=("$WORK/over41_steer" "$WORK/overside43_steer" "$WORK/replay45_steer")
train steer_stage4 steer_stage4 --init "$WORK/steer" > "$WORK/train_steer_stage4.log" 2>&1
train rt1_stage4 rt1_stage4 --init "$WORK/rt1_baseline" > "$WORK/train_rt1_stage4.log" 2>&1
tail -n 4 "$WORK/train_steer_stage4.log" "$WORK/train_rt1_stage4.log"

evaluate() {  # evaluate SUITE EPISODES SEED JSON [steer eval options...]: both checkpoints, side by side
  local suite=$1 episodes=$2 seed=$3 json=$4
  shift 4
  "$STEER" eval --policy "$WORK/steer" --baseline "$WORK/rt1_baseline" --suite "$suite" --episodes "$episodes" \
    --seed "$seed" --workers 2 --no-progress --json "$WORK/$json" "$@"
}
evaluate steerability 4 2000 eval_steerability_2000.json
for suite in steerability new_objects naming; do
  evaluate "$suite" 3 1000 "eval_$suite.json"
done
evaluate new_objects 10 2000 eval_new_objects_2000.json  # session 34: 30 more new-object episodes
evaluate pouring 20 1000 eval_pouring.json --oracle
# the recipe and the training seed were chosen on these and on the pouring seeds from 1000 above
evaluate steerability 4 3000 eval_steerability_3000.json --oracle
evaluate pouring 20 4000 eval_pouring_4000.json --oracle
# held out: run once, after every choice was made on the seeds above
evaluate steerability 4 6000 eval_steerability_6000.json --oracle
evaluate pouring 20 5000 eval_pouring_5000.json --oracle
# held out a second time (session 21, new seeds, run once on the session-19 weights)
evaluate steerability 4 8000 eval_steerability_8000.json --oracle
evaluate pouring 20 7000 eval_pouring_7000.json --oracle
# held out a third time (session 31): 9000 seen while choosing between two candidates, 10000 and 11000 run once;
# 12000 and 13000 first run in session 32, comparing close thresholds
for seed in 9000 10000 11000 12000 13000; do
  evaluate pouring 20 "$seed" "eval_pouring_$seed.json"
done
# does STEER come from the side it is told? (the baseline's coarse tasks cannot say a side)
"$STEER" eval --policy "$WORK/steer" --baseline none --suite sides --episodes 10 --seed 3000 --workers 2 \
  --no-progress --json "$WORK/eval_sides.json"
# does it carry an object to the one named? (session 36: the cup, the can and the block to the blue bowl)
evaluate move_near 10 0 eval_move_near.json
