"""The flow-matching action expert F_theta(s, z).

Convention (the paper's): the flow runs from the Gaussian latent z at tau = 0
to the action chunk at tau = 1, x_tau = (1 - tau) z + tau a, with velocity
target a - z. ``sample`` integrates K Euler steps from the given z; K = 1 (the
default for rollout and learning) is the closed form ``z + v(z, 0)``. z is
always an argument so that rollout can store it; exploration noise is added by
the rollout side, never here.

The network predicts the clean chunk a_hat(x_tau, tau) and the velocity is
(a_hat - x_tau) / (1 - tau), the field of the straight path through a_hat.
Predicting v directly would make one step from z depend on the network
cancelling z exactly; with this parameterisation one Euler step lands on
a_hat(z, 0), the network's own output.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .config import ActorConfig


def time_embedding(tau: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding of tau in [0, 1]: (B,) -> (B, dim)."""
    half = dim // 2
    freqs = torch.exp(torch.linspace(0.0, math.log(1000.0), half, device=tau.device))
    angles = tau[:, None] * freqs[None] * math.pi
    return torch.cat([angles.sin(), angles.cos()], dim=1)


#: Floor of 1 - tau in the velocity: Euler steps never reach tau = 1, so only
#: a caller asking for v at tau ~ 1 would see it.
MIN_REMAINING = 0.05


def standardise(obs: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, clip: float) -> torch.Tensor:
    """Per-dimension standardisation, clipped to [-clip, clip].

    Why the clip and the std floor: the statistics come from 10 clean demos, where some inputs barely
    move (the charger's tilt: std 0.002 rad), while online contact and exploration move them 10x more;
    unclipped, such states reached actor and critic as 80-sigma inputs (p99; up to 1,600 on one dim),
    exactly at the socket where the task is decided (the notebook §8).
    """
    return ((obs - mean) / std).clamp(-clip, clip)


@torch.no_grad()
def refit_input_layer(layer: nn.Linear, mean: torch.Tensor, std: torch.Tensor, new_mean: torch.Tensor,
                      new_std: torch.Tensor) -> None:
    """New standardisation statistics (copied into ``mean``/``std``), ``layer`` (the first, reading the
    standardised input) rescaled so that the function is unchanged inside the clip:
    W' = W diag(s'/s), b' = b + W (m' - m) / s."""
    layer.bias += layer.weight @ ((new_mean - mean) / std)
    layer.weight *= (new_std / std)[None, :]
    mean.copy_(new_mean)
    std.copy_(new_std)


@torch.no_grad()
def fit_input_statistics(actor: nn.Module, features: torch.Tensor, proprio: torch.Tensor) -> None:
    """An actor's ``obs_mean``/``obs_std`` from these observations, the std floored (``input_std_floor``)."""
    obs = torch.cat([features, proprio], dim=1)
    actor.obs_mean.copy_(obs.mean(0))
    actor.obs_std.copy_(obs.std(0).clamp(min=actor.config.input_std_floor))


class ResidualBlock(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.net = nn.Sequential(nn.LayerNorm(width), nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.net(x)


class FlowActor(nn.Module):
    """Velocity field v_theta(x_tau, tau | features, proprio) over (H, A) action chunks."""

    #: Evaluation draws z ~ N(0, I) unscaled: F(s, z) at a random z is the policy's own (noise-free) chunk.
    eval_latent_scale = 1.0

    def __init__(self, feature_dim: int, proprio_dim: int, chunk_len: int, action_dim: int, config: ActorConfig):
        super().__init__()
        self.config = config
        self.chunk_len, self.action_dim = chunk_len, action_dim
        width = config.hidden
        flat = chunk_len * action_dim
        # Per-dimension standardisation of [features, proprio], set from the SFT data: a LayerNorm
        # across the vector would discard the absolute values (positions) the policy needs.
        self.register_buffer("obs_mean", torch.zeros(feature_dim + proprio_dim))
        self.register_buffer("obs_std", torch.ones(feature_dim + proprio_dim))
        self.cond = nn.Sequential(nn.Linear(feature_dim + proprio_dim, width), nn.LayerNorm(width))
        self.x_in = nn.Linear(flat, width)
        self.t_in = nn.Linear(config.time_dim, width)
        self.blocks = nn.Sequential(*[ResidualBlock(width) for _ in range(config.blocks)])
        self.out = nn.Sequential(nn.LayerNorm(width), nn.Linear(width, flat))

    def predict_chunk(self, features, proprio, x, tau) -> torch.Tensor:
        """features (B, F), proprio (B, P), x (B, H, A), tau (B,) -> a_hat (B, H, A)."""
        obs = standardise(torch.cat([features, proprio], dim=1), self.obs_mean, self.obs_std, self.config.input_clip)
        h = self.cond(obs) + self.x_in(x.flatten(1))
        h = h + self.t_in(time_embedding(tau, self.config.time_dim))
        return self.out(self.blocks(h)).view(-1, self.chunk_len, self.action_dim)

    def velocity(self, features, proprio, x, tau) -> torch.Tensor:
        """The flow's velocity at (x, tau): (a_hat - x) / (1 - tau), (B, H, A)."""
        a_hat = self.predict_chunk(features, proprio, x, tau)
        return (a_hat - x) / (1.0 - tau).clamp(min=MIN_REMAINING)[:, None, None]

    def sample(self, features, proprio, z, steps: int | None = None) -> torch.Tensor:
        """Integrate ``steps`` Euler steps from z (B, H, A): the noise-free action chunk."""
        steps = steps or self.config.flow_steps
        x = z
        dt = 1.0 / steps
        for k in range(steps):
            tau = torch.full((z.shape[0],), k * dt, device=z.device, dtype=z.dtype)
            x = x + dt * self.velocity(features, proprio, x, tau)
        return x

    forward = sample

    def restandardise(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Standardise by new statistics (floored), the function unchanged inside the clip (``refit_input_layer``)."""
        refit_input_layer(self.cond[0], self.obs_mean, self.obs_std, mean, std.clamp(min=self.config.input_std_floor))

    def set_normalization(self, features: torch.Tensor, proprio: torch.Tensor) -> None:
        """Standardise inputs by the statistics of these (training) observations."""
        fit_input_statistics(self, features, proprio)


def flow_path(actions: torch.Tensor, steps: int, generator: torch.Generator | None = None,
              grid_fraction: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """A point on the straight path from FRESH noise to the chunk: (x_tau, tau) for chunks (B, H, A).

    z ~ N(0, I) is drawn here (never a stored latent); x_tau = (1 - tau) z + tau a.
    Half the taus are drawn from the sampling grid {0, 1/K, ...} of K = ``steps``
    Euler steps, the rest uniformly: rollout queries the field only at the grid
    points, and one step from tau = 0 must land on the chunk.
    """
    b = actions.shape[0]
    # Drawn on the (CPU) generator, then moved: a GPU learner draws the same numbers as a CPU one.
    z = torch.randn(actions.shape, generator=generator, dtype=actions.dtype).to(actions.device)
    uniform = torch.rand(b, generator=generator)
    grid = torch.randint(0, steps, (b,), generator=generator).float() / steps
    on_grid = torch.rand(b, generator=generator) < grid_fraction
    tau = torch.where(on_grid, grid, uniform).to(device=actions.device, dtype=actions.dtype)
    return (1 - tau[:, None, None]) * z + tau[:, None, None] * actions, tau


def flow_matching_prediction(actor: FlowActor, features, proprio, actions, generator: torch.Generator | None = None,
                             grid_fraction: float = 0.5, steps: int | None = None) -> torch.Tensor:
    """a_hat(x_tau, tau) at a fresh ``flow_path`` point of ``actions``: (B, H, A), with gradient."""
    x, tau = flow_path(actions, steps or actor.config.flow_steps, generator, grid_fraction)
    return actor.predict_chunk(features, proprio, x, tau)
