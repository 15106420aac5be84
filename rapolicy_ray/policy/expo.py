"""EXPO-FT's policy (Dong et al. 2026; docs/BASELINES.md "expo-ft"): the flow VLA as base, a bounded Gaussian
edit, and on-the-fly selection of the chunk the critic rates highest.

``sample(features, proprio, z)`` per state: N base chunks F(s, z_k) (z_0 the given z), each also edited to
clip(a + edit_scale * u, -1, 1) with u ~ pi_e(.|s, a), and the highest of the 2N candidates under the
selector critic's lower estimate is returned. The other latents (N - 1 base, N edit) are drawn from a
generator seeded by the bytes of z, so a stored z gives the same candidates and evaluation repeats exactly.
The selector is a copy of the learner's target critic, refreshed after every update group
(``objectives.expo.EditedFlow.sync``) and published with the actor, so rollout and evaluation select as
the learner's critic target does.
"""

from __future__ import annotations

import dataclasses
import hashlib

import torch
from torch import nn

from .actor import FlowActor
from .config import ActorConfig, CriticConfig
from .critic import Critic
from .gaussian import GaussianActor

#: The edit policy (EXPO: a tanh-Gaussian MLP on [s, a]); alpha from the actor config's init_temperature.
EDIT_HIDDEN = 256


def derived_latents(z: torch.Tensor, n: int) -> torch.Tensor:
    """(B, n, H, A) standard normal draws, row b from a generator seeded by the bytes of z[b]."""
    rows = []
    for row in z.detach().to("cpu", torch.float32):
        seed = int.from_bytes(hashlib.blake2b(row.numpy().tobytes(), digest_size=8).digest(), "little") >> 1
        rows.append(torch.randn((n, *row.shape), generator=torch.Generator().manual_seed(seed)))
    return torch.stack(rows).to(z.device, z.dtype)


class ExpoActor(nn.Module):
    #: Evaluation draws z ~ N(0, I): the selection among sampled candidates is the policy.
    eval_latent_scale = 1.0

    def __init__(self, feature_dim: int, proprio_dim: int, chunk_len: int, action_dim: int, config: ActorConfig,
                 selector: CriticConfig):
        super().__init__()
        self.config = config
        self.chunk_len, self.action_dim, self.feature_dim = chunk_len, action_dim, feature_dim
        flat = chunk_len * action_dim
        self.base = FlowActor(feature_dim, proprio_dim, chunk_len, action_dim, dataclasses.replace(config, kind="flow"))
        edit_cfg = dataclasses.replace(config, kind="gaussian", hidden=EDIT_HIDDEN, chunk_len=None)
        self.edit = GaussianActor(feature_dim + flat, proprio_dim, chunk_len, action_dim, edit_cfg)
        self.selector = Critic(feature_dim, proprio_dim, action_dim, selector)
        for p in self.selector.parameters():
            p.requires_grad_(False)  # copied from the target critic, never trained as part of the actor
        self.selector.input_clip = config.input_clip

    # The base's input standardisation is the policy's (the critic copies it, as from the flow actor).
    @property
    def obs_mean(self) -> torch.Tensor:
        return self.base.obs_mean

    @property
    def obs_std(self) -> torch.Tensor:
        return self.base.obs_std

    def edit_sample(self, features, proprio, chunks, z) -> tuple[torch.Tensor, torch.Tensor]:
        """u ~ pi_e(.|s, a) (B, H, A) in (-1, 1) and log pi_e(u|s, a) (B,), for chunks a (B, H, A), latents z."""
        return self.edit.sample_with_log_prob(torch.cat([features, chunks.flatten(1)], dim=1), proprio, z)

    def candidates(self, features, proprio, z, steps: int | None = None) -> torch.Tensor:
        """The 2N candidates (B, 2N, H, A): N base chunks, then each of them edited."""
        b, n = z.shape[0], self.config.candidates
        extra = derived_latents(z, 2 * n - 1)
        zs = torch.cat([z[:, None], extra[:, : n - 1]], dim=1).flatten(0, 1)
        f, p = features.repeat_interleave(n, 0), proprio.repeat_interleave(n, 0)
        base = self.base.sample(f, p, zs, steps).clamp(-1.0, 1.0)  # what the robot could execute
        u, _ = self.edit_sample(f, p, base, extra[:, n - 1:].flatten(0, 1))
        edited = (base + self.config.edit_scale * u).clamp(-1.0, 1.0)
        shape = (b, n, self.chunk_len, self.action_dim)
        return torch.cat([base.view(shape), edited.view(shape)], dim=1)

    def sample(self, features, proprio, z, steps: int | None = None) -> torch.Tensor:
        """The on-the-fly selection: the candidate with the highest selector Q (B, H, A)."""
        cands = self.candidates(features, proprio, z, steps)
        b, m = cands.shape[:2]
        q = self.selector.q_lower(features.repeat_interleave(m, 0), proprio.repeat_interleave(m, 0),
                                  cands.flatten(0, 1)).view(b, m)
        return cands[torch.arange(b, device=cands.device), q.argmax(1)]

    forward = sample

    @torch.no_grad()
    def init_edit_statistics(self) -> None:
        """The edit reads [features, chunk, proprio]: the base's statistics for the state, the chunk as it is
        (actions are already in [-1, 1])."""
        flat, f = self.chunk_len * self.action_dim, self.feature_dim
        mean, std = self.base.obs_mean, self.base.obs_std
        self.edit.obs_mean.copy_(torch.cat([mean[:f], torch.zeros(flat, device=mean.device), mean[f:]]))
        self.edit.obs_std.copy_(torch.cat([std[:f], torch.ones(flat, device=std.device), std[f:]]))

    def set_normalization(self, features: torch.Tensor, proprio: torch.Tensor) -> None:
        self.base.set_normalization(features, proprio)
        self.init_edit_statistics()

    def restandardise(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        raise ValueError("expo-ft's actor does not refit its input statistics online: leave "
                         "learner.input_refit_every at 0")
