"""Is it the data or the online optimisation? Retrain a fresh actor offline on a finished run's replay.

Takes the replay of a finished online run, picks a set of rows (the demo buffer: intervention chunks and
the 20 fastest successes; or every chunk of every successful episode; or all rows), trains a fresh actor
of the SFT start's architecture on those chunks by flow matching with the SFT recipe (cosine schedule),
and evaluates it on the project's unseen seeds. If a fresh actor trained on the same data scores far above
the online run's final policy, the online optimisation, not the data, is what holds learning back.

    python benchmarks/learning/retrain_probe.py RUN_DIR SFT_POLICY_DIR [--rows demo|success|autonomous|all|operator]
        [--steps 1500] [--trials 50] [--from-sft] [--before-version N] [--with-demos] [--record FILE]

Issue 42's measuring stick for the extraction gap: the online final against this probe's fresh actor on the same
run's demo rows (docs/RESULTS.md §3.1 renders the records ``--record`` writes).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from rapolicy_ray.method.flow_matching import flow_matching_loss
from rapolicy_ray.method.losses import Behaviour
from rapolicy_ray.policy.config import SFTConfig
from rapolicy_ray.workflows.evaluate import evaluate
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.workflows.offline import initial_episodes
from rapolicy_ray.workflows.sft import ChunkDataset, train_sft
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
    if rows == "autonomous":  # every chunk of every success without a take-over: filtered self-imitation
        taken = np.isin(cols["episode_id"], cols["episode_id"][cols["intervened"].any(axis=1)])
        return np.flatnonzero(cols["success"].astype(bool) & ~taken) + buf.store.base
    if rows == "all":
        return np.arange(buf.store.base, buf.store.base + n)
    raise ValueError(f"--rows must be demo, success, autonomous, operator or all, got {rows!r}")


def dataset(buf: ReplayBuffer, rows: np.ndarray) -> ChunkDataset:
    c = buf.store.take(rows)
    return ChunkDataset(c["features"].astype(np.float32), c["proprio"].astype(np.float32),
                        c["actions"].astype(np.float32))


def fine_tune(policy: Policy, data: ChunkDataset, steps: int, batch: int, lr: float, cosine: bool,
              seed: int = 0) -> None:
    """Flow matching with Adam on the start's input statistics; constant rate (the online learner's) or cosine."""
    gen = torch.Generator().manual_seed(seed)
    feats, prop, acts = (torch.from_numpy(x) for x in (data.features, data.proprio, data.actions))
    opt = torch.optim.Adam(policy.actor.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps) if cosine else None
    policy.actor.train()
    for _ in range(steps):
        idx = torch.randint(0, len(data), (batch,), generator=gen)
        loss = flow_matching_loss(policy.actor, feats[idx], prop[idx], acts[idx], generator=gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
    policy.actor.eval()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("sft_policy")
    ap.add_argument("--rows", default="demo")
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--from-sft", action="store_true", help="fine-tune the SFT start instead of a fresh actor")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--constant", action="store_true", help="with --from-sft: a constant rate (the online learner's)")
    ap.add_argument("--restandardise", action="store_true",
                    help="with --from-sft: refit the input statistics on these rows, the function unchanged")
    ap.add_argument("--seed", type=int, default=0, help="initialisation, batches and flow noise")
    ap.add_argument("--floor", type=float, default=0.0, help="with --sft-stats: a larger std floor")
    ap.add_argument("--record", help="also write the result (JSON) to this file")
    ap.add_argument("--fastest-autonomous", action="store_true",
                    help="the demo rows' fastest successes from the episodes without a take-over only (the rule "
                    "of a run that had it, always)")
    ap.add_argument("--with-demos", action="store_true",
                    help="add the SFT start's demonstrations to the replay first, as a run with offline_demos holds them")
    ap.add_argument("--before-version", type=int,
                    help="only the episodes older policies than update group N recorded (the buffer N groups in)")
    ap.add_argument("--sft-stats", action="store_true",
                    help="a fresh actor on the SFT start's input statistics (not refit on these rows)")
    args = ap.parse_args()
    sft = Policy.load(args.sft_policy)
    policy = sft if args.from_sft else Policy.build(sft.task, sft.chunk_len, sft.config, state_dim=sft.state_dim, seed=1 + args.seed)
    run_cfg = Path(args.run_dir) / "train_config.json"  # the run's own demo-buffer rule, unless asked otherwise
    args.fastest_autonomous |= run_cfg.exists() and bool(json.loads(run_cfg.read_text()).get("fastest_autonomous"))
    buf = ReplayBuffer.recover(Path(args.run_dir) / "replay")
    if args.before_version is not None or args.with_demos or args.fastest_autonomous:  # in memory: never written
        buf = buf.as_of(np.iinfo(np.int64).max if args.before_version is None else args.before_version,
                        fastest_autonomous=args.fastest_autonomous or None)
    if args.with_demos:
        for ep in initial_episodes(args.sft_policy, sft, gamma_step=Behaviour().gamma_step, seed=0):
            buf.add_episode(ep)
    rows = select(buf, args.rows)
    data = dataset(buf, rows)
    if args.sft_stats:
        policy.actor.obs_mean.copy_(sft.actor.obs_mean)
        policy.actor.obs_std.copy_(sft.actor.obs_std.clamp(min=args.floor))
    if args.restandardise:  # statistics of these rows, the SFT policy's function unchanged
        obs = torch.from_numpy(np.concatenate([data.features, data.proprio], axis=1))
        policy.actor.restandardise(obs.mean(0), obs.std(0))
    if args.from_sft or args.sft_stats:  # the SFT start's input statistics, as online (never refit there)
        fine_tune(policy, data, args.steps, args.batch, args.lr, cosine=not args.constant, seed=args.seed)
    else:
        cfg = SFTConfig(steps=args.steps, batch_size=args.batch, lr=args.lr, weight_decay=1e-4, seed=args.seed)
        train_sft(policy, data, cfg, progress=False)
    res = evaluate(policy, sft.task, args.trials, progress=False)
    emit({"run": args.run_dir, "rows": args.rows, "n_rows": int(len(rows)), "from_sft": args.from_sft,
          "sft_stats": args.sft_stats, "restandardise": args.restandardise, "floor": args.floor,
          "seed": args.seed, "steps": args.steps, "lr": args.lr, "batch": args.batch, "constant": args.constant,
          "before_version": args.before_version, "with_demos": args.with_demos,
          "fastest_autonomous": args.fastest_autonomous, "success": [res.successes, res.trials]}, args.record)


def emit(result: dict, record: str | None) -> None:
    """A probe's result as one JSON line on stdout and, with ``--record FILE``, in that file (the records RESULTS reads)."""
    out = json.dumps(result)
    print(out, flush=True)
    if record:
        Path(record).parent.mkdir(parents=True, exist_ok=True)
        Path(record).write_text(out + "\n")


if __name__ == "__main__":
    main()
