"""The critic targets y_Q: the method's V'(s_{t+1}) of the recorded next state (eq. 1), and the
"predicted-action-target" variant's min_i Q'_i(s_{t+1}, a_hat_{t+1}) of the policy as of its last update."""

from __future__ import annotations

import copy

import torch

from ..method.losses import predicted_action_q_target, q_target, takeover_cost_return
from ..policy.actor import FlowActor
from .base import Batch, Models


class RecordedNextValue:
    """y_Q = R_t + (1 - d_t) gamma V'(s_{t+1}) (eq. 1): replay anchoring, no action is ever proposed."""

    def __init__(self, actor: FlowActor):
        pass  # the policy is never queried

    def __call__(self, m: Models, b: Batch) -> torch.Tensor:
        with torch.no_grad():
            return q_target(b["chunk_return"], b["done"], m.target.v(b["next_features"], b["next_proprio"]),
                            m.discount)

    def policy_updated(self, actor: FlowActor) -> None:
        pass


class TakeoverCost:
    """y_Q = R_t - c 1[the chunk summons the operator] + (1 - d_t) gamma V'(s_{t+1}): eq. 1 with RLIF's take-over
    as a cost (c = ``LossConfig.takeover_cost``), so a chunk that brings the operator in is worth less than one that
    does not even where the rescue then succeeds; still replay-anchored (no action is proposed). The chunk charged
    is the one in which the take-over begins, or the one before where it begins at a decision's first step
    (``replay.takeovers``' ``summons``)."""

    #: The batch column that marks the chunks charged.
    column = "summons"

    def __init__(self, actor: FlowActor):
        pass  # the policy is never queried

    def __call__(self, m: Models, b: Batch) -> torch.Tensor:
        if self.column not in b:
            raise ValueError(f"the {type(self).__name__} target needs the batch's {self.column!r} column, which "
                             "ReplayBuffer.sample adds; a hand-made batch must carry it too")
        with torch.no_grad():
            reward = takeover_cost_return(b["chunk_return"], b[self.column], m.losses.takeover_cost)
            return q_target(reward, b["done"], m.target.v(b["next_features"], b["next_proprio"]), m.discount)

    def policy_updated(self, actor: FlowActor) -> None:
        pass


class TakeoverCostOnPolicyChunk(TakeoverCost):
    """The take-over cost on the policy's last whole chunk before the take-over (``summons_own``), never on a chunk
    that holds the operator's steps: most take-overs begin inside a chunk, and charging that chunk lowers the weight
    of the correction the actor learns from it (the first variant's instruments, session 27)."""

    column = "summons_own"


def frozen_copy(actor: FlowActor) -> FlowActor:
    """A copy of the actor that never takes gradients (the predicted-action target's policy)."""
    copy_ = copy.deepcopy(actor).eval()
    for p in copy_.parameters():
        p.requires_grad_(False)
    return copy_


class PredictedAction:
    """y_Q from min_i Q'_i(s_{t+1}, a_hat_{t+1}); a_hat from a frozen copy of the actor, refreshed after every
    policy update (SPEC §5), so a_hat is "cached" between updates and z is fresh per batch."""

    def __init__(self, actor: FlowActor):
        self.frozen_actor = frozen_copy(actor)

    def __call__(self, m: Models, b: Batch) -> torch.Tensor:
        nf, np_ = b["next_features"], b["next_proprio"]
        with torch.no_grad():
            z = torch.randn(b["actions"].shape, generator=m.generator, dtype=b["actions"].dtype).to(m.device)
            # The noise-free chunk the policy would execute at s_{t+1} (rollout clips to the action box).
            a_next = self.frozen_actor.sample(nf, np_, z, m.flow_steps).clamp(-1.0, 1.0)
            return predicted_action_q_target(b["chunk_return"], b["done"], m.target.q_lower(nf, np_, a_next),
                                             m.discount)

    def policy_updated(self, actor: FlowActor) -> None:
        self.frozen_actor.load_state_dict(actor.state_dict())
