"""The cost of a run root on an object store against the local disk, side by side (issue 19).

    python benchmarks/storage_cost.py [--rounds 7] [--preset state|default] [--endpoint URL]

Two writes a run makes while it learns, each timed on the local disk and through the store in turn
(alternating, so that the machine's noise falls on both alike):

* sealing a replay shard: ``shard_rows`` transitions of the preset's shapes written (and fsynced) as one
  Arrow file, then, on the store's root, written through to the store (``ReplayBuffer._seal``);
* the learner's checkpoint: the state the train loop saves (models, optimisers, counters) with
  ``torch.save`` into a folder, then, on the store's root, copied there as Ray Train persists it
  (``pyarrow.fs.copy_files`` to ``storage_path``).

Without ``--endpoint`` the store is moto's S3 server started here on 127.0.0.1 (the tests' server): its
figures are the S3 protocol's and the client's cost on this machine, not a region's network latency, which
adds per request (a shard is one PUT, a checkpoint one PUT per file). Printed: median seconds per write and
the ratio store / local.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def episodes(dims, rows: int, length: int, rng):
    """Synthetic finished episodes of the preset's shapes, ``rows`` transitions in all."""
    from rapolicy_ray.replay.schema import Episode

    f, p, h, a = dims.feature_dim, dims.proprio_dim, dims.chunk_len, dims.action_dim
    out = []
    for k in range(rows // length):
        feats = rng.standard_normal((length, f)).astype(np.float16)
        out.append(Episode(features=feats, proprio=rng.standard_normal((length, p)).astype(np.float32),
                           actions=rng.uniform(-1, 1, (length, h, a)).astype(np.float32),
                           latents=rng.standard_normal((length, h, a)).astype(np.float32),
                           chunk_return=np.zeros(length, np.float32), done=np.zeros(length, bool),
                           next_features=feats.copy(), next_proprio=np.zeros((length, p), np.float32),
                           intervened=np.zeros((length, h), bool), policy_version=np.full(length, 1),
                           step=np.arange(length, dtype=np.int32), success=k % 2 == 0, length=length * h, seed=k))
    return out


def seal_once(dims, eps, shard_rows: int, mirror) -> float:
    from rapolicy_ray.replay.buffer import ReplayBuffer

    with tempfile.TemporaryDirectory() as d:
        buf = ReplayBuffer(dims, Path(d) / "replay", shard_rows=10 ** 9, mirror=mirror)
        for ep in eps:
            buf.add_episode(ep)
        buf.shard_rows = shard_rows
        t0 = time.perf_counter()
        buf.seal()
        return time.perf_counter() - t0


def checkpoint_once(state: dict, root) -> float:
    import pyarrow.fs as pafs
    import torch

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        torch.save(state, Path(d) / "learner.pt")
        if root is not None:
            dest = f"{root.path}/ray_results/bench/checkpoint_{time.time_ns()}"
            pafs.copy_files(d, dest, source_filesystem=pafs.LocalFileSystem(), destination_filesystem=root.fs)
        return time.perf_counter() - t0


def learner_state(preset: str):
    """The preset's real Learner on plug-charger: (config, replay shapes, the state its checkpoint holds)."""
    from rapolicy_ray.config.builder import Builder
    from rapolicy_ray.config.train_config import train_preset
    from rapolicy_ray.envs import PROPRIO_DIM, TASKS
    from rapolicy_ray.policy.policy import Policy
    from rapolicy_ray.replay.schema import Dims

    cfg = train_preset(preset).replace(task="plug-charger")
    probe = TASKS["plug-charger"]()
    policy = Policy.build("plug-charger", probe.chunk_len, cfg.start_preset().policy, state_dim=probe.state_dim)
    learner = Builder(cfg).learner(policy)
    dims = Dims(policy.feature_dim, PROPRIO_DIM, policy.chunk_len, policy.action_dim)
    return cfg, dims, {**learner.state_dict(), "mlflow_run_id": "bench"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--preset", default="state")
    ap.add_argument("--endpoint", default=None, help="an S3 endpoint to use instead of a local moto server")
    ap.add_argument("--bucket", default="rapolicy-bench")
    args = ap.parse_args()
    server = None
    if args.endpoint is None:
        from tests.s3 import start_s3_server

        server = start_s3_server()
        server.bucket(args.bucket)
    else:
        os.environ["AWS_ENDPOINT_URL"] = args.endpoint
    from rapolicy_ray.core.storage import RunRoot

    root = RunRoot.of(f"s3://{args.bucket}/bench-{int(time.time())}")
    root.check()
    cfg, dims, state = learner_state(args.preset)
    eps = episodes(dims, cfg.shard_rows, 40, np.random.default_rng(0))
    times = {k: [] for k in ("seal local", "seal store", "ckpt local", "ckpt store")}
    for _ in range(args.rounds):
        times["seal local"].append(seal_once(dims, eps, cfg.shard_rows, None))
        times["seal store"].append(seal_once(dims, eps, cfg.shard_rows, root.mirror("replay")))
        times["ckpt local"].append(checkpoint_once(state, None))
        times["ckpt store"].append(checkpoint_once(state, root))
    med = {k: statistics.median(v) for k, v in times.items()}
    shard_mb = sum(ep.features.nbytes + ep.proprio.nbytes + ep.actions.nbytes + ep.latents.nbytes for ep in eps) / 1e6
    print(f"preset {args.preset}: a shard of {cfg.shard_rows} rows (~{shard_mb:.1f} MB of arrays), "
          f"a learner checkpoint; {args.rounds} rounds, median seconds")
    print("| write | local disk | store | store / local |")
    print("| --- | --- | --- | --- |")
    for what in ("seal", "ckpt"):
        local, store = med[f"{what} local"], med[f"{what} store"]
        name = {"seal": "seal a replay shard", "ckpt": "learner checkpoint"}[what]
        print(f"| {name} | {local:.4f} | {store:.4f} | {store / local:.1f}x |")
    if server is not None:
        server.stop()


if __name__ == "__main__":
    main()
