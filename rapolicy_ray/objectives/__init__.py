"""The methods' objectives, one object each: what an actor step minimises, what the critic bootstraps from.

Chosen by name (``LearnerConfig.actor_objective``, ``LearnerConfig.q_target``); the Learner calls them
through ``base.ActorObjective`` and ``base.CriticTarget`` and knows none of them by name. A new method is
a new file here and a line in one of the tables below. Imports: losses, the actor and the critic; never
Ray, MLflow or the simulator.
"""

from .aloe import PolicyAdvantageFlowMatching
from .base import ActorObjective, CriticTarget, Models
from .behaviour_cloning import BehaviourCloning
from .expo import EditedFlow
from .flow_matching import FlowMatching
from .sac import SoftActorCritic
from .stored_latent import StoredLatent
from .targets import PredictedAction, RecordedNextValue, TakeoverCost, TakeoverCostOnPolicyChunk

#: Actor objectives by name: the method (eq. 7), the SPEC §5 comparisons, then the published baselines'.
ACTOR_OBJECTIVES: dict[str, type] = {"stored-latent": StoredLatent, "flow-matching": FlowMatching,
                                     "bc": BehaviourCloning, "aloe": PolicyAdvantageFlowMatching,
                                     "sac": SoftActorCritic, "expo": EditedFlow}
#: Critic targets by name: eq. 1, the predicted-action variant, then eq. 1 with the take-over as a cost (issue 42).
CRITIC_TARGETS: dict[str, type] = {"recorded-next-value": RecordedNextValue, "predicted-action": PredictedAction,
                                   "takeover-cost": TakeoverCost, "takeover-cost-own": TakeoverCostOnPolicyChunk}

#: The variant that builds each actor kind an objective may require (``actor_kind``).
_BUILT_BY = {"gaussian": "hil-serl", "expo": "expo-ft"}


def actor_mismatch(objective: str, kind: str | None) -> str | None:
    """Why ``objective`` cannot train an actor of ``kind`` (``ActorConfig.kind``), or None when it can."""
    need = getattr(ACTOR_OBJECTIVES[objective], "actor_kind", None)
    if need is None or kind == need:
        return None
    return (f"actor objective {objective!r} trains a {need} actor, not a {kind or 'user'} one: use the variant "
            f"that builds it (--variant {_BUILT_BY[need]})")


def noise_mismatch(objective: str, sigma: float) -> str | None:
    """Why ``objective`` cannot learn from a rollout of exploration noise ``sigma``, or None when it can."""
    if getattr(ACTOR_OBJECTIVES[objective], "needs_noise", False) and not sigma > 0:
        return (f"actor objective {objective!r} is a likelihood of the rollout's exploration noise (eq. 4): "
                f"rollout.sigma must be > 0, got {sigma}")
    return None


__all__ = ["actor_mismatch", "noise_mismatch", "ACTOR_OBJECTIVES", "CRITIC_TARGETS", "ActorObjective", "CriticTarget", "Models"]
