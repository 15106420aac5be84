"""HG-DAgger's actor objective (SPEC §5 "hg-dagger"): no reward, no critic; flow-matching behaviour cloning
on the demo buffer's rows (interventions and demos) of each batch."""

from __future__ import annotations

import torch

from ..method.losses import bc_loss
from ..policy.actor import flow_matching_prediction
from .base import Batch, Models


class BehaviourCloning:
    trains_critic = False
    no_critic_reason = "behaviour cloning trains no critic"

    def usable_rows(self, b: Batch) -> float | None:
        if "is_demo" not in b:
            raise KeyError("actor objective 'bc' needs batches with 'is_demo' (ReplayBuffer.sample)")
        return float(b["is_demo"].sum())

    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        a = b["actions"]
        a_hat = flow_matching_prediction(m.actor, b["features"], b["proprio"], a, m.generator, steps=m.flow_steps)
        return bc_loss(a_hat, a, b["is_demo"], b.get("valid")), {"actor/demo_fraction": float(b["is_demo"].mean())}
