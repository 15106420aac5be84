"""The advantage weights w_t = exp(clip(A_t / beta, -c, c)) of eq. 6, shared by the weighted actor objectives."""

from __future__ import annotations

import torch

from ..method.instruments import critic_instruments, monte_carlo_return, summoning_gap, weight_instruments
from ..method.losses import advantage_weights, batch_standardised
from .base import Batch, Models, WithCritic

#: The replay's bookkeeping columns the instruments read; a hand-made batch without them logs none.
BOOKKEEPING = ("is_demo", "intervened", "success", "step", "length")


def weights_and_instruments(m: Models, b: Batch, baseline: torch.Tensor | None = None
                            ) -> tuple[torch.Tensor, dict[str, float]]:
    """Detached w (B,) from min_i Q'_i(s, a^b) - V(s), with the critic's and the weights' instruments.

    ``baseline`` (B,) replaces V(s) (ALOE: the current policy's value); the instruments then judge it."""
    f, p, a = b["features"], b["proprio"], b["actions"]
    with torch.no_grad():
        q_min = m.target.q_lower(f, p, a)
        v = m.critic.v(f, p) if baseline is None else baseline
        adv = q_min - v
        scaled = batch_standardised(adv) if m.losses.advantage_scale == "batch-std" else None
        if scaled is None:  # eqs. 5-6
            w = advantage_weights(q_min, v, m.losses.beta, m.losses.weight_clip)
        else:  # A's z-score over the batch, weighed as A is
            w = advantage_weights(scaled, torch.zeros_like(scaled), m.losses.beta, m.losses.weight_clip)
    metrics = {"actor/weight_mean": float(w.mean())}
    if all(k in b for k in BOOKKEEPING):
        is_demo, success = b["is_demo"].bool(), b["success"].bool()
        operator_rows = b["intervened"].bool().any(1)
        metrics.update(weight_instruments(adv, w, m.losses.beta, m.losses.weight_clip, is_demo, operator_rows,
                                          success, scaled))
        mc = monte_carlo_return(b["step"], b["length"], success, m.gamma_step)
        metrics.update(critic_instruments(v, mc, ~is_demo))
        if "summons_soon" in b:
            metrics.update(summoning_gap(adv, ~is_demo & ~operator_rows, b["summons_soon"].bool(), mc - v))
    return w, metrics


def critic_against_returns(m: Models, b: Batch) -> dict[str, float]:
    """V(s) against the Monte-Carlo return of the batch's online rows, for objectives without weights (the
    critic's divergence shows here: V far above the largest return, 10)."""
    if not all(k in b for k in BOOKKEEPING):
        return {}
    with torch.no_grad():
        v = m.critic.v(b["features"], b["proprio"])
        mc = monte_carlo_return(b["step"], b["length"], b["success"].bool(), m.gamma_step)
    return critic_instruments(v, mc, ~b["is_demo"].bool())


class Weighted(WithCritic):
    """The advantage-weighted actor objectives (eq. 6's weights): the method's and ALOE's, and the variants'."""
