"""Scale-out on one machine: env steps/s with 1 and 2 rollout actors, update groups/s with 1 and 2 learner workers.

    python benchmarks/scale.py [--seconds 60] [--task pick-banana]

Four short online runs of the debug preset on a real local Ray, one after
another in this process, each for the same wall-clock budget: (rollout
actors, learner workers) = (1, 1), (2, 1), (1, 2), (2, 2). Printed per run:
control steps per second summed over the robots (each rollout actor records
its own robot id), update groups per second, and both as ratios to (1, 1)
measured in the same invocation. On a 2-core machine the rollout actors and
the learner share the cores, so more of one side takes from the other; the
docs (docs/BENCHMARKS.md) give what to expect when each side has its own.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

SHAPES = ((1, 1), (2, 1), (1, 2), (2, 2))


def one_run(task: str, seconds: float, robots: int, workers: int, root: Path) -> dict:
    from rapolicy_ray.experiment.job import train
    from rapolicy_ray.config.train_config import Budget, train_preset

    cfg = train_preset("debug").replace(task=task, rollout_actors=robots, learner_workers=workers,
                                        budget=Budget(online_minutes=seconds / 60), eval_trials=1, log_every_s=5.0,
                                        checkpoint_every=1000)
    s = train(cfg, root / f"r{robots}-w{workers}", experiment="scale-benchmark", progress=False, log=lambda *a: None)
    hist = s["episodes_history"]
    steps = sum(h["steps"] for h in hist)
    return {"robots": robots, "workers": workers, "online_s": s["online_s"], "steps_per_s": steps / s["online_s"],
            "groups_per_s": s["groups"] / s["online_s"], "episodes_by_robot": dict(Counter(h["robot_id"] for h in hist))}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=60.0, help="online seconds per run")
    p.add_argument("--task", default="pick-banana")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        rows = [one_run(args.task, args.seconds, r, w, Path(d)) for r, w in SHAPES]
    base = rows[0]
    print(f"{args.task}, debug preset, {args.seconds:.0f} online s per run, {os.cpu_count()} cores")
    print("| rollout actors | learner workers | env steps/s | vs (1, 1) | update groups/s | vs (1, 1) | episodes per robot |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['robots']} | {r['workers']} | {r['steps_per_s']:.0f} | {r['steps_per_s'] / base['steps_per_s']:.2f}x "
              f"| {r['groups_per_s']:.2f} | {r['groups_per_s'] / base['groups_per_s']:.2f}x | {r['episodes_by_robot']} |")


if __name__ == "__main__":
    main()
