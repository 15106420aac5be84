#!/usr/bin/env bash
# Issue 13: the 10-demo vision SFT (the shipped encoder) against the state preset's SFT on the same demos (reset
# seeds 0-9), 20 unseen trials each (the evaluation seeds). One SFT per cell, seed 0; a few minutes a cell here.
#   R=runs/s19 bash benchmarks/sft_vision_vs_state.sh     (PRESETS=state: the state cells alone)
set -u
R=${R:-runs/i13}; PRESETS=${PRESETS:-default state}
export MUJOCO_GL=egl OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
mkdir -p $R
for t in plug-charger pick-banana stack-blocks wipe-whiteboard; do
  for p in $PRESETS; do
    .venv/bin/rapolicy sft --task $t --demos 10 --preset $p --run-dir $R/$p-sft/$t --trials 20 --quiet > $R/$p-sft-$t.log 2>&1
    echo "$p $t: $(grep -o '[0-9]*/20 ([^)]*)' $R/$p-sft-$t.log | tail -1)"
  done
done
