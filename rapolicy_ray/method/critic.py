"""The chunk-level critic (SPEC §3): shared state backbone, GRU over the chunk, V head, twin Q heads.

Targets V' and Q' are an EMA copy of the whole critic (backbone included),
updated after every critic step by ``losses.ema_update``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from ..policy.actor import refit_input_layer, standardise


@dataclass(frozen=True)
class CriticConfig:
    """Sizes of the critic."""

    #: Width of the state backbone and the heads.
    hidden: int = 256
    #: Hidden size of the GRU over the action chunk.
    chunk_hidden: int = 128


def mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.LayerNorm(h), nn.SiLU(), nn.Linear(h, h), nn.SiLU(), nn.Linear(h, o))


class Critic(nn.Module):
    def __init__(self, feature_dim: int, proprio_dim: int, action_dim: int, config: CriticConfig):
        super().__init__()
        h = config.hidden
        # Input standardisation (the actor's statistics, copied in by the Learner).
        self.register_buffer("obs_mean", torch.zeros(feature_dim + proprio_dim))
        self.register_buffer("obs_std", torch.ones(feature_dim + proprio_dim))
        self.input_clip = float("inf")
        self.backbone = nn.Sequential(nn.Linear(feature_dim + proprio_dim, h),
                                      nn.LayerNorm(h), nn.SiLU(), nn.Linear(h, h), nn.SiLU())
        self.chunk = nn.GRU(action_dim, config.chunk_hidden, batch_first=True)
        self.v_head = mlp(h, h, 1)
        self.q1 = mlp(h + config.chunk_hidden, h, 1)
        self.q2 = mlp(h + config.chunk_hidden, h, 1)

    def state(self, features: torch.Tensor, proprio: torch.Tensor) -> torch.Tensor:
        return self.backbone(standardise(torch.cat([features, proprio], dim=1), self.obs_mean, self.obs_std,
                                         self.input_clip))

    def restandardise(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """New input statistics (already floored), V and Q unchanged inside the clip (``refit_input_layer``)."""
        refit_input_layer(self.backbone[0], self.obs_mean, self.obs_std, mean, std)

    def copy_normalization(self, actor) -> None:
        """The actor's input standardisation (statistics of the SFT data, and its clip)."""
        self.obs_mean.copy_(actor.obs_mean)
        self.obs_std.copy_(actor.obs_std)
        self.input_clip = actor.config.input_clip

    def v(self, features, proprio) -> torch.Tensor:
        """V(s): (B,)."""
        return self.v_head(self.state(features, proprio)).squeeze(1)

    def q(self, features, proprio, chunk) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_1(s, a), Q_2(s, a) for chunks (B, H, A): two (B,) tensors."""
        _, h = self.chunk(chunk)
        x = torch.cat([self.state(features, proprio), h[-1]], dim=1)
        return self.q1(x).squeeze(1), self.q2(x).squeeze(1)

    def q_min(self, features, proprio, chunk) -> torch.Tensor:
        q1, q2 = self.q(features, proprio, chunk)
        return torch.minimum(q1, q2)

    def v_parameters(self):
        return self.v_head.parameters()

    def q_parameters(self):
        return [*self.chunk.parameters(), *self.q1.parameters(), *self.q2.parameters()]


def make_target(critic: Critic) -> Critic:
    """The EMA target copy: never takes gradients."""
    target = copy.deepcopy(critic)
    for p in target.parameters():
        p.requires_grad_(False)
    return target
