"""EXPO-FT's actor objective (Dong et al. 2026; docs/BASELINES.md "expo-ft"), on ``policy.expo.ExpoActor``:
three losses in one actor step, each on its own parameters.

* the base flow policy kept close to the data: flow-matching behaviour cloning on the batch's rows of
  successful episodes and the demo buffer (EXPO-FT's success-only batch, demos and interventions flagged
  as success);
* the edit policy raises Q: L_e = alpha (log pi_e(u|s, a) - d log beta) - mean_i Q_i(s, clip(a + beta u)),
  a the recorded chunk, u ~ pi_e(.|s, a) reparameterised, the critic frozen inside;
* the edit's temperature toward an entropy of -d / 2 (SAC's rule).

After each group (``policy_updated``) the actor's selector takes the target critic's weights, so that the
on-the-fly selection at rollout and in the critic's target ("predicted-action": the policy's selected chunk
at s_{t+1}) ranks candidates by Q' as EXPO does.
"""

from __future__ import annotations

import math

import torch

from ..method.losses import bc_loss, sac_actor_loss, sac_temperature_loss
from ..policy.actor import flow_matching_prediction
from .base import Batch, Models, WithCritic
from .sac import frozen
from .weighted import critic_against_returns


class EditedFlow(WithCritic):
    #: The actor this objective trains (``ActorConfig.kind``): the Learner and the run's start refuse another.
    actor_kind = "expo"

    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        actor = m.actor
        f, p, a = b["features"], b["proprio"], b["actions"]
        rows = b["success"].bool() | b["is_demo"].bool()
        base = bc_loss(flow_matching_prediction(actor.base, f, p, a, m.generator), a, rows, b.get("valid"))
        z = torch.randn(a.shape, generator=m.generator, dtype=a.dtype).to(m.device)
        u, log_u = actor.edit_sample(f, p, a, z)
        beta = actor.config.edit_scale
        log_edit = log_u - u[0].numel() * math.log(beta)  # the density of beta u, the edit actually added
        edited = (a + beta * u).clamp(-1.0, 1.0)
        with frozen(m.critic):
            q = torch.stack(m.critic.q(f, p, edited)).mean(0)
        log_alpha = actor.edit.log_alpha
        edit = sac_actor_loss(log_alpha.exp(), log_edit, q)
        temperature = sac_temperature_loss(log_alpha, log_edit, -0.5 * u[0].numel())
        return base + edit + temperature, {"actor/bc_loss": float(base.detach()), "actor/edit_q": float(q.detach().mean()),
                                           "actor/alpha": float(log_alpha.detach().exp()),
                                           "actor/bc_rows": float(rows.float().mean()),
                                           **critic_against_returns(m, b)}

    def policy_updated(self, m: Models) -> None:
        """The selector ranks candidates by the target critic as of this update (published with the actor)."""
        m.actor.selector.load_state_dict(m.target.state_dict())
