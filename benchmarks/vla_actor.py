"""A VLA-sized actor end to end (issue 44): the flow actor's trainable head at about 100M parameters, through the
whole system on tests/multinode.py's three-node cluster (the robot on its node, the learner on its own, replay and
weights on the head), for a few update groups: every version the learner publishes crosses nodes through the
object store and the robot acts with it.

    python benchmarks/vla_actor.py [--hidden 7168] [--groups 4] [--store-gb 2] [--use-gpu]

The actor is the project's flow actor (``Policy`` through the same seam a user's VLA comes in by, the SFT start a
saved checkpoint) with ``--hidden`` wide residual blocks: 7168 gives 104M parameters, the size of a VLA's action
expert (pi0.5's is a few hundred million). The start is untrained: the system, not learning, is measured. Prints
the trainable parameters, the learner's time per group and per publication (its MLflow metrics ``time/group_s``,
``time/publish_s``), the robot's weight-sync latency (``sync/latency_s``), the versions it acted with and where
each role ran (``placement.json``). ``--use-gpu``: the learner node holds the machine's GPU and the learner runs
on it (``rapolicy train --use-gpu``; benchmarks/gpu_smoke.sh).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def vla_start(directory: Path, hidden: int, task: str) -> tuple[Path, int]:
    """An untrained debug-state policy whose actor has ``hidden``-wide blocks, saved; (path, actor parameters)."""
    from rapolicy_ray.envs import make_env
    from rapolicy_ray.policy.config import preset
    from rapolicy_ray.policy.policy import Policy

    env = make_env(task, render=False)
    cfg = preset("debug-state").policy
    cfg = dataclasses.replace(cfg, actor=dataclasses.replace(cfg.actor, hidden=hidden))
    policy = Policy.build(task, env.task.chunk_len, cfg, state_dim=env.task.state_dim)
    return policy.save(directory / "sft"), sum(p.numel() for p in policy.actor.parameters())


def metric(db: Path, name: str) -> list[float]:
    import mlflow

    mlflow.set_tracking_uri(f"sqlite:///{db}")
    run = mlflow.search_runs(experiment_names=["vla-actor"], output_format="list")[0]
    return [m.value for m in mlflow.tracking.MlflowClient().get_metric_history(run.info.run_id, name)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hidden", type=int, default=7168)
    ap.add_argument("--groups", type=int, default=4)
    ap.add_argument("--store-gb", type=float, default=2.0, help="object store per node (two versions and room)")
    ap.add_argument("--task", default="pick-banana")
    ap.add_argument("--use-gpu", action="store_true", help="the learner on the machine's GPU")
    args = ap.parse_args()
    os.environ["RAPOLICY_TEST_STORE_BYTES"] = str(int(args.store_gb * 2**30))
    os.environ["RAPOLICY_TEST_LEARNER_GPUS"] = "1" if args.use_gpu else "0"
    from tests.multinode import start_cluster

    work = Path(tempfile.mkdtemp(prefix="vla-actor-"))
    start, params = vla_start(work, args.hidden, args.task)
    print(f"actor: {params / 1e6:.1f}M trainable parameters ({params * 4 / 2**20:.0f} MiB fp32), start {start}")
    cluster = start_cluster(("robot", "learner"))
    try:
        t0 = time.time()
        cmd = [sys.executable, "-m", "rapolicy_ray.cli", "train", "--task", args.task, "--preset", "debug",
               "--groups", str(args.groups), "--budget-minutes", "60", "--sft-checkpoint", str(start),
               "--run-dir", str(work / "run"), "--mlflow-uri", f"sqlite:///{work}/m.db", "--experiment", "vla-actor",
               "--rollout-resources", "sim=1", "--learner-resources", "learner=1",
               "--env", "tests.user_parts:make_short_robot", "--set", "periodic_eval.every_robot_minutes=none",
               *(["--use-gpu"] if args.use_gpu else [])]
        done = subprocess.run(cmd, env=cluster.env(), capture_output=True, text=True)
        wall = time.time() - t0
    finally:
        cluster.stop()
    if done.returncode != 0:
        sys.exit(f"the run failed ({done.returncode}): {done.stderr[-3000:]}")
    summary = json.loads((work / "run" / "summary.json").read_text())
    where = json.loads((work / "run" / "placement.json").read_text())
    group_s, publish_s = metric(work / "m.db", "time/group_s"), metric(work / "m.db", "time/publish_s")
    sync = metric(work / "m.db", "sync/latency_s")
    nodes = {v: k for k, v in cluster.nodes.items()}
    device = re.search(r"learner started on (\S+)", done.stdout + done.stderr)
    print("| actor parameters | groups | learner s/group (median) | publish s (median, max) | robot sync s (mean) "
          "| versions used | roles | learner device | wall s |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    med = (lambda xs: sorted(xs)[len(xs) // 2] if xs else float("nan"))
    roles = ", ".join(f"{r} {'+'.join(nodes.get(n, n[:8]) for n in ns)}" for r, ns in where["roles"].items())
    print(f"| {params / 1e6:.1f}M | {summary['groups']} | {med(group_s):.1f} | {med(publish_s):.2f}, "
          f"{max(publish_s, default=float('nan')):.2f} | {sum(sync) / len(sync) if sync else float('nan'):.2f} | "
          f"{sorted(set(summary['policy_versions_used']))} | {roles} | {device[1] if device else '?'} | {wall:.0f} |")


if __name__ == "__main__":
    main()
