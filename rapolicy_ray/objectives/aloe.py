"""ALOE's actor objective (Yang et al. 2026; docs/BASELINES.md "aloe"): advantage-weighted flow matching whose
advantage is taken against the CURRENT policy, as evaluated off-policy by the critic.

RAPolicy's A = Q'(s, a^b) - V(s) compares the recorded chunk with the behaviour's expectile value; ALOE
evaluates the current policy (its critic bootstraps from the policy's chunk at s_{t+1}, the
"predicted-action" target) and improves it by advantage-weighted maximum likelihood, so here
A = Q'_lower(s, a^b) - V^pi(s), with V^pi(s) = mean over M fresh z of Q'_lower(s, clip(F(s, z))) (eq. 6's
weights otherwise, the flow-matching loss of ``flow_matching.py`` on fresh noise).
"""

from __future__ import annotations

import torch

from ..method.flow_matching import flow_matching_loss
from .base import Batch, Models
from .weighted import Weighted, weights_and_instruments

#: Fresh latents per state in V^pi(s): the paper does not say; 4 keeps the cost of an actor step near
#: the predicted-action target's, and the mean of 4 chunks' Q is a steadier baseline than one.
POLICY_SAMPLES = 4


@torch.no_grad()
def policy_value(m: Models, features: torch.Tensor, proprio: torch.Tensor, samples: int = POLICY_SAMPLES
                 ) -> torch.Tensor:
    """V^pi(s) (B,): the target critic's lower estimate of the current actor's chunks, averaged over z."""
    b = features.shape[0]
    shape = (samples * b, m.actor.chunk_len, m.actor.action_dim)
    z = torch.randn(shape, generator=m.generator).to(m.device)
    f, p = features.repeat(samples, 1), proprio.repeat(samples, 1)
    chunks = m.actor.sample(f, p, z, m.flow_steps).clamp(-1.0, 1.0)  # what the rollout executes, noise-free
    return m.target.q_lower(f, p, chunks).view(samples, b).mean(0)


class PolicyAdvantageFlowMatching(Weighted):
    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        v_pi = policy_value(m, b["features"], b["proprio"])
        w, metrics = weights_and_instruments(m, b, baseline=v_pi)
        loss = flow_matching_loss(m.actor, b["features"], b["proprio"], b["actions"], m.generator, weights=w,
                                  steps=m.flow_steps, mask=b.get("valid"))
        return loss, {**metrics, "critic/policy_value_mean": float(v_pi.mean())}
