#!/usr/bin/env bash
# Issue 13: the 10-demo vision SFT (the shipped encoder) against the state preset's SFT on the same demos (reset
# seeds 0-9), 20 unseen trials each (the evaluation seeds).
set -u
R=runs/i13
export MUJOCO_GL=egl OMP_NUM_THREADS=1
for t in plug-charger pick-banana stack-blocks wipe-whiteboard; do
  .venv/bin/rapolicy sft --task $t --demos 10 --run-dir $R/vision-sft/$t --trials 20 --quiet > $R/vision-sft-$t.log 2>&1
  echo "vision $t: $(grep -o '[0-9]*/20 ([^)]*)' $R/vision-sft-$t.log | tail -1)"
done
for t in plug-charger pick-banana; do  # the state SFT starts of RESULTS section 8 (same 10 demos)
  .venv/bin/rapolicy eval --checkpoint runs/sft-clip/$t/policy --task $t --trials 20 --quiet > $R/state-$t.log 2>&1
  echo "state $t: $(grep -o '[0-9]*/20 ([^)]*)' $R/state-$t.log | tail -1)"
done
for t in stack-blocks wipe-whiteboard; do
  .venv/bin/rapolicy sft --task $t --demos 10 --preset state --run-dir $R/state-sft/$t --trials 20 --quiet > $R/state-$t.log 2>&1
  echo "state $t: $(grep -o '[0-9]*/20 ([^)]*)' $R/state-$t.log | tail -1)"
done
