"""Issue 42's actor reset (beyond the paper; docs/DEPARTURES.md, variant ``actor-reset``): at one update group of
the run the online actor is replaced by a fresh one trained on the demo buffer by the SFT recipe (flow matching,
AdamW, a cosine rate from 1e-3), its input statistics fit on those rows; online learning then goes on from it.

Why: offline, a fresh actor trained on a run's demo rows ends at 45-48 of 50 where the SFT start fine-tuned on
the same rows ends at 36-44 and the run itself near 40 (docs/RESULTS.md §3.1): the start, not the data, holds the
online actor. Resetting a network that has fit early data is the primacy-bias remedy of Nikishin et al. (2022).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch

from ..method.flow_matching import flow_matching_loss
from .collective import allreduce_mean_, to_torch

#: The SFT recipe of the offline probe that measured the gap (benchmarks/learning/retrain_probe.py).
RESET_LR = 1e-3
RESET_WEIGHT_DECAY = 1e-4
#: Global batch of a reset step (split across the learner workers), and the chunk of steps sampled at once.
RESET_BATCH = 128
RESET_CHUNK = 100


@torch.no_grad()
def fresh_weights(actor: torch.nn.Module, seed: int) -> None:
    """Every parameter of ``actor`` drawn anew in place, as a new actor of its architecture starts (each module's
    own initialisation), from ``seed``: every learner worker draws the same, and no other random stream moves."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for module in actor.modules():
            if module is not actor and hasattr(module, "reset_parameters"):
                module.reset_parameters()


def fresh_actor(learner, first: dict[str, np.ndarray], seed: int) -> None:
    """The statistics of ``first``'s rows into every model (the critic's function unchanged), then the actor's
    weights drawn anew: a fresh actor in those statistics' space, as the offline probe's (built, then fit). In the
    other order the fresh input layer is rescaled by the new over the old statistics (one input 11x on a run's
    demo rows against the SFT start's: notebook session 30)."""
    learner.restandardise(first)
    fresh_weights(learner.actor, seed)


def chunk_sizes(steps: int) -> list[int]:
    """The reset's steps in the chunks the replay samples at once."""
    return [min(RESET_CHUNK, steps - k) for k in range(0, steps, RESET_CHUNK)]


def retrain_actor(learner, chunks: Iterable[dict[str, np.ndarray]], steps: int, seed: int) -> dict[str, float]:
    """Replace ``learner``'s actor by a fresh one trained for ``steps`` flow-matching steps on ``chunks`` (batches of
    demo-buffer rows shaped (k, batch, ...), ``steps`` of them in all); the actor's optimiser starts over. The input
    statistics are the first chunk's rows' (pooled over the workers), the critic's too, its function unchanged."""
    opt = torch.optim.AdamW(learner.actor_params, lr=RESET_LR, weight_decay=RESET_WEIGHT_DECAY)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, steps))
    losses: list[float] = []
    learner.actor.train()
    for i, chunk in enumerate(chunks):
        if i == 0:  # the statistics of these rows (notebook §8: of the 10 demos, a fresh actor learned far less)
            fresh_actor(learner, chunk, seed)
        for k in range(len(chunk["actions"])):
            b = learner.prepare(to_torch({key: v[k] for key, v in chunk.items()}, learner.device))
            ones = torch.ones(len(b["actions"]), device=learner.device)
            loss = flow_matching_loss(learner.actor, b["features"], b["proprio"], b["actions"], learner.generator,
                                      weights=ones, mask=b.get("valid"))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            allreduce_mean_(learner.actor_params)
            opt.step()
            sched.step()
            losses.append(float(loss.detach()))
    learner.actor.eval()
    learner.opt_actor = torch.optim.Adam(learner.actor_params, lr=learner.config.actor_lr or learner.config.lr,
                                         fused=True)
    if learner.average is not None:  # no weights of the replaced actor in the published average
        learner.average.reset(learner.actor)
    learner.policy_updated()
    return {"actor/reset_steps": float(len(losses)), "actor/reset_loss_first": float(np.mean(losses[:50])),
            "actor/reset_loss_last": float(np.mean(losses[-50:]))}
