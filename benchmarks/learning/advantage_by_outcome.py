"""What the critic's advantages reward, read from a finished run (docs/RESULTS.md §6).

    python benchmarks/learning/advantage_by_outcome.py RUN_DIR [RUN_DIR ...]

Loads the run's last learner checkpoint (critic and EMA target) and its Arrow
replay, takes the policy's own chunks (no operator step) of the last third of
the episodes, and prints the mean advantage A = min Q'(s, a) - V(s) and weight
w (the run's beta and clip) by what came next: the operator took over in the
next chunk, or not. If a chunk that summons the operator gets as much weight
as one the policy carries on from itself, the weights cannot teach the policy
to need the operator less.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.learner.learner import Learner, to_torch
from rapolicy_ray.losses import advantage_weights
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.resume import read_run_record


def analyse(run: Path) -> dict:
    record = read_run_record(run)
    cfg = record.config
    policy = Policy.load(record.sft_checkpoint)
    learner = Learner(policy.actor, policy.feature_dim, PROPRIO_DIM, cfg.learner)
    ckpt = sorted((run / "ray_results" / "learner").glob("checkpoint_*/learner.pt"))[-1]
    learner.load_state_dict(torch.load(ckpt, weights_only=True, map_location="cpu"))
    buf = ReplayBuffer.recover(run / "replay")
    n = buf.store.n
    cols = {k: v[:n] for k, v in buf.store.cols.items()}
    ep, step, inter = cols["episode_id"], cols["step"], cols["intervened"].any(1)
    order = np.lexsort((step, ep))
    nxt_inter = np.zeros(n, bool)
    same = ep[order][1:] == ep[order][:-1]
    nxt_inter[order[:-1][same]] = inter[order][1:][same]
    last_eps = np.unique(ep)[-len(np.unique(ep)) // 3:]
    own = ~inter & np.isin(ep, last_eps) & ~cols["done"]
    rows = np.flatnonzero(own)
    b = learner.prepare(to_torch({k: v[rows] for k, v in cols.items()}))
    with torch.no_grad():
        q, v = learner.target.q_min(b["features"], b["proprio"], b["actions"]), learner.critic.v(b["features"], b["proprio"])
    lc = cfg.learner.losses
    adv = (q - v).numpy()
    w = advantage_weights(q, v, lc.beta, lc.weight_clip).numpy()
    summon = nxt_inter[rows]
    out = {"own rows": len(rows), "next chunk taken over": f"{summon.mean():.0%}"}
    for name, m in (("A | next taken over", summon), ("A | policy carries on", ~summon)):
        out[name] = f"{adv[m].mean():+.3f} (w {w[m].mean():.2f}, n {m.sum()})"
    return out


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(arg)
        for k, v in analyse(Path(arg)).items():
            print(f"  {k}: {v}")
