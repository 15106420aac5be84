"""The online learner, run offline on a finished run's whole replay: is it the loss or the data's arrival?

Builds the run's own Learner (its train_config.json, plus any --set overrides of the learner section) on
the SFT start's actor, freezes the sampling set at the run's final replay (every episode, the final demo
buffer), runs --groups update groups of 50:50 batches exactly as the online learner samples them, and
evaluates the result on the project's unseen seeds. Against the online run's final success: equal means the
loss and optimiser decide; higher means the data arriving over time (early rows from a worse policy, a
demo buffer that fills late) holds the online run back.

    python benchmarks/learning/offline_learner_probe.py RUN_DIR SFT_POLICY [--groups 885] [--trials 50]
        [--set learner.losses.beta=1000000 ...]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.learner.learner import Learner
from rapolicy_ray.config.overrides import apply_overrides
from rapolicy_ray.workflows.evaluate import evaluate
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.config.train_config import TrainConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("sft_policy")
    ap.add_argument("--groups", type=int, default=885)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    args = ap.parse_args()
    torch.set_num_threads(1)
    run = Path(args.run_dir)
    cfg = apply_overrides(TrainConfig.from_dict(json.loads((run / "train_config.json").read_text())),
                          args.overrides)
    policy = Policy.load(args.sft_policy)
    learner = Learner(policy.actor, policy.feature_dim, PROPRIO_DIM, cfg.learner, seed=cfg.seed)
    buf = ReplayBuffer.recover(run / "replay", seed=cfg.seed)
    buf.begin_group()
    lc = cfg.learner
    for g in range(args.groups):
        m = learner.update_group(buf.sample(lc.critic_updates + lc.actor_updates, lc.batch_size, lc.demo_shares()))
        if g % 100 == 0:
            print(f"group {g}: " + ", ".join(f"{k} {m[k]:.3f}" for k in ("loss/actor", "actor/weight_mean")
                                             if k in m), flush=True)
    policy.actor.eval()
    res = evaluate(policy, policy.task, args.trials, progress=False)
    print(json.dumps({"run": args.run_dir, "overrides": args.overrides, "groups": args.groups,
                      "online_rows": buf.online_size, "demo_rows": buf.demo_size,
                      "success": [res.successes, res.trials]}), flush=True)


if __name__ == "__main__":
    main()
