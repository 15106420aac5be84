"""The comparisons of SPEC §5 as named edits of a TrainConfig: same budget, seeds and operator, one change each.

Each variant is a small function ``TrainConfig -> TrainConfig`` that changes
config fields only (``LearnerConfig.actor_objective`` / ``q_target``,
``RolloutConfig.flow_steps``, ``TrainConfig.mode``); the
learner, rollout and losses read those fields, so no variant has code of its
own. ``apply_variant`` also records the name in ``TrainConfig.variant`` (the
MLflow tag). The published baselines (``baselines.py``: aloe; hil-serl and
expo-ft to come) are other algorithms, not edits of this one, and may change
several fields; ``VARIANTS`` lists them too, so every command picks them by
name (docs/BASELINES.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from ..core.choices import pick
from .baselines import BASELINES
from .train_config import TrainConfig

Variant = Callable[[TrainConfig], TrainConfig]


def rapolicy(cfg: TrainConfig) -> TrainConfig:
    """The method: stored-latent actor loss, V'(s_{t+1}) target, one Euler step, concurrent."""
    return cfg


def flow_steps(k: int) -> Variant:
    """The actor unrolls k Euler steps from z_t, at rollout and in the loss alike."""
    def variant(cfg: TrainConfig) -> TrainConfig:
        return cfg.replace(rollout=replace(cfg.rollout, flow_steps=k))  # the learner's too (Behaviour)
    variant.__doc__ = f"The actor unrolls {k} Euler steps from z_t, at rollout and in the loss alike."
    return variant


def predicted_action_target(cfg: TrainConfig) -> TrainConfig:
    """y_Q bootstraps from min_i Q'_i(s_{t+1}, a_hat_{t+1}) of the actor as of the last policy update."""
    return cfg.replace(learner=replace(cfg.learner, q_target="predicted-action"))


def flow_matching_actor(cfg: TrainConfig) -> TrainConfig:
    """ALOE-style: advantage-weighted flow matching with fresh noise instead of the stored-latent likelihood."""
    return cfg.replace(learner=replace(cfg.learner, actor_objective="flow-matching"))


def hg_dagger(cfg: TrainConfig) -> TrainConfig:
    """No reward: behaviour cloning on the demo buffer's rows (interventions and demos), from the first group.

    No critic is trained, so a group is its ``actor_updates`` BC steps alone
    (``critic_updates`` = 0: no batches sampled for a critic that does not exist).
    """
    return cfg.replace(learner=replace(cfg.learner, actor_objective="bc", critic_updates=0))


def takeover_cost(cfg: TrainConfig) -> TrainConfig:
    """Beyond the paper (issue 42, docs/DEPARTURES.md): the method with RLIF's take-over as a cost on the chunk that
    summons the operator (``LossConfig.takeover_cost``, 1.0: a tenth of a success), the sparse reward otherwise."""
    return cfg.replace(learner=replace(cfg.learner, q_target="takeover-cost"))


def takeover_cost_own(cfg: TrainConfig) -> TrainConfig:
    """takeover-cost with the cost on the policy's last whole chunk before each take-over, never on a chunk holding
    the operator's steps (issue 42, docs/DEPARTURES.md)."""
    return cfg.replace(learner=replace(cfg.learner, q_target="takeover-cost-own"))


def demo_actor(cfg: TrainConfig) -> TrainConfig:
    """Beyond the paper (issue 42, docs/DEPARTURES.md): the method's actor learns from the demo buffer only
    (``LearnerConfig.actor_demo_share`` 1.0), the critic from both halves as the method's. Why: a fresh actor
    trained offline on all of a run's rows learned 23 of 50 where its demo rows alone gave 48 (the policy's own
    past chunks anchor the actor to the policies that made them)."""
    return cfg.replace(learner=replace(cfg.learner, actor_demo_share=1.0))


#: The actor-reset variant's group: 20 of the 30 robot minutes at the paced 2 robot s a group (SPEC §8).
RESET_GROUP = 600


def actor_reset(cfg: TrainConfig) -> TrainConfig:
    """Beyond the paper (issue 42, docs/DEPARTURES.md): demo-actor, and at group 600 the actor is replaced by a
    fresh one trained on the demo buffer by the SFT recipe (``learner/reset.py``). Why: offline, a fresh actor on a
    run's demo rows ended at 45-48 of 50 where the SFT start fine-tuned on them ended at 36-44."""
    return cfg.replace(learner=replace(cfg.learner, actor_demo_share=1.0, actor_reset_group=RESET_GROUP))


#: The actor-average variant's rate per actor step: a time constant of 500 steps, 100 groups, 200 robot s (SPEC §8).
AVERAGE_RATE = 0.002


def actor_average(cfg: TrainConfig) -> TrainConfig:
    """Beyond the paper (issue 42, docs/DEPARTURES.md): the robot runs, and the run ends on, a Polyak average of the
    actor's weights (``learner/average.py``). Why: a few runs collapse in their last minutes (16, 13, then 3 of 20
    in one run's last evaluations), beyond the evaluations' binomial noise: last-iterate noise (notebook session 30)."""
    return cfg.replace(learner=replace(cfg.learner, actor_average=AVERAGE_RATE))


def fastest_autonomous(cfg: TrainConfig) -> TrainConfig:
    """Beyond the paper (issue 42, docs/DEPARTURES.md): only the successes without a take-over race for the demo
    buffer's 20 fastest (``TrainConfig.fastest_autonomous``); the interventions' chunks stay demo rows. Why: with an
    operator who inserts faster than the policy, 16-20 of the fastest 20 are rescues, whose policy chunks are the
    ones that summoned the operator (notebook session 30)."""
    return cfg.replace(fastest_autonomous=True)


def sequential(cfg: TrainConfig) -> TrainConfig:
    """The rapolicy losses in collect-then-train rounds (rapolicy_ray.distributed.sequential) instead of concurrency."""
    return cfg.replace(mode="sequential")


def sft(cfg: TrainConfig) -> TrainConfig:
    """No online learning: the starting policy, evaluated."""
    return cfg.replace(mode="none")


VARIANTS: dict[str, Variant] = {
    "rapolicy": rapolicy,
    "flow-steps-2": flow_steps(2),
    "flow-steps-3": flow_steps(3),
    "predicted-action-target": predicted_action_target,
    "flow-matching-actor": flow_matching_actor,
    "hg-dagger": hg_dagger,
    "takeover-cost": takeover_cost,
    "takeover-cost-own": takeover_cost_own,
    "demo-actor": demo_actor,
    "actor-reset": actor_reset,
    "actor-average": actor_average,
    "fastest-autonomous": fastest_autonomous,
    "sequential": sequential,
    "sft": sft,
    **BASELINES,
}


def apply_variant(cfg: TrainConfig, name: str) -> TrainConfig:
    """``cfg`` changed into the named variant, tagged with its name (a ValueError names the closest variant).

    Variants are edits of the method, so ``cfg`` must be a rapolicy config
    (or already this variant): stacking two would mislabel the run.
    """
    edit = pick(VARIANTS, name, "variant")
    if cfg.variant not in ("rapolicy", name):
        raise ValueError(f"variant {name!r} applies to a rapolicy config; this one is already {cfg.variant!r}")
    return edit(cfg.replace(variant="rapolicy")).replace(variant=name)
