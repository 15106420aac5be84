"""Learner: critic and actor updates in update groups (SPEC §1, §4). Plain torch, no Ray.

An update group is ``critic_updates`` (20) critic steps, then ``actor_updates`` (5) actor steps once the critic has
had ``critic_warmup`` (2,560) steps. Both learn only from recorded behaviour: the critic bootstraps from
V'(s_{t+1}), the actor maximises the advantage-weighted likelihood of the recorded chunk under the stored latent z_t.

The comparison variants of SPEC §5 are objects, not other learners (``rapolicy_ray.objectives``):
``LearnerConfig.actor_objective`` names the actor loss and ``q_target`` the critic's bootstrap; this loop calls them
through one small interface each and knows none by name. Across several workers, gradients are averaged explicitly
(``collective.py`` says why not DDP). On a GPU (``device``) the models, batches and collective tensors live on that
device; the variants' fresh noise is drawn on the CPU generator and moved (the same numbers on either device);
published weights and checkpoints come back to CPU.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from ..core.choices import unknown
from ..core.wire import encode
from ..policy.critic import Critic, CriticConfig, make_target
from ..method.instruments import latent_spread, valid_steps
from ..method.losses import Behaviour, LossConfig, ema_update, q_loss, v_loss
from ..objectives import ACTOR_OBJECTIVES, CRITIC_TARGETS, Models, actor_mismatch, noise_mismatch
from ..policy.actor import FlowActor
from .average import ActorAverage
from .collective import allreduce_mean_, allreduce_sum, allreduce_sum_tensor, process_rank, to_torch

#: Valid ``LearnerConfig.q_target`` values.
Q_TARGETS = tuple(CRITIC_TARGETS)


@dataclass(frozen=True)
class LearnerConfig:
    """Update-group shape and optimiser settings."""

    #: Critic sizes.
    critic: CriticConfig = field(default_factory=CriticConfig)
    #: Loss constants (gamma, expectile, beta, clip, sigma, EMA rate).
    losses: LossConfig = field(default_factory=LossConfig)
    #: Adam learning rate of the critic (and of the actor unless actor_lr is set).
    lr: float = 3e-4
    #: Adam learning rate of the actor (None: lr).
    actor_lr: float | None = None
    #: Global batch size (split across learner workers).
    batch_size: int = 112
    #: Critic steps per update group.
    critic_updates: int = 20
    #: Actor steps per update group, after the warm-up.
    actor_updates: int = 5
    #: Critic steps before the first actor step.
    critic_warmup: int = 2560
    #: Actor loss: "stored-latent" (eq. 7), "flow-matching" (ALOE, fresh noise) or "bc" (HG-DAgger, demo rows).
    actor_objective: str = "stored-latent"
    #: Bootstrap of y_Q: "recorded-next-value" (V'(s_{t+1}), eq. 1) or "predicted-action" (min Q'(s_{t+1}, a_hat)).
    q_target: str = "recorded-next-value"
    #: Every this many groups, refit actor's and critic's input standardisation on the group's batches,
    #: the functions unchanged (``FlowActor.restandardise``); 0: never, the SFT demos' statistics stay.
    input_refit_every: int = 0
    #: Share of each actor batch drawn from the demo buffer: 0.5, the method's symmetric sampling (SPEC §3), as
    #: the critic's; 1.0, the actor learns from the demo buffer only (variant "demo-actor", docs/DEPARTURES.md).
    actor_demo_share: float = 0.5
    #: At this update group the actor is replaced by a fresh one trained on the demo buffer for actor_reset_steps
    #: flow-matching steps (``learner/reset.py``; variant "actor-reset", docs/DEPARTURES.md); 0: never (the method).
    actor_reset_group: int = 0
    actor_reset_steps: int = 1500
    #: Rate per actor step of the average of the actor's weights that is published (``learner/average.py``;
    #: variant "actor-average", docs/DEPARTURES.md); 0: the live actor is published (the method).
    actor_average: float = 0.0

    def __post_init__(self) -> None:
        if self.batch_size <= 0 or self.critic_updates < 0 or self.actor_updates < 0 or self.critic_warmup < 0:
            raise ValueError("LearnerConfig sizes must be non-negative and batch_size positive")
        if not self.lr > 0 or not (self.actor_lr is None or self.actor_lr > 0):
            raise ValueError(f"LearnerConfig.lr and actor_lr must be > 0, got {self.lr} and {self.actor_lr}")
        if self.input_refit_every < 0:
            raise ValueError(f"LearnerConfig.input_refit_every must be >= 0 (0: never), got {self.input_refit_every}")
        if self.actor_reset_group < 0 or self.actor_reset_steps <= 0:
            raise ValueError(f"LearnerConfig.actor_reset_group must be >= 0 (0: never) and actor_reset_steps > 0, got "
                             f"{self.actor_reset_group} and {self.actor_reset_steps}")
        if not 0.0 <= self.actor_average < 1.0:
            raise ValueError(f"LearnerConfig.actor_average must be in [0, 1) (0: the live actor), got "
                             f"{self.actor_average}")
        if not 0.0 <= self.actor_demo_share <= 1.0:
            raise ValueError(f"LearnerConfig.actor_demo_share must be in [0, 1], got {self.actor_demo_share}")
        if self.actor_objective not in ACTOR_OBJECTIVES:
            raise unknown("actor objective", self.actor_objective, tuple(ACTOR_OBJECTIVES))
        if self.q_target not in Q_TARGETS:
            raise unknown("q target", self.q_target, Q_TARGETS)
        objective = ACTOR_OBJECTIVES[self.actor_objective]
        if not objective.trains_critic and self.q_target != Q_TARGETS[0]:
            raise ValueError(f"q_target {self.q_target!r} has no effect with actor_objective "
                             f"{self.actor_objective!r} ({objective.no_critic_reason})")

    def demo_shares(self) -> tuple[float, ...]:
        """The demo buffer's share of each batch of a group (``ReplayBuffer.sample``): the critic's, then the
        actor's."""
        return (0.5,) * self.critic_updates + (self.actor_demo_share,) * self.actor_updates

    @property
    def trains_critic(self) -> bool:
        """False for a method without a critic (behaviour cloning: no reward, no critic)."""
        return ACTOR_OBJECTIVES[self.actor_objective].trains_critic


class Learner:
    def __init__(self, actor: FlowActor, feature_dim: int, proprio_dim: int, config: LearnerConfig, seed: int = 0,
                 device: torch.device | str | None = None, behaviour: Behaviour | None = None):
        """``behaviour``: how the replay's chunks were made (the rollout's sigma, discount and Euler steps; the
        Builder passes the run's), default ``Behaviour()``."""
        torch.manual_seed(seed)
        self.config = config
        self.behaviour = behaviour = behaviour or Behaviour()
        noise = noise_mismatch(config.actor_objective, behaviour.sigma)
        if noise:
            raise ValueError(noise)
        #: Where the models and batches live (``ray.train.torch.get_device()`` in a train worker).
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.actor = actor.to(self.device)
        self.chunk_len, self.action_dim = actor.chunk_len, actor.action_dim
        self.critic = Critic(feature_dim, proprio_dim, actor.action_dim, config.critic).to(self.device)
        self.critic.copy_normalization(actor)
        self.target = make_target(self.critic)
        # Kept lists: ``parameters()`` walks the module tree, at every step otherwise.
        self.critic_params, self.actor_params = list(self.critic.parameters()), list(self.actor.parameters())
        self.target_params = list(self.target.parameters())
        # Fused Adam (one kernel over every tensor, CPU and CUDA): the per-tensor loop was a fifth of a state
        # group on this CPU (docs/BENCHMARKS.md, "Fused optimiser and EMA steps"; benchmarks/fused_step.py).
        self.opt_critic = torch.optim.Adam(self.critic_params, lr=config.lr, fused=True)
        self.opt_actor = torch.optim.Adam(self.actor_params, lr=config.actor_lr or config.lr, fused=True)
        self.critic_steps = 0
        self.actor_steps = 0
        self.groups = 0
        self.discount = behaviour.chunk_discount(self.chunk_len)
        flow_steps = behaviour.flow_steps or getattr(getattr(actor, "config", None), "flow_steps", 1)
        # Fresh noise of the variants (flow-matching z and tau, predicted-action z), apart from torch's global RNG.
        self.generator = torch.Generator().manual_seed(seed + 7919 * process_rank())
        self.models = Models(self.actor, self.critic, self.target, self.generator, config.losses, flow_steps,
                             self.device, self.discount, behaviour.sigma, behaviour.gamma_step)
        self.objective = ACTOR_OBJECTIVES[config.actor_objective]()
        why = actor_mismatch(config.actor_objective, getattr(getattr(actor, "config", None), "kind", None))
        if why:  # HIL-SERL's Gaussian, EXPO-FT's edited flow: checked once here, not in every step's loss
            raise ValueError(why)
        self.critic_target = CRITIC_TARGETS[config.q_target](actor)
        self.average = ActorAverage(self.actor, config.actor_average) if config.actor_average else None

    def policy_updated(self) -> None:
        """After the actor moved (a group's actor steps, the start, a restore): targets that query it follow."""
        sync = getattr(self.objective, "policy_updated", None)  # optional (objectives/base.py)
        if sync is not None:
            sync(self.models)
        self.critic_target.policy_updated(self.actor)

    def broadcast_parameters(self) -> None:
        """Start every worker from rank 0's parameters."""
        import torch.distributed as dist

        if dist.is_initialized() and dist.get_world_size() > 1:
            for module in (self.critic, self.target, self.actor):
                for p in module.parameters():
                    dist.broadcast(p.data, 0)
        if self.average is not None:
            self.average.reset(self.actor)
        self.policy_updated()

    def prepare(self, b: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Mark the chunk steps that ran (``valid``) and zero the rest: after an episode ended, a chunk's
        remaining steps hold an unexecuted proposal, which neither the chunk encoder nor a likelihood may see."""
        if "step" in b and "length" in b:
            b["valid"] = valid_steps(b["step"], b["length"], self.chunk_len)
            b["actions"] = b["actions"] * b["valid"][..., None].to(b["actions"].dtype)
        return b

    # -- one step each ----------------------------------------------------------
    def critic_step(self, b: dict[str, torch.Tensor]) -> dict[str, float]:
        cfg = self.config.losses
        y = self.critic_target(self.models, b)
        with torch.no_grad():
            q_min_t = self.target.q_lower(b["features"], b["proprio"], b["actions"])
        qs = self.critic.q(b["features"], b["proprio"], b["actions"])
        v = self.critic.v(b["features"], b["proprio"])
        lq, lv = q_loss(qs, y), v_loss(q_min_t, v, cfg.expectile)
        self.opt_critic.zero_grad(set_to_none=True)
        (lq + lv).backward()
        allreduce_mean_(self.critic_params)
        self.opt_critic.step()
        ema_update(self.target_params, self.critic_params, cfg.ema)
        self.critic_steps += 1
        return {"loss/q": float(lq.detach()), "loss/v": float(lv.detach()), "critic/v_mean": float(v.detach().mean()),
                "critic/q_mean": float(qs[0].detach().mean())}

    def actor_step(self, b: dict[str, torch.Tensor]) -> dict[str, float] | None:
        """One actor update; None (no update) when no rank's batch has a row the objective learns from."""
        rows = self.objective.usable_rows(b)
        if rows is not None and allreduce_sum(rows, self.device) == 0:
            return None  # no rank has a row this objective learns from (bc: no demo rows yet)
        loss, metrics = self.objective.loss(self.models, b)
        self.opt_actor.zero_grad(set_to_none=True)
        loss.backward()
        allreduce_mean_(self.actor_params)
        self.opt_actor.step()
        if self.average is not None:
            self.average.update()
        self.actor_steps += 1
        return {"loss/actor": float(loss.detach()), **metrics}

    @torch.no_grad()
    def restandardise(self, batches: dict[str, np.ndarray]) -> dict[str, float]:
        """Input statistics of every row of these batches (pooled over the learner workers), into the actor,
        the critic and its target, each function unchanged inside the clip. Why: statistics of 10 clean demos
        made a fresh actor learn 11-20 of 50 from a replay where the replay's own gave 40 (notebook §8)."""
        obs = torch.from_numpy(np.concatenate([batches["features"].reshape(-1, batches["features"].shape[-1]),
                                               batches["proprio"].reshape(-1, batches["proprio"].shape[-1])],
                                              axis=1).astype(np.float64))
        moments = torch.cat([obs.sum(0), (obs ** 2).sum(0), torch.tensor([float(len(obs))], dtype=torch.float64)])
        moments = allreduce_sum_tensor(moments.to(self.device)).cpu()
        d = obs.shape[1]
        n = moments[-1]
        mean = moments[:d] / n
        std = ((moments[d:2 * d] / n - mean ** 2).clamp(min=0.0) * n / (n - 1).clamp(min=1.0)).sqrt()
        before = self.actor.obs_std.clone()
        self.actor.restandardise(mean.float().to(self.device), std.float().to(self.device))
        others = (self.critic, self.target) + ((self.average.model,) if self.average is not None else ())
        for model in others:
            model.restandardise(self.actor.obs_mean.clone(), self.actor.obs_std.clone())
        self.policy_updated()
        return {"learner/input_std_change": float((self.actor.obs_std / before).log().abs().max().exp())}

    # -- a group ------------------------------------------------------------------
    def update_group(self, batches: dict[str, np.ndarray]) -> dict[str, float]:
        """One update group from pre-sampled batches shaped (n, batch, ...), n >= critic + actor updates.

        The first ``critic_updates`` batches train the critic, the next
        ``actor_updates`` the actor (skipped during the warm-up). Behaviour
        cloning ("bc") trains no critic, has no warm-up, and skips a batch
        without demo rows; "learner/actor_updated" says whether the actor moved.
        """
        cfg = self.config
        t0 = time.perf_counter()
        need = cfg.critic_updates + cfg.actor_updates
        n = len(batches["chunk_return"])
        if n < need:
            raise ValueError(f"an update group needs {need} batches, got {n}")
        metrics: dict[str, list[float]] = {}
        if cfg.input_refit_every and self.groups and self.groups % cfg.input_refit_every == 0:
            metrics.update({k: [v] for k, v in self.restandardise(batches).items()})
        if cfg.trains_critic:
            self.critic.train()
            for i in range(cfg.critic_updates):
                batch = self.prepare(to_torch({k: b[i] for k, b in batches.items()}, self.device))
                for k, v in self.critic_step(batch).items():
                    metrics.setdefault(k, []).append(v)
        # Behaviour cloning has no critic to wait for.
        acted = not cfg.trains_critic or self.critic_steps >= cfg.critic_warmup
        if acted:
            self.actor.train()
            for i in range(cfg.critic_updates, need):
                batch = self.prepare(to_torch({k: b[i] for k, b in batches.items()}, self.device))
                step = self.actor_step(batch)
                for k, v in (step or {}).items():
                    metrics.setdefault(k, []).append(v)
            self.actor.eval()
            if cfg.actor_updates:  # the actor's spread over z at replay states, once a group
                metrics["actor/latent_spread"] = [latent_spread(self.actor, batch["features"][:32],
                                                                batch["proprio"][:32], self.models.flow_steps,
                                                                generator=torch.Generator().manual_seed(self.groups))]
            acted = cfg.trains_critic or "loss/actor" in metrics  # bc: some batch held demo rows
            self.policy_updated()
        self.groups += 1
        out = {k: float(np.mean(v)) for k, v in metrics.items()}
        out.update({"time/compute_s": time.perf_counter() - t0, "learner/groups": self.groups,
                    "learner/critic_steps": self.critic_steps, "learner/actor_steps": self.actor_steps,
                    "learner/actor_updated": float(acted)})
        return out

    def actor_numpy_state(self, dtype: str = "float32") -> dict[str, np.ndarray]:
        """The published actor's weights (the average's, where kept) as numpy (not torch: RESEARCH.md), sent as
        ``dtype`` (core/wire.py): in float32 on the CPU views of the live parameters, which the caller must copy
        before the next update (Ray's ``.remote()`` serialises its arguments as it is called); host copies
        otherwise."""
        published = self.average.model if self.average is not None else self.actor
        return encode(published.state_dict(), dtype)

    # -- checkpoints ----------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"critic": self.critic.state_dict(), "target": self.target.state_dict(),
                "actor": self.actor.state_dict(), "opt_critic": self.opt_critic.state_dict(),
                "opt_actor": self.opt_actor.state_dict(), "generator": self.generator.get_state(),
                "counters": {"critic_steps": self.critic_steps, "actor_steps": self.actor_steps,
                             "groups": self.groups},
                **({"actor_average": self.average.model.state_dict()} if self.average is not None else {})}

    def load_state_dict(self, state: dict) -> None:
        # Optimiser state is loaded by reference: copy, or two learners would share their moments.
        state = copy.deepcopy(state)
        self.critic.load_state_dict(state["critic"])
        self.target.load_state_dict(state["target"])
        self.actor.load_state_dict(state["actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        if self.average is not None:  # a checkpoint of a run without one: the average starts at the actor
            self.average.model.load_state_dict(state.get("actor_average", state["actor"]))
        if "generator" in state and process_rank() == 0:  # rank 0's stream; older checkpoints have none
            self.generator.set_state(state["generator"])
        self.policy_updated()  # checkpoints fall between groups: the copy equals the actor there
        c = state["counters"]
        self.critic_steps, self.actor_steps, self.groups = int(c["critic_steps"]), int(c["actor_steps"]), int(c["groups"])
