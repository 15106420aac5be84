#!/usr/bin/env bash
# Paced learning runs (SPEC §8), at most PARALLEL (2) `rapolicy train` processes on the machine at once
# (runs started elsewhere count). Each line of the job file:  NAME TASK SEED ARGS...  (ARGS go to
# `rapolicy train`; a line's own --preset or --sft-checkpoint replaces the state preset and SFT/TASK: argparse keeps
# the last). Each run has its own MLflow sqlite store (ROOT/NAME/mlflow.db): concurrent first
# writers of one sqlite file race on MLflow's schema migration. A finished run (summary.json) is skipped.
# The store's path is resolved (realpath): run from a frozen worktree whose runs/ links here, the summaries still
# name the real store after the worktree is gone.
set -u
JOBS=${1:?job file}; ROOT=${ROOT:-runs/i11}; ROBOT_MIN=${ROBOT_MIN:-30}; PARALLEL=${PARALLEL:-2}
WALL_MIN=${WALL_MIN:-90}  # the wall-clock ceiling of a run (a slow machine may need more for ROBOT_MIN)
SFT=${SFT:-runs/sft-state}  # the SFT starts: SFT/TASK/policy
mkdir -p "$ROOT"
skip() {  # finished (summary.json), or a live `rapolicy train` on its run directory (another queue runs it)
  [ -f "$ROOT/$1/run/summary.json" ] && { echo "skip $1 (finished)"; return 0; }
  pgrep -f -- "--run-dir $ROOT/$1/run " > /dev/null && { echo "skip $1 (running)"; return 0; }
  return 1
}
run() {
  name=$1 task=$2 seed=$3; shift 3
  rm -rf "$ROOT/$name"; mkdir -p "$ROOT/$name"
  start=(--sft-checkpoint "$SFT/$task/policy")
  # hil-serl trains its own policy from scratch (the same demos, recorded in its run directory): no SFT start.
  case " $* " in *" --variant hil-serl "*) start=() ;; esac
  MUJOCO_GL=egl .venv/bin/rapolicy train --task "$task" --preset state --seed "$seed" --robot-minutes "$ROBOT_MIN" \
    --budget-minutes "$WALL_MIN" "${start[@]}" --run-dir "$ROOT/$name/run" \
    --mlflow-uri "sqlite:///$(realpath "$ROOT")/$name/mlflow.db" --experiment i11 --quiet "$@" > "$ROOT/$name/log.txt" 2>&1
  echo "done $name: $(grep -o '[0-9]*/50' "$ROOT/$name/log.txt" | tail -1)"
}
grep -v '^#' "$JOBS" | grep . | while read -r line; do
  skip ${line%% *} && continue
  while [ "$(pgrep -fc 'bin/rapolicy train')" -ge "$PARALLEL" ]; do sleep 5; done
  run $line &
  sleep 20  # let it start (and count) before the next check
done
wait
