"""RAPolicy's actor objective: the advantage-weighted likelihood of the recorded chunk given the STORED z_t
(eq. 7): e_t = a_t^b - F_theta(s_t, z_t), L = -E[w_t log N(e_t; 0, Sigma)]."""

from __future__ import annotations

import torch

from ..method.losses import actor_loss, gaussian_log_prob
from .base import Batch, Models
from .weighted import Weighted, weights_and_instruments


class StoredLatent(Weighted):
    #: Its likelihood is of the rollout's exploration noise (eq. 4): sigma 0 leaves it undefined.
    needs_noise = True

    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        w, metrics = weights_and_instruments(m, b)
        a = b["actions"]
        pred = m.actor.sample(b["features"], b["proprio"], b["latents"], m.flow_steps)
        log_p = gaussian_log_prob(a, pred, m.sigma, b.get("valid"), m.losses.clip_aware)
        return actor_loss(w, log_p), {**metrics, "actor/chunk_mse": float(((pred.detach() - a) ** 2).mean())}
