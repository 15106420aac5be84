"""The two small interfaces a method implements, and the models they may use.

An actor objective is what an actor step minimises; a critic target is what the
critic's Q regresses to (y_Q). A method of SPEC §5 is one of each, chosen by name
in ``LearnerConfig``; the Learner calls them only through these interfaces.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from ..policy.critic import Critic
from ..method.losses import LossConfig
from ..policy.actor import FlowActor

Batch = dict[str, torch.Tensor]


@dataclass
class Models:
    """What an objective may read: the live actor and critic, the EMA target, the variants' noise source."""

    actor: FlowActor
    critic: Critic
    target: Critic
    #: Fresh noise of the variants (flow-matching z and tau, predicted-action z), apart from torch's global RNG.
    generator: torch.Generator
    losses: LossConfig
    #: Euler steps of the actor in the loss and at s_{t+1} (1: the method): the rollout's (Behaviour).
    flow_steps: int
    device: torch.device
    #: The discount between chunks, gamma = gamma_step^H (SPEC §4).
    discount: float
    #: The rollout's exploration noise: the likelihood's sigma of eq. (4) (Behaviour.sigma).
    sigma: float
    #: The per-step discount of a chunk's return (Monte-Carlo returns of the instruments).
    gamma_step: float


class ActorObjective(Protocol):
    """An actor loss. ``trains_critic`` False: the method has no critic (no critic steps, no warm-up)."""

    trains_critic: bool
    #: Why a method without a critic ignores the critic's settings (for the config's error); "" otherwise.
    no_critic_reason: str

    def usable_rows(self, b: Batch) -> float | None:
        """Rows of ``b`` this objective learns from; None: every batch is usable (no check across ranks)."""

    def loss(self, m: Models, b: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss of one batch (with gradient to the actor only) and its metrics."""

    # Optional: ``policy_updated(m: Models) -> None``, called after each group's actor updates (and at start
    # and restore) before the critic target refreshes its copy of the actor (EXPO-FT's selector takes Q' here).


class WithCritic:
    """What the objectives that train a critic share (the weighted ones, SAC, EXPO): every batch is usable."""

    trains_critic = True
    no_critic_reason = ""

    def usable_rows(self, b: Batch) -> float | None:
        return None


class CriticTarget(Protocol):
    """y_Q of eq. 1 (or a variant's), detached. Constructed from the actor (a target may query the policy)."""

    def __call__(self, m: Models, b: Batch) -> torch.Tensor:
        ...

    def policy_updated(self, actor: FlowActor) -> None:
        """Called after each group's actor updates (and at start and restore): a target that queries the
        policy takes its new weights here."""
