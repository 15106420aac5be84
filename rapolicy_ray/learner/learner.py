"""Learner: critic and actor updates in update groups (SPEC §1, §4). Plain torch, no Ray.

An update group is ``critic_updates`` (20) critic steps, then ``actor_updates``
(5) actor steps once the critic has had ``critic_warmup`` (2,560) steps. Both
learn only from recorded behaviour: the critic bootstraps from V'(s_{t+1}),
the actor maximises the advantage-weighted likelihood of the recorded chunk
under the stored latent z_t.

Across several workers, gradients are averaged explicitly (one flattened
all-reduce per step) instead of wrapping in DDP: the critic and actor are
called through several methods (v, q, sample), which DDP's forward hooks
would not see.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..losses import (LossConfig, actor_loss, advantage_weights, ema_update, gaussian_log_prob, q_loss, q_target,
                      v_loss)
from ..policy.actor import FlowActor
from .critic import Critic, CriticConfig, make_target


@dataclass(frozen=True)
class LearnerConfig:
    """Update-group shape and optimiser settings."""

    #: Critic sizes.
    critic: CriticConfig = field(default_factory=CriticConfig)
    #: Loss constants (gamma, expectile, beta, clip, sigma, EMA rate).
    losses: LossConfig = field(default_factory=LossConfig)
    #: Adam learning rate of critic and actor.
    lr: float = 3e-4
    #: Global batch size (split across learner workers).
    batch_size: int = 112
    #: Critic steps per update group.
    critic_updates: int = 20
    #: Actor steps per update group, after the warm-up.
    actor_updates: int = 5
    #: Critic steps before the first actor step.
    critic_warmup: int = 2560
    #: Euler steps of the actor in the likelihood (1: the method; 2, 3: ablations).
    flow_steps: int = 1

    def __post_init__(self) -> None:
        if self.batch_size <= 0 or self.critic_updates < 0 or self.actor_updates < 0 or self.critic_warmup < 0:
            raise ValueError("LearnerConfig sizes must be non-negative and batch_size positive")


def to_torch(batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    out = {}
    for k, v in batch.items():
        t = torch.from_numpy(np.ascontiguousarray(v))
        out[k] = t.float() if t.dtype in (torch.float16, torch.float64, torch.bool) else t
    return out


def allreduce_mean_(params: list[torch.nn.Parameter]) -> None:
    """Average gradients over the process group with one flattened all-reduce."""
    import torch.distributed as dist

    grads = [p.grad for p in params if p.grad is not None]
    if not grads or not dist.is_initialized() or dist.get_world_size() == 1:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset:offset + g.numel()].view_as(g))
        offset += g.numel()


class Learner:
    def __init__(self, actor: FlowActor, feature_dim: int, proprio_dim: int, config: LearnerConfig, seed: int = 0):
        torch.manual_seed(seed)
        self.config = config
        self.actor = actor
        self.chunk_len, self.action_dim = actor.chunk_len, actor.action_dim
        self.critic = Critic(feature_dim, proprio_dim, actor.action_dim, config.critic)
        self.critic.obs_mean.copy_(actor.obs_mean)
        self.critic.obs_std.copy_(actor.obs_std)
        self.target = make_target(self.critic)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=config.lr)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=config.lr)
        self.critic_steps = 0
        self.actor_steps = 0
        self.groups = 0
        self.discount = config.losses.chunk_discount(self.chunk_len)

    def broadcast_parameters(self) -> None:
        """Start every worker from rank 0's parameters."""
        import torch.distributed as dist

        if dist.is_initialized() and dist.get_world_size() > 1:
            for module in (self.critic, self.target, self.actor):
                for p in module.parameters():
                    dist.broadcast(p.data, 0)

    # -- one step each ----------------------------------------------------------
    def critic_step(self, b: dict[str, torch.Tensor]) -> dict[str, float]:
        cfg = self.config.losses
        with torch.no_grad():
            y = q_target(b["chunk_return"], b["done"], self.target.v(b["next_features"], b["next_proprio"]),
                         self.discount)
            q_min_t = self.target.q_min(b["features"], b["proprio"], b["actions"])
        q1, q2 = self.critic.q(b["features"], b["proprio"], b["actions"])
        v = self.critic.v(b["features"], b["proprio"])
        lq, lv = q_loss(q1, q2, y), v_loss(q_min_t, v, cfg.expectile)
        self.opt_critic.zero_grad(set_to_none=True)
        (lq + lv).backward()
        allreduce_mean_(list(self.critic.parameters()))
        self.opt_critic.step()
        ema_update(self.target, self.critic, cfg.ema)
        self.critic_steps += 1
        return {"loss/q": float(lq.detach()), "loss/v": float(lv.detach()), "critic/v_mean": float(v.detach().mean()),
                "critic/q_mean": float(q1.detach().mean())}

    def actor_step(self, b: dict[str, torch.Tensor]) -> dict[str, float]:
        cfg = self.config.losses
        with torch.no_grad():
            w = advantage_weights(self.target.q_min(b["features"], b["proprio"], b["actions"]),
                                  self.critic.v(b["features"], b["proprio"]), cfg.beta, cfg.weight_clip)
        pred = self.actor.sample(b["features"], b["proprio"], b["latents"], self.config.flow_steps)
        loss = actor_loss(w, gaussian_log_prob(b["actions"], pred, cfg.sigma))
        self.opt_actor.zero_grad(set_to_none=True)
        loss.backward()
        allreduce_mean_(list(self.actor.parameters()))
        self.opt_actor.step()
        self.actor_steps += 1
        return {"loss/actor": float(loss.detach()), "actor/weight_mean": float(w.mean()),
                "actor/chunk_mse": float(((pred.detach() - b["actions"]) ** 2).mean())}

    # -- a group ------------------------------------------------------------------
    def update_group(self, batches: dict[str, np.ndarray]) -> dict[str, float]:
        """One update group from pre-sampled batches shaped (n, batch, ...), n >= critic + actor updates.

        The first ``critic_updates`` batches train the critic, the next
        ``actor_updates`` the actor (skipped during the warm-up).
        """
        cfg = self.config
        t0 = time.perf_counter()
        need = cfg.critic_updates + cfg.actor_updates
        n = len(batches["chunk_return"])
        if n < need:
            raise ValueError(f"an update group needs {need} batches, got {n}")
        metrics: dict[str, list[float]] = {}
        self.critic.train()
        for i in range(cfg.critic_updates):
            for k, v in self.critic_step(to_torch({k: b[i] for k, b in batches.items()})).items():
                metrics.setdefault(k, []).append(v)
        acted = self.critic_steps >= cfg.critic_warmup
        if acted:
            self.actor.train()
            for i in range(cfg.critic_updates, need):
                for k, v in self.actor_step(to_torch({k: b[i] for k, b in batches.items()})).items():
                    metrics.setdefault(k, []).append(v)
            self.actor.eval()
        self.groups += 1
        out = {k: float(np.mean(v)) for k, v in metrics.items()}
        out.update({"time/compute_s": time.perf_counter() - t0, "learner/groups": self.groups,
                    "learner/critic_steps": self.critic_steps, "learner/actor_steps": self.actor_steps,
                    "learner/actor_updated": float(acted)})
        return out

    def actor_numpy_state(self) -> dict[str, np.ndarray]:
        """The actor's weights by value, for the weight store (numpy, not torch: RESEARCH.md)."""
        return {k: v.detach().cpu().numpy().copy() for k, v in self.actor.state_dict().items()}

    # -- checkpoints ----------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"critic": self.critic.state_dict(), "target": self.target.state_dict(),
                "actor": self.actor.state_dict(), "opt_critic": self.opt_critic.state_dict(),
                "opt_actor": self.opt_actor.state_dict(),
                "counters": {"critic_steps": self.critic_steps, "actor_steps": self.actor_steps,
                             "groups": self.groups}}

    def load_state_dict(self, state: dict) -> None:
        # Optimiser state is loaded by reference: copy, or two learners would share their moments.
        state = copy.deepcopy(state)
        self.critic.load_state_dict(state["critic"])
        self.target.load_state_dict(state["target"])
        self.actor.load_state_dict(state["actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        c = state["counters"]
        self.critic_steps, self.actor_steps, self.groups = int(c["critic_steps"]), int(c["actor_steps"]), int(c["groups"])
