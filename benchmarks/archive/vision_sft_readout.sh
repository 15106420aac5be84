#!/usr/bin/env bash
# Issue 13, session 21 (RESULTS §21): the 10-demo vision SFT of plug-charger with the frozen state read-out
# (PolicyConfig.state_readout=0.005: a ridge from [features, proprio] to the task's state, fitted on 30 expert
# episodes of seeds 400,000+, and its goal-relative geometry appended to the features), SFT seeds 0-2 on seed 0's
# demos, scored on the first 50 evaluation seeds by stage_funnel.py. Run from the repository root after the demos
# are recorded (`rapolicy sft --task TASK --demos 10 --preset default --run-dir $R/default-sft/TASK`).
#   R=runs/s21 SEEDS="0 1 2" TASK=plug-charger bash benchmarks/learning/vision_sft_readout.sh
#
# 22:37, before any run: feature noise (vision_sft_noise.sh) keeps the heading... [wrong: 0.5 std loses the socket]
# 22:45, after seed 0's 20 trials (2/20) and before the rest: the heading near the rim at most 3 deg at every seed,
# and a 50-trial success mean of at least 8 (the state SFT's 8.7, the plain vision SFT's 5.7). Wrong if more than
# 6 deg at two seeds, or a mean at or below 6.
# [22:50: 5 / 8 / 9 of 50, heading 2.1 / 6.4 / 3.2 deg: the first part wrong, neither "wrong if" met]
# 22:51, before the runs with NAME=vision-readout-kp EXTRA="--set policy.readout_keypoint_terms=true --set
# policy.readout_episodes=150" (the keypoint probe's terms and episodes: 2.7 mm, 2.0 deg held out) and
# NAME=vision-readout-150 EXTRA="--set policy.readout_episodes=150" (its episodes alone): the keypoint read-out
# reaches the heading to 3 deg at every seed, the axis to 4.5 mm at the median, and a 50-trial mean of at least 9
# (the state SFT's 8.7); the linear one with 150 episodes within 1 of the 30-episode mean (7.3). Wrong if the
# keypoint read-out's mean is at or below 7.3.   [wrong: 7, 7, 7 of 50, though the heading held at every seed (1.2-2.4
# deg), the axis 4.9-5.9 mm; the linear 150: 9, 6, 10, 8.3, within 1 of 7.3 as predicted]
# 22:59, for pick-banana, stack-blocks, wipe-whiteboard (TASK=...) with the keypoint read-out, no prediction
# registered: the must-show's cells.
set -u
export MUJOCO_GL=egl OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
R=${R:-runs/s21}; SEEDS=${SEEDS:-0 1 2}; TASK=${TASK:-plug-charger}; DEMOS=$R/default-sft/$TASK/demos
NAME=${NAME:-vision-readout}; SCALE=${SCALE:-0.005}; shift $#
policies=()
for s in $SEEDS; do
  run=$R/$NAME-s$s/$TASK
  [ -f $run/sft.json ] || .venv/bin/rapolicy sft --task $TASK --preset default --seed $s --demo-dir $DEMOS \
    --trials 20 --quiet --set policy.state_readout=$SCALE ${EXTRA:-} --run-dir $run > $R/$NAME-s$s-$TASK.log 2>&1
  echo "$NAME seed $s: $(grep -o '[0-9]*/20 ([^)]*)' $R/$NAME-s$s-$TASK.log | tail -1)"
  policies+=($run/policy)
done
.venv/bin/python benchmarks/learning/stage_funnel.py $TASK "${policies[@]}" --trials 50
