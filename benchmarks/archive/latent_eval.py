"""A final policy evaluated twice on the same unseen seeds: z ~ N(0, I) (as always) and z = 0 (the notebook §6).

    python benchmarks/learning/latent_eval.py RUN_DIR [RUN_DIR ...] [--trials 50]

If the actor has learned to map the exploration noise onto its latent (a wide
spread of F(s, z) over z), acting at the latent's mean removes that spread.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rapolicy_ray.workflows.evaluate import evaluate
from rapolicy_ray.policy.policy import Policy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="+")
    ap.add_argument("--trials", type=int, default=50)
    args = ap.parse_args()
    for run in map(Path, args.run_dirs):
        task = json.loads((run / "summary.json").read_text())["task"]
        policy = Policy.load(run / "final_policy", task=task)
        drawn = evaluate(policy, task, args.trials, progress=False).successes
        act = policy.act
        policy.act = lambda obs, z, steps=None: act(obs, np.zeros_like(z), steps)
        zero = evaluate(policy, task, args.trials, progress=False).successes
        print(f"{run}: z ~ N(0, I) {drawn}/{args.trials}, z = 0 {zero}/{args.trials}", flush=True)


if __name__ == "__main__":
    main()
