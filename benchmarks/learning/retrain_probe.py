"""Is it the data or the online optimisation? Retrain a fresh actor offline on a finished run's replay.

Takes the replay of a finished online run, picks a set of rows (the demo buffer: intervention chunks and
the 20 fastest successes; or every chunk of every successful episode; or all rows), trains a fresh actor
of the SFT start's architecture on those chunks by flow matching with the SFT recipe (cosine schedule),
and evaluates it on the project's unseen seeds. If a fresh actor trained on the same data scores far above
the online run's final policy, the online optimisation, not the data, is what holds learning back.

    python benchmarks/learning/retrain_probe.py RUN_DIR SFT_POLICY_DIR [--rows demo|success|all|operator]
        [--steps 1500] [--trials 50] [--from-sft]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rapolicy_ray.policy.config import SFTConfig
from rapolicy_ray.policy.evaluate import evaluate
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.policy.sft import ChunkDataset, train_sft
from rapolicy_ray.replay.buffer import ReplayBuffer


def select(buf: ReplayBuffer, rows: str) -> np.ndarray:
    """Row indices of the replay for the named set."""
    n = buf.store.n
    cols = buf.store.take(np.arange(buf.store.base, buf.store.base + n))
    if rows == "demo":
        return buf.demo_rows()
    if rows == "operator":
        return np.flatnonzero(cols["intervened"].any(axis=1)) + buf.store.base
    if rows == "success":
        return np.flatnonzero(cols["success"]) + buf.store.base
    if rows == "all":
        return np.arange(buf.store.base, buf.store.base + n)
    raise ValueError(f"--rows must be demo, success, operator or all, got {rows!r}")


def dataset(buf: ReplayBuffer, rows: np.ndarray) -> ChunkDataset:
    c = buf.store.take(rows)
    return ChunkDataset(c["features"].astype(np.float32), c["proprio"].astype(np.float32),
                        c["actions"].astype(np.float32))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("sft_policy")
    ap.add_argument("--rows", default="demo")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--from-sft", action="store_true", help="fine-tune the SFT start instead of a fresh actor")
    args = ap.parse_args()
    sft = Policy.load(args.sft_policy)
    policy = sft if args.from_sft else Policy.build(sft.task, sft.chunk_len, sft.config, state_dim=sft.state_dim, seed=1)
    buf = ReplayBuffer.recover(Path(args.run_dir) / "replay")
    rows = select(buf, args.rows)
    data = dataset(buf, rows)
    cfg = SFTConfig(steps=args.steps, batch_size=128, lr=1e-3, weight_decay=1e-4, seed=0)
    train_sft(policy, data, cfg, progress=False)
    res = evaluate(policy, sft.task, args.trials, progress=False)
    print(json.dumps({"run": args.run_dir, "rows": args.rows, "n_rows": int(len(rows)), "from_sft": args.from_sft,
                      "steps": args.steps, "success": [res.successes, res.trials]}), flush=True)


if __name__ == "__main__":
    main()
