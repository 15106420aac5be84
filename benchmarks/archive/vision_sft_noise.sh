#!/usr/bin/env bash
# Issue 13, session 21 (RESULTS §21): feature noise in the 10-demo vision SFT of plug-charger (SFTConfig.feature_noise,
# Gaussian, in units of each feature's std over the demos), SFT seeds 0-2 on seed 0's demos, scored on the first 50
# evaluation seeds by stage_funnel.py. Run from the repository root; R holds the demos (`rapolicy sft --task
# plug-charger --demos 10 --preset default --run-dir $R/default-sft/plug-charger` records them).
#   R=runs/s21 LEVELS="0.25 0.5 1.0" SEEDS="0 1 2" bash benchmarks/learning/vision_sft_noise.sh
#
# 22:37, before the first run: noise 0.5 keeps the heading the 500-step SFT finds while the 2,000 steps fit the
# axis: the median heading error near the rim at most 3 deg at every seed, and a 50-trial success mean of at least
# 8 (the state SFT's 50-trial mean: 8.7; no noise: 5.7). Wrong if more than 6 deg at two seeds, or a mean at or
# below 6.   [wrong: 2 / 2 / 1 of 50, the prong over the socket in 25-26 of 50 (no noise: 45), 19 mm off the axis,
# 5.1-7.0 deg off the heading; noise 1.0: 0/20 at every seed. The noise drowns the keypoints' millimetres with the
# rest: the probe was stopped there]
set -u
export MUJOCO_GL=egl OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
R=${R:-runs/s21}; LEVELS=${LEVELS:-0.5}; SEEDS=${SEEDS:-0 1 2}
TASK=${TASK:-plug-charger}; DEMOS=$R/default-sft/$TASK/demos
for level in $LEVELS; do
  for s in $SEEDS; do
    run=$R/vision-noise$level-s$s/$TASK
    [ -f $run/sft.json ] || .venv/bin/rapolicy sft --task $TASK --preset default --seed $s --demo-dir $DEMOS \
      --trials 20 --quiet --set sft.feature_noise=$level --run-dir $run > $R/vision-noise$level-s$s-$TASK.log 2>&1
    echo "noise $level seed $s: $(grep -o '[0-9]*/20 ([^)]*)' $R/vision-noise$level-s$s-$TASK.log | tail -1)"
  done
  policies=(); for s in $SEEDS; do policies+=($R/vision-noise$level-s$s/$TASK/policy); done
  .venv/bin/python benchmarks/learning/stage_funnel.py $TASK "${policies[@]}" --trials 50
done
