"""The chunk-level critic (SPEC §3): shared state backbone, GRU over the chunk, V head, an ensemble of Q heads.

The method has two Q heads and reads their minimum (eqs. 3, 5); ALOE's conservative ensemble (docs/BASELINES.md)
has K heads and reads mean - k std, which for two heads is the minimum again (mean - |q1 - q2| / 2).

Targets V' and Q' are an EMA copy of the whole critic (backbone included),
updated after every critic step by ``losses.ema_update``. A model beside the actor (``policy/``): EXPO-FT's
policy acts through a copy of it (``expo.py``).
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from .actor import refit_input_layer, standardise
from .config import AGGREGATES, CriticConfig

__all__ = ["AGGREGATES", "Critic", "CriticConfig", "make_target"]

def hidden(i: int, h: int, every: bool) -> list[nn.Module]:
    """Two hidden layers, LayerNorm after the first (the method's) or after both (``every``)."""
    second = [nn.Linear(h, h), nn.LayerNorm(h)] if every else [nn.Linear(h, h)]
    return [nn.Linear(i, h), nn.LayerNorm(h), nn.SiLU(), *second, nn.SiLU()]


def mlp(i: int, h: int, o: int, every: bool = False) -> nn.Sequential:
    return nn.Sequential(*hidden(i, h, every), nn.Linear(h, o))


class Critic(nn.Module):
    def __init__(self, feature_dim: int, proprio_dim: int, action_dim: int, config: CriticConfig):
        super().__init__()
        h = config.hidden
        # Input standardisation (the actor's statistics, copied in by the Learner).
        self.register_buffer("obs_mean", torch.zeros(feature_dim + proprio_dim))
        self.register_buffer("obs_std", torch.ones(feature_dim + proprio_dim))
        self.input_clip = float("inf")
        every = config.layer_norm_every
        self.backbone = nn.Sequential(*hidden(feature_dim + proprio_dim, h, every))
        self.chunk = nn.GRU(action_dim, config.chunk_hidden, batch_first=True)
        self.config = config
        self.v_head = mlp(h, h, 1, every)
        # Heads named q1, q2, ... (attributes, not a ModuleList): the method's checkpoints keep their keys.
        self.heads = [f"q{i + 1}" for i in range(config.ensemble)]
        for name in self.heads:
            setattr(self, name, mlp(h + config.chunk_hidden, h, 1, every))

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

    def q(self, features, proprio, chunk) -> tuple[torch.Tensor, ...]:
        """Q_i(s, a) of every head for chunks (B, H, A): ``ensemble`` (B,) tensors."""
        _, h = self.chunk(chunk)
        x = torch.cat([self.state(features, proprio), h[-1]], dim=1)
        return tuple(getattr(self, name)(x).squeeze(1) for name in self.heads)

    def q_lower(self, features, proprio, chunk) -> torch.Tensor:
        """The ensemble's lower estimate (B,): min_i Q_i (eqs. 3, 5), or mean - k std (ALOE)."""
        qs = torch.stack(self.q(features, proprio, chunk))
        if self.config.aggregate == "min":
            return qs.min(0).values
        return qs.mean(0) - self.config.aggregate_k * qs.std(0, unbiased=False)

    def v_parameters(self):
        return self.v_head.parameters()

    def q_parameters(self):
        return [*self.chunk.parameters(), *(p for name in self.heads for p in getattr(self, name).parameters())]


def make_target(critic: Critic) -> Critic:
    """The EMA target copy: never takes gradients."""
    target = copy.deepcopy(critic)
    for p in target.parameters():
        p.requires_grad_(False)
    return target
