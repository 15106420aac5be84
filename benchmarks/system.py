"""System costs of the online loop, measured in one run on a real local Ray.

    python benchmarks/system.py [--groups 60] [--learner-workers 1] [--task pick-banana]

Prints: update-group time and its split (sampling, compute, publish); robot
idle fraction caused by learning (time the rollout loop spent fetching
weights or waiting on replay, over its wall time); learner wait fraction
(time waiting for data, over the learner's time); publish-to-use latency of
new weights; and replay sampling cost per batch at 1M transitions against
the group time. The learner uses the default LearnerConfig (batch 112, 20 + 5
updates) on the state-only debug policy, with the warm-up shortened so that
weights are published from the second group on.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402


def replay_sampling_ms(rows: int, feature_dim: int, batches: int, batch: int) -> float:
    from rapolicy_ray.replay.buffer import ReplayBuffer
    from rapolicy_ray.replay.schema import Dims, Episode

    dims = Dims(feature_dim, 11, 10, 5)
    buf = ReplayBuffer(dims)
    t = 1000
    rng = np.random.default_rng(0)
    feats = rng.standard_normal((t, feature_dim)).astype(np.float16)
    ep = Episode(features=feats, proprio=np.zeros((t, 11), np.float32), actions=np.zeros((t, 10, 5), np.float32),
                 latents=np.zeros((t, 10, 5), np.float32), chunk_return=np.zeros(t, np.float32),
                 done=np.zeros(t, bool), next_features=feats, next_proprio=np.zeros((t, 11), np.float32),
                 intervened=np.zeros((t, 10), bool), policy_version=np.zeros(t, np.int64),
                 step=np.arange(t, dtype=np.int32), success=True, length=t)
    for _ in range(rows // t):
        buf.add_episode(ep)
    ep.intervened[::7, 0] = True
    buf.add_episode(ep)
    buf.begin_group()
    buf.sample(batches, batch)
    t0 = time.perf_counter()
    reps = 20
    for _ in range(reps):
        buf.sample(batches, batch)
    return (time.perf_counter() - t0) / reps / batches * 1000


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--groups", type=int, default=60)
    p.add_argument("--learner-workers", type=int, default=1)
    p.add_argument("--task", default="pick-banana")
    p.add_argument("--replay-rows", type=int, default=1_000_000)
    args = p.parse_args()

    from rapolicy_ray.experiment.job import train
    from rapolicy_ray.learner.learner import LearnerConfig
    from rapolicy_ray.config.train_config import Budget, train_preset

    cfg = train_preset("debug").replace(
        task=args.task, learner_workers=args.learner_workers, budget=Budget(online_minutes=15, groups=args.groups),
        learner=LearnerConfig(critic_warmup=20), log_every_s=5.0, eval_trials=1)
    with tempfile.TemporaryDirectory() as d:
        s = train(cfg, Path(d) / "run", experiment="system-benchmark", progress=False, log=lambda *a: None)
        import json

        hist = json.loads((Path(d) / "run" / "summary.json").read_text())["episodes_history"]
        import mlflow

        client = mlflow.tracking.MlflowClient(s["mlflow_uri"])

        def series(key):
            return np.array([m.value for m in client.get_metric_history(s["mlflow_run_id"], key)])

        group, sample, publish = series("time/group_s"), series("time/sample_s"), series("time/publish_s")
        wait, compute = series("time/learner_wait_s"), series("time/compute_s")
    steady = slice(len(group) // 5, None)  # skip the first groups (trainer warm-up, empty replay)
    g = group[steady].mean()
    idle = sum(h["idle_s"] for h in hist)
    wall = sum(h["wall_seconds"] for h in hist)
    robot = sum(h["robot_seconds"] for h in hist)
    lat = [h["sync_latency_s"] for h in hist if h["sync_latency_s"] is not None]
    print(f"{s['groups']} update groups, {s['episodes']} episodes, learner workers {args.learner_workers}, "
          f"{os.cpu_count()} cores")
    print(f"update group (steady state):  {g * 1000:7.1f} ms")
    print(f"  replay sampling:            {sample[steady].mean() * 1000:7.1f} ms ({sample[steady].mean() / g:5.1%})")
    print(f"  compute (20 critic + 5 actor): {compute[steady].mean() * 1000:5.1f} ms ({compute[steady].mean() / g:5.1%})")
    print(f"  publish weights:            {publish[steady].mean() * 1000:7.1f} ms ({publish[steady].mean() / g:5.1%})")
    print(f"  waiting for data:           {wait[steady].mean() * 1000:7.1f} ms ({wait[steady].mean() / g:5.1%})")
    print(f"learner wait fraction (all groups): {wait.sum() / group.sum():.2%}")
    print(f"robot idle caused by learning: {idle:.2f} s = {idle / wall:.3%} of the rollout's wall time "
          f"({wall:.0f} s, the sim runs faster than real time) = {idle / robot:.3%} of robot time ({robot:.0f} s)")
    if lat:
        print(f"publish-to-use latency of new weights: median {np.median(lat) * 1000:.0f} ms, "
              f"max {np.max(lat) * 1000:.0f} ms (bounded by the decision period)")
    ms = replay_sampling_ms(args.replay_rows, 320, 25, 112)
    print(f"replay sampling at {args.replay_rows:,} transitions (320-d features): {ms:.3f} ms per 112-batch, "
          f"{25 * ms:.1f} ms per group = {25 * ms / 1000 / g:.1%} of a group")


if __name__ == "__main__":
    main()
