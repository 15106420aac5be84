#!/usr/bin/env bash
# Issue 13: the 10-demo vision SFT (the shipped encoder) against the state preset's SFT on the same demos (reset
# seeds 0-9), 20 unseen trials each (the evaluation seeds). One SFT per cell and seed; a few minutes a cell here.
#   R=runs/s19 bash benchmarks/sft_vision_vs_state.sh     (PRESETS=state: the state cells alone)
#   R=runs/s19 SEEDS="1 2" bash benchmarks/sft_vision_vs_state.sh   (more SFT seeds on seed 0's demos)
# Seed 0 runs in R/P-sft/TASK, seed k in R/P-sft-sK/TASK; a cell already evaluated (its sft.json) is skipped.
# Since session 21 the `default` preset's SFT fits the frozen state read-out (RESULTS §21); RESULTS §2.1's vision
# cells are without it: EXTRA="--set policy.state_readout=none" (passed to every cell) reproduces them.
# Session 20, written before seeds 1 and 2 ran: over seeds 0-2, plug-charger's vision mean stays more than 5 points
# below the state mean (seed 0: 1/20 against 5/20), the other three tasks within 5 points. Wrong if plug-charger's
# vision mean is within 5 points of the state mean, or any other task's more than 5 points below it.
set -u
R=${R:-runs/i13}; PRESETS=${PRESETS:-default state}; SEEDS=${SEEDS:-0}
export MUJOCO_GL=egl OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
mkdir -p $R
for seed in $SEEDS; do
  for t in plug-charger pick-banana stack-blocks wipe-whiteboard; do
    for p in $PRESETS; do
      cell=$p-sft; demos=(); [ "$seed" = 0 ] || { cell=$p-sft-s$seed; demos=(--demo-dir $R/$p-sft/$t/demos); }
      [ -f $R/$cell/$t/sft.json ] || .venv/bin/rapolicy sft --task $t --demos 10 --preset $p --seed $seed \
        --run-dir $R/$cell/$t "${demos[@]}" --trials 20 --quiet ${EXTRA:-} > $R/$cell-$t.log 2>&1
      echo "$p $t seed $seed: $(grep -o '[0-9]*/20 ([^)]*)' $R/$cell-$t.log | tail -1)"
    done
  done
done
