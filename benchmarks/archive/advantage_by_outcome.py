"""What the critic's advantages reward, read from a finished run (the notebook §6).

    python benchmarks/learning/advantage_by_outcome.py RUN_DIR [--retrain STEPS [--hidden H]]

Loads the run's last learner checkpoint (critic and EMA target) and its Arrow
replay, takes the policy's own chunks (no operator step, not terminal) of the
last third of the episodes, and prints the mean advantage A = min Q'(s, a) -
V(s) and weight w (the run's beta and clip) by what came next: the operator
took over in the next chunk, or not. If a chunk that summons the operator gets
as much weight as one the policy carries on from itself, the weights cannot
teach the policy to need the operator less.

``--retrain STEPS``: first train a fresh critic (``--hidden``: wider) for STEPS
updates on the run's whole replay (50:50 batches as the learner draws them) and
ask it instead: if the chunks still cannot be told apart, the data lacks the
signal, not the critic's training.
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.policy.critic import CriticConfig
from rapolicy_ray.learner.learner import Learner, to_torch
from rapolicy_ray.method.losses import advantage_weights
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.experiment.resume import read_run_record


def run_learner(run: Path, retrain: int = 0, hidden: int | None = None) -> tuple[Learner, ReplayBuffer]:
    record = read_run_record(run)
    lcfg = record.config.learner
    if hidden:
        lcfg = dataclasses.replace(lcfg, critic=CriticConfig(hidden=hidden, chunk_hidden=hidden // 2))
    policy = Policy.load(record.sft_checkpoint)
    learner = Learner(policy.actor, policy.feature_dim, PROPRIO_DIM, lcfg)
    buf = ReplayBuffer.recover(run / "replay")
    if not retrain:
        ckpt = sorted((run / "ray_results" / "learner").glob("checkpoint_*/learner.pt"))[-1]
        learner.load_state_dict(torch.load(ckpt, weights_only=True, map_location="cpu"))
        return learner, buf
    buf.begin_group()
    for _ in range(max(1, retrain // 100)):
        batches = buf.sample(100, lcfg.batch_size)
        for i in range(100):
            learner.critic_step(learner.prepare(to_torch({k: v[i] for k, v in batches.items()})))
    return learner, buf


def by_outcome(learner: Learner, buf: ReplayBuffer) -> dict:
    n = buf.store.n
    cols = {k: v[:n] for k, v in buf.store.cols.items()}
    ep, step, inter = cols["episode_id"], cols["step"], cols["intervened"].any(1)
    order = np.lexsort((step, ep))
    nxt_inter = np.zeros(n, bool)
    same = ep[order][1:] == ep[order][:-1]
    nxt_inter[order[:-1][same]] = inter[order][1:][same]
    episodes = np.unique(ep)
    own = ~inter & np.isin(ep, episodes[-len(episodes) // 3:]) & ~cols["done"]
    rows = np.flatnonzero(own)
    b = learner.prepare(to_torch({k: v[rows] for k, v in cols.items()}))
    with torch.no_grad():
        q, v = learner.target.q_lower(b["features"], b["proprio"], b["actions"]), learner.critic.v(b["features"], b["proprio"])
    lc = learner.config.losses
    adv, w = (q - v).numpy(), advantage_weights(q, v, lc.beta, lc.weight_clip).numpy()
    summon = nxt_inter[rows]
    out = {"own rows": len(rows), "next chunk taken over": f"{summon.mean():.0%}"}
    for name, m in (("A | next taken over", summon), ("A | policy carries on", ~summon)):
        # exp(A / beta) averages to exp(mean / beta + var / (2 beta^2)): the spread of A weighs as much as its mean.
        out[name] = (f"{adv[m].mean():+.3f}, std {adv[m].std():.3f} (w mean {w[m].mean():.2f}, "
                     f"median {np.median(w[m]):.2f}, n {m.sum()})")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="+")
    ap.add_argument("--retrain", type=int, default=0, help="critic updates of a fresh critic on the replay first")
    ap.add_argument("--hidden", type=int, default=None, help="width of the retrained critic")
    args = ap.parse_args()
    torch.set_num_threads(1)
    for run in args.run_dirs:
        print(run, f"(retrained {args.retrain} steps, hidden {args.hidden})" if args.retrain else "")
        for k, v in by_outcome(*run_learner(Path(run), args.retrain, args.hidden)).items():
            print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
