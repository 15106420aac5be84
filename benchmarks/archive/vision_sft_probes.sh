#!/usr/bin/env bash
# Issue 13, session 20: the probes of RESULTS §20.1-20.2 on the 10-demo vision SFT of plug-charger, with the
# predictions as registered before each ran (the times are the session's clock). Run from the repository root
# after `R=runs/s19 SEEDS="0 1 2" bash benchmarks/sft_vision_vs_state.sh` (the starts and their demos).
#   bash benchmarks/learning/vision_sft_probes.sh
#
# 20:35, before the first funnel: the vision SFT (seed 0) reaches "over the socket (2 cm)" about as often as the
# state SFT (within 10 of 50) but "at the rim (4 mm)" less often, and its median off-axis distance near the rim is at
# least 1 mm larger. Wrong if within 0.5 mm of state's.                                   [wrong: 4.5 vs 4.6 mm]
# 20:42, before the heading rows of encoder_error.py: the features read the charger's heading against the socket to
# at least 3 deg at the median (keypoint probe). Wrong if under 1.5 deg.                 [not confirmed: 2.0 deg]
# 20:58, before the 10-episode probe: worse than 6 deg at the median. Wrong if within 1 deg of 3.7.  [wrong: 3.0]
# 21:00, before the pick-banana funnel: the vision policies' hand yaw at the banana at least twice the state SFT's,
# fewer grasps. Wrong if the vision SFT's is within 5 deg of the state SFT's.           [wrong: 8.0 vs 4.5, 32 each]
# ~21:00, before the small actor: the state preset's actor on the vision features reaches at least the state SFT's
# mean. Wrong if at or below the shipped vision actor's.                                  [wrong: 1.7%, the same]
# 21:44, before the step counts: (a) under-fitting: at 6,000 steps at most one seed more than 6 deg off the heading;
# (b) memorisation: the same at 500 steps; expected both wrong.                 [(a) wrong, (b) holds: 0.9-1.7 deg]
set -u
export MUJOCO_GL=egl
R=${R:-runs/s19}; OUT=${OUT:-runs/s20}; DEMOS=$R/default-sft/plug-charger/demos
funnel() { .venv/bin/python benchmarks/learning/stage_funnel.py plug-charger "$@" --trials 50; }
funnel $R/state-sft/plug-charger/policy $R/default-sft/plug-charger/policy
funnel $R/state-sft-s{1,2}/plug-charger/policy $R/default-sft-s{1,2}/plug-charger/policy
.venv/bin/python benchmarks/encoder_error.py rapolicy_ray/policy/encoders/default --task plug-charger
.venv/bin/python benchmarks/encoder_error.py rapolicy_ray/policy/encoders/default --task plug-charger --train-episodes 10
.venv/bin/python benchmarks/encoder_error.py rapolicy_ray/policy/encoders/default --task plug-charger --probe keypoints \
  --train-episodes 150
sft() {  # NAME SEED ARGS...: a vision SFT on seed 0's demos, 20 trials
  name=$1 seed=$2; shift 2
  .venv/bin/rapolicy sft --task plug-charger --preset default --seed "$seed" --demo-dir $DEMOS --trials 20 --quiet \
    --run-dir $OUT/$name-s$seed/plug-charger "$@" > $OUT/$name-s$seed.log 2>&1
  echo "$name seed $seed: $(grep -o '[0-9]*/20 ([^)]*)' $OUT/$name-s$seed.log | tail -1)"
}
for s in 0 1 2; do
  sft vision-small-sft $s --set policy.actor.hidden=256 --set policy.actor.blocks=2 --set policy.actor.time_dim=16 \
    --set sft.steps=1500 --set sft.lr=1e-3
done
for steps in 500 6000; do for s in 0 1 2; do sft vision-sft-steps$steps $s --steps $steps; done; done
funnel $OUT/vision-small-sft-s0/plug-charger/policy $OUT/vision-sft-steps{500,6000}-s{0,1,2}/plug-charger/policy
