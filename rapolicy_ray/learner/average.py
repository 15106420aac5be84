"""Issue 42's averaged actor (beyond the paper; docs/DEPARTURES.md, variant ``actor-average``): the policy the robot
runs and the run ends on is a Polyak average of the actor's weights, theta_bar <- (1 - rate) theta_bar + rate theta
after every actor step; the live actor goes on learning as the method's.

Why: a few runs collapse in their last robot minutes beyond the evaluations' binomial noise (periodic evaluations
of 16, 13, then 3 of 20), though across 53 runs the changes between consecutive evaluations are of that noise's
size (notebook session 30): rare last-iterate collapses of a constant-rate optimiser. Averaging weights for the
deployed policy is what diffusion-policy and LeRobot training do for the policy they evaluate.
"""

from __future__ import annotations

import copy

import torch

from ..method.losses import ema_update


class ActorAverage:
    """The average of one actor: ``model`` is the actor's architecture, never trained directly. The actor's tensors
    are listed once (its updates, restores and resets change them in place): no module walk at every actor step."""

    def __init__(self, actor: torch.nn.Module, rate: float):
        self.rate = rate
        self.model = copy.deepcopy(actor).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self._params, self._buffers = list(self.model.parameters()), list(self.model.buffers())
        self._source_params, self._source_buffers = list(actor.parameters()), list(actor.buffers())

    @torch.no_grad()
    def update(self) -> None:
        """One step toward the actor's weights; its buffers (the input statistics) are copied as they are."""
        ema_update(self._params, self._source_params, self.rate)
        for mine, theirs in zip(self._buffers, self._source_buffers):
            mine.copy_(theirs)

    @torch.no_grad()
    def reset(self, actor: torch.nn.Module) -> None:
        """The average becomes ``actor`` (the start, a fresh actor after a reset): no older weights in it."""
        self.model.load_state_dict(actor.state_dict())
