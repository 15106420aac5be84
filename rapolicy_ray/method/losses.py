"""The RAPolicy losses (SPEC §4): pure functions of tensors and config, one per equation.

Equation numbers are the paper's (rapolicy-paper.tex): (1) eq:q_target,
(2) eq:q_loss, (3) eq:v_loss, (4) eq:conditional_density, (5)-(6) eq:awac_weight,
(7) eq:actor_loss. Targets and weights are returned detached; the caller
decides which networks produce which inputs, and the gradient-isolation tests
check that only the intended parameters receive gradients.

The comparison variants of SPEC §5 (the paper's ablations) add three:
``predicted_action_q_target`` (predicted-action bootstrapping),
``flow_matching_actor_loss`` (ALOE-style advantage-weighted flow matching) and
``bc_loss`` (HG-DAgger behaviour cloning); the published baselines (docs/BASELINES.md) two more,
``sac_actor_loss`` and ``sac_temperature_loss`` (HIL-SERL's soft actor-critic).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class Behaviour:
    """How the recorded chunks were made, which the learner must use too (SPEC §4): one value each, held by the
    rollout's config (``TrainConfig.rollout``) and handed to the Learner by the Builder."""

    #: Std of the exploration noise eps, normalised action units, and so of the likelihood of eq. (4). 0.02, not the
    #: SPEC's 0.1: for no learner on either task measured lower than at 0.1, for some higher (docs/RESULTS.md §7,
    #: docs/DEPARTURES.md); every headline cell ran at it. The defaults here are the run's (RolloutConfig's).
    sigma: float = 0.02
    #: Per-step discount of a chunk's return; the chunk discount is gamma_step ** H.
    gamma_step: float = 0.99
    #: Euler steps of the actor, at rollout and in the losses (None: the actor's own; 1: the method; 2, 3: ablations).
    flow_steps: int | None = None

    def __post_init__(self) -> None:
        bad = [f"{name}={getattr(self, name)} (must be {rule})" for name, ok, rule in (
            ("sigma", self.sigma >= 0, ">= 0"), ("gamma_step", 0 < self.gamma_step <= 1, "in (0, 1]"),
            ("flow_steps", self.flow_steps is None or self.flow_steps >= 1, "None or >= 1")) if not ok]
        if bad:
            raise ValueError(f"rollout: {'; '.join(bad)}")

    def chunk_discount(self, horizon: int) -> float:
        return self.gamma_step ** horizon


#: The scales ``LossConfig.advantage_scale`` may name.
ADVANTAGE_SCALES = ("raw", "batch-std")


@dataclass(frozen=True)
class LossConfig:
    """Constants of the losses (SPEC §4 defaults); the likelihood's sigma and the discount are the rollout's
    (``Behaviour``)."""

    #: Expectile of the V loss.
    expectile: float = 0.7
    #: Temperature of the advantage weights.
    beta: float = 0.5
    #: Clip of the log weight: w = exp(clip(A / beta, -c, c)).
    weight_clip: float = 3.0
    #: Likelihood of a recorded entry at the action bound as the clipped Gaussian's mass there (eq. 4, censored).
    clip_aware: bool = True
    #: EMA rate of the target networks V' and Q'.
    ema: float = 0.005
    #: The cost of a chunk that summons the operator, in units of the success reward's 10: read only by the
    #: "takeover-cost" critic target (a variant beyond the paper, docs/DEPARTURES.md); the method has none.
    takeover_cost: float = 1.0
    #: The scale A is weighed on: "raw" (eqs. 5-6, the method) or "batch-std", (A - mean) / std over the batch
    #: before / beta (the AWR practice; a variant beyond the paper, docs/DEPARTURES.md).
    advantage_scale: str = "raw"

    def __post_init__(self) -> None:
        bad = [f"{name}={getattr(self, name)} (must be {rule})" for name, ok, rule in (
            ("expectile", 0 < self.expectile < 1, "in (0, 1)"), ("beta", self.beta > 0, "> 0"),
            ("weight_clip", self.weight_clip > 0, "> 0"), ("ema", 0 < self.ema <= 1, "in (0, 1]"),
            ("takeover_cost", self.takeover_cost >= 0, ">= 0"),
            ("advantage_scale", self.advantage_scale in ADVANTAGE_SCALES, f"one of {', '.join(ADVANTAGE_SCALES)}"))
            if not ok]
        if bad:
            raise ValueError(f"LossConfig: {'; '.join(bad)}")


def q_target(chunk_return: torch.Tensor, done: torch.Tensor, v_next_target: torch.Tensor,
             chunk_discount: float) -> torch.Tensor:
    """Eq. (1): y_Q = R_t + (1 - d_t) * gamma * V'(s_{t+1}), detached.

    Bootstraps only from the target value of the recorded next state: no action
    of the current actor is needed (replay anchoring).
    """
    return (chunk_return + (1.0 - done) * chunk_discount * v_next_target).detach()


def takeover_cost_return(chunk_return: torch.Tensor, summons: torch.Tensor, cost: float) -> torch.Tensor:
    """RLIF's take-over as a cost on eq. (1)'s reward (Luo et al. 2024; a variant beyond the paper): R_t - c on a
    chunk that summons the operator (``replay.takeovers``), R_t on every other, detached."""
    return (chunk_return - cost * summons.to(chunk_return.dtype)).detach()


def q_loss(qs: Sequence[torch.Tensor], y: torch.Tensor) -> torch.Tensor:
    """Eq. (2): L_Q = 1/2 * sum_i E[(Q_i(s_t, a_t^b) - y_Q)^2] for the two heads; 1/K sum_i for K heads."""
    y = y.detach()
    return sum(((q - y) ** 2).mean() for q in qs) / len(qs)


def v_loss(q_min_target: torch.Tensor, v: torch.Tensor, expectile: float) -> torch.Tensor:
    """Eq. (3): delta = min_i Q'_i(s_t, a_t^b) - V(s_t); L_V = E[|tau - 1(delta < 0)| delta^2]."""
    delta = q_min_target.detach() - v
    weight = torch.abs(expectile - (delta < 0).float())
    return (weight * delta ** 2).mean()


def advantage_weights(q_min_target: torch.Tensor, v: torch.Tensor, beta: float, clip: float) -> torch.Tensor:
    """Eqs. (5)-(6): A_t = min_i Q'_i(s_t, a_t^b) - V(s_t); w_t = exp(clip(A_t / beta, -c, c)), detached."""
    adv = (q_min_target - v).detach()
    return torch.exp(torch.clamp(adv / beta, -clip, clip))


def batch_standardised(adv: torch.Tensor) -> torch.Tensor:
    """(A - mean) / std over the batch, detached (a variant's scale for eq. 6's weights; the AWR practice): the
    weights then spread alike whatever the critic's scale, which the perfect operator leaves near 0.08."""
    adv = adv.detach()
    return (adv - adv.mean()) / adv.std().clamp(min=1e-6)


def gaussian_log_prob(behaviour_chunk: torch.Tensor, predicted_chunk: torch.Tensor, sigma: float,
                      mask: torch.Tensor | None = None, clip_aware: bool = False) -> torch.Tensor:
    """Eq. (4): log p(a^b | s, z) = -1/2 e^T Sigma^-1 e - 1/2 log det(2 pi Sigma), Sigma = sigma^2 I.

    e = a^b - F_theta(s, z) over the chunk's (H, A) entries; returns (B,).
    ``mask`` (B, H): only the steps that ran count (a chunk's steps after the
    episode ended were never executed). ``clip_aware``: the robot executed
    clip(F + eps, -1, 1), so a recorded entry at the bound has the likelihood
    P(F + eps >= 1) (or <= -1), the censored Gaussian, instead of the density
    at the bound, which would pull a saturated F back inside every update.
    """
    e = behaviour_chunk - predicted_chunk
    dens = -0.5 * e ** 2 / sigma ** 2 - 0.5 * math.log(2 * math.pi * sigma ** 2)
    if clip_aware:
        upper, lower = behaviour_chunk >= 1.0 - 1e-6, behaviour_chunk <= -1.0 + 1e-6
        dens = torch.where(upper, torch.special.log_ndtr((predicted_chunk - 1.0) / sigma), dens)
        dens = torch.where(lower, torch.special.log_ndtr((-1.0 - predicted_chunk) / sigma), dens)
    if mask is not None:
        dens = dens * mask[..., None].to(dens.dtype)
    return dens.flatten(1).sum(1)


def actor_loss(weights: torch.Tensor, log_prob: torch.Tensor) -> torch.Tensor:
    """Eq. (7): L_actor = -E[w_t log p_theta(a_t^b | s_t, z_t)], weights detached."""
    return -(weights.detach() * log_prob).mean()


def predicted_action_q_target(chunk_return: torch.Tensor, done: torch.Tensor, q_min_next_target: torch.Tensor,
                              chunk_discount: float) -> torch.Tensor:
    """Ablation target (paper: "Predicted-Action Bootstrapping"), eq. (1) with a predicted next action.

    y_Q = R_t + (1 - d_t) * gamma * min_i Q'_i(s_{t+1}, a_hat_{t+1}), where
    a_hat_{t+1} is the current actor's noise-free chunk at the recorded next
    state (one Euler step from a fresh z); the caller computes
    ``q_min_next_target`` from it. Detached: no gradient reaches the actor or
    the critic. Same backup as eq. (1), only the bootstrap value differs.
    """
    return q_target(chunk_return, done, q_min_next_target, chunk_discount)


def chunk_sq_error(predicted_chunk: torch.Tensor, behaviour_chunk: torch.Tensor,
                   mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean squared error per chunk over its (H, A) entries, only the steps that ran where ``mask`` (B, H): (B,)."""
    sq = (predicted_chunk - behaviour_chunk) ** 2
    if mask is None:
        return sq.flatten(1).mean(1)
    m = mask[..., None].to(sq.dtype).expand_as(sq)
    return (sq * m).flatten(1).sum(1) / m.flatten(1).sum(1).clamp(min=1.0)


def flow_matching_actor_loss(weights: torch.Tensor, predicted_clean: torch.Tensor,
                             behaviour_chunk: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Ablation actor loss (paper: "Flow-Matching Updates", ALOE): L = E[w_t ||a_hat(x_tau, tau) - a_t^b||^2].

    The advantage-weighted flow-matching objective in the actor's
    x-prediction form (``method.flow_matching.flow_matching_loss``): ``predicted_clean``
    is a_hat at x_tau = (1 - tau) z + tau a_t^b for a FRESH z ~ N(0, I) and a
    random tau (``policy.actor.flow_path``), not the stored latent z_t. The
    weights w_t are eqs. (5)-(6), detached. ||.||^2 is averaged over the chunk's
    entries, as in SFT, so w = 1 gives the SFT loss.
    """
    return (weights.detach() * chunk_sq_error(predicted_clean, behaviour_chunk, mask)).mean()


def bc_loss(predicted_clean: torch.Tensor, behaviour_chunk: torch.Tensor, is_demo: torch.Tensor,
            mask: torch.Tensor | None = None) -> torch.Tensor:
    """HG-DAgger (Kelly et al. 2019) behaviour cloning: the SFT flow-matching loss on demo-buffer rows only.

    E_{rows with is_demo}[||a_hat(x_tau, tau) - a_t^b||^2] (interventions and
    demos), ``predicted_clean`` as in ``flow_matching_actor_loss``; no reward,
    no critic. Rows with is_demo False contribute nothing, to the value or the
    gradient; with no demo row the loss is 0 (the learner skips such a batch).
    """
    rows = is_demo.detach().float()
    return (rows * chunk_sq_error(predicted_clean, behaviour_chunk, mask)).sum() / rows.sum().clamp(min=1.0)


def sac_actor_loss(alpha: torch.Tensor, log_prob: torch.Tensor, q_policy: torch.Tensor) -> torch.Tensor:
    """HIL-SERL's actor loss (SAC): L_pi = E[alpha log pi(a|s) - mean_i Q_i(s, a)], a ~ pi(.|s) reparameterised.

    ``q_policy`` is the ensemble MEAN at the policy's own action (HIL-SERL's actor; its target takes the min);
    alpha is detached: the temperature has its own loss.
    """
    return (alpha.detach() * log_prob - q_policy).mean()


def sac_temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """SAC's temperature loss: L_alpha = alpha (H(pi) - H_bar) = -alpha E[log pi(a|s) + H_bar], log pi detached.

    Gradient descent raises alpha while the policy's entropy is below ``target_entropy`` (HIL-SERL: -dim / 2).
    """
    return -(log_alpha.exp() * (log_prob.detach() + target_entropy)).mean()


@torch.no_grad()
def ema_update(target: list[torch.Tensor], online: list[torch.Tensor], rate: float) -> None:
    """theta' <- (1 - rate) theta' + rate theta, after every critic step (SPEC §4), on the two models' parameter
    lists (kept by the caller: walking a module's tree at every step cost a tenth of a state group)."""
    torch._foreach_lerp_(target, online, rate)  # one call over every tensor, not one per tensor
