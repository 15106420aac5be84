"""HIL-SERL's policy (Luo et al. 2024; docs/BASELINES.md "hil-serl"): a tanh-squashed Gaussian.

Called as the flow actor is (``sample(features, proprio, z)``), so that rollout, replay, the weight store
and evaluation need nothing new: a = tanh(mu(s) + std(s) z) with the z the rollout draws and stores is a
sample of pi(.|s) (the reparameterisation), and z = 0 its mean action, which is how HIL-SERL evaluates
(``eval_latent_scale``). The SAC temperature alpha = exp(log_alpha) lives here, a parameter of the
actor, so it is optimised, averaged across learner workers and checkpointed with it.

Network as HIL-SERL's (BASELINES-NOTES §1): two hidden layers of ``hidden`` units with LayerNorm and tanh,
std = exp(log_std) clipped to [1e-5, 5].
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .actor import fit_input_statistics, refit_input_layer, standardise
from .config import ActorConfig

LOG_STD_MIN, LOG_STD_MAX = math.log(1e-5), math.log(5.0)


class GaussianActor(nn.Module):
    #: Evaluation draws z = 0: the mean action (HIL-SERL evaluates its deterministic policy).
    eval_latent_scale = 0.0

    def __init__(self, feature_dim: int, proprio_dim: int, chunk_len: int, action_dim: int, config: ActorConfig):
        super().__init__()
        self.config = config
        self.chunk_len, self.action_dim = chunk_len, action_dim
        width, flat = config.hidden, chunk_len * action_dim
        self.register_buffer("obs_mean", torch.zeros(feature_dim + proprio_dim))
        self.register_buffer("obs_std", torch.ones(feature_dim + proprio_dim))
        self.trunk = nn.Sequential(nn.Linear(feature_dim + proprio_dim, width), nn.LayerNorm(width), nn.Tanh(),
                                   nn.Linear(width, width), nn.LayerNorm(width), nn.Tanh())
        self.mean = nn.Linear(width, flat)
        self.log_std = nn.Linear(width, flat)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(config.init_temperature)))

    def distribution(self, features, proprio) -> tuple[torch.Tensor, torch.Tensor]:
        """mu, std of the pre-tanh Gaussian: two (B, H * A) tensors."""
        obs = standardise(torch.cat([features, proprio], dim=1), self.obs_mean, self.obs_std, self.config.input_clip)
        h = self.trunk(obs)
        return self.mean(h), self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX).exp()

    def sample(self, features, proprio, z, steps: int | None = None) -> torch.Tensor:
        """a = tanh(mu + std z) for z (B, H, A): a sample of pi(.|s) (``steps`` ignored: no flow to integrate)."""
        return self.sample_with_log_prob(features, proprio, z)[0]

    forward = sample

    def sample_with_log_prob(self, features, proprio, z) -> tuple[torch.Tensor, torch.Tensor]:
        """(a (B, H, A), log pi(a|s) (B,)): the tanh-Gaussian's density, with the change of variables."""
        mu, std = self.distribution(features, proprio)
        eps = z.flatten(1)
        u = mu + std * eps
        a = torch.tanh(u)
        # log N(u; mu, std) - sum log(1 - tanh(u)^2), the latter in the stable form 2 (log 2 - u - softplus(-2u)).
        log_normal = (-0.5 * eps ** 2 - std.log() - 0.5 * math.log(2 * math.pi)).sum(1)
        log_det = (2.0 * (math.log(2.0) - u - nn.functional.softplus(-2.0 * u))).sum(1)
        return a.view(-1, self.chunk_len, self.action_dim), log_normal - log_det

    def restandardise(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """New input statistics (floored), the function unchanged inside the clip."""
        refit_input_layer(self.trunk[0], self.obs_mean, self.obs_std, mean, std.clamp(min=self.config.input_std_floor))

    def set_normalization(self, features: torch.Tensor, proprio: torch.Tensor) -> None:
        """Standardise inputs by the statistics of these (demonstration) observations."""
        fit_input_statistics(self, features, proprio)
