"""HIL-SERL's actor objective (Luo et al. 2024; docs/BASELINES.md "hil-serl"): soft actor-critic on a
tanh-Gaussian policy (``policy.gaussian.GaussianActor``), with the SAC temperature learned beside it.

The critic's target is the "predicted-action" one (min_i Q'_i(s', a'), a' ~ pi(.|s') from the policy of the
last update, no entropy in the backup: HIL-SERL's ``backup_entropy=False``); the actor maximises the
ensemble's mean Q at its own reparameterised action, minus alpha log pi.
"""

from __future__ import annotations

from contextlib import contextmanager

import torch

from ..method.losses import sac_actor_loss, sac_temperature_loss
from .base import Batch, Models, WithCritic
from .weighted import critic_against_returns


@contextmanager
def frozen(module: torch.nn.Module):
    """``module``'s parameters take no gradient inside (the actor's gradient flows through Q to a only)."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield module
    finally:
        for p in params:
            p.requires_grad_(True)


class SoftActorCritic(WithCritic):
    #: The actor this objective trains (``ActorConfig.kind``): the Learner and the run's start refuse another.
    actor_kind = "gaussian"

    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        f, p = b["features"], b["proprio"]
        z = torch.randn(b["actions"].shape, generator=m.generator, dtype=b["actions"].dtype).to(m.device)
        a, log_p = m.actor.sample_with_log_prob(f, p, z)
        with frozen(m.critic):
            q = torch.stack(m.critic.q(f, p, a)).mean(0)
        log_alpha = m.actor.log_alpha
        target_entropy = -0.5 * a[0].numel()  # HIL-SERL: minus half the action dimension
        loss = sac_actor_loss(log_alpha.exp(), log_p, q) + sac_temperature_loss(log_alpha, log_p, target_entropy)
        return loss, {"actor/alpha": float(log_alpha.detach().exp()), "actor/entropy": float(-log_p.detach().mean()),
                      "actor/q_policy": float(q.detach().mean()), **critic_against_returns(m, b)}
