"""ALOE-style actor objective (SPEC §5 "flow-matching-actor"): advantage-weighted flow matching with FRESH
noise (z, tau drawn here), instead of the stored-latent likelihood."""

from __future__ import annotations

import torch

from ..method.flow_matching import flow_matching_loss
from .base import Batch, Models
from .weighted import Weighted, weights_and_instruments


class FlowMatching(Weighted):
    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        w, metrics = weights_and_instruments(m, b)
        loss = flow_matching_loss(m.actor, b["features"], b["proprio"], b["actions"], m.generator, weights=w,
                                  steps=m.flow_steps, mask=b.get("valid"))
        return loss, metrics
