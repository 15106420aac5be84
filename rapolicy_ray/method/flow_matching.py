"""Flow matching on the actor: the SFT loss, and its advantage-weighted form (ALOE, SPEC §5).

Here rather than beside the model: the model (``policy.actor``) knows how to
predict a chunk on a flow path, the method decides what that prediction is fit to.
"""

from __future__ import annotations

import torch

from ..policy.actor import FlowActor, flow_matching_prediction
from .losses import flow_matching_actor_loss


def flow_matching_loss(actor: FlowActor, features, proprio, actions, generator: torch.Generator | None = None,
                       grid_fraction: float = 0.5, weights: torch.Tensor | None = None,
                       steps: int | None = None, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Conditional flow matching (Lipman et al. 2023) for SFT; with ``weights``, advantage-weighted (ALOE).

    With v = (a_hat - x_tau) / (1 - tau) the flow-matching residual
    v - (a - z) equals (a_hat - a) / (1 - tau); this is that loss weighted by
    (1 - tau)^2, i.e. E || a_hat(x_tau, tau) - a ||^2, which stays bounded as
    tau -> 1 (``flow_path`` draws z and tau). ``steps`` is the K of the tau
    grid (None: the actor's own). ``weights`` (B,), detached, weigh each
    chunk's error: ``losses.flow_matching_actor_loss``; None is the plain SFT loss. ``mask`` (B, H):
    the steps that ran (weighted loss only).
    """
    a_hat = flow_matching_prediction(actor, features, proprio, actions, generator, grid_fraction, steps)
    if weights is None:
        return ((a_hat - actions) ** 2).mean()
    return flow_matching_actor_loss(weights, a_hat, actions, mask)
