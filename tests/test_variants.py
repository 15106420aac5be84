"""SPEC §5 comparison variants: the learner's mechanics under each, and the named config edits.

Plain torch, no Ray, tiny networks: seconds (the losses themselves: test_variant_losses.py). Actor calls
are counted by wrapping ``predict_chunk`` (the velocity net's one entry point), never mocked.
"""

import dataclasses

import numpy as np
import pytest
import torch

from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.policy.config import ActorConfig
from rapolicy_ray.objectives.weighted import Weighted
from rapolicy_ray.rollout.worker import RolloutWorker
from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import VARIANTS, apply_variant

from tests.variant_parts import (A, B, F, H, P, SMALL, changed, count_calls, learner_for, make_actor, one, params,
                                 sample_like)


# -- the learner under each variant -------------------------------------------------------------------
def test_predicted_action_critic_step_queries_the_actor_at_the_next_state_and_rapolicy_never():
    batches = sample_like(np.random.default_rng(1), 6)
    for variant, per_step in (("rapolicy", 0), ("predicted-action-target", 1)):
        learner = learner_for(variant)
        calls = []
        for actor in filter(None, (learner.actor, getattr(learner.critic_target, "frozen_actor", None))):
            count_calls(actor, calls)
        learner.critic_step(one(batches))
        assert len(calls) == per_step, variant
        for feats, rows in calls:
            assert torch.equal(feats, one(batches)["next_features"]) and rows == B
        assert all(q.grad is None for q in learner.actor.parameters())
        calls.clear()
        learner.update_group(batches)  # the warm-up group: critic steps only
        assert learner.actor_steps == 0 and len(calls) == per_step * SMALL["critic_updates"], variant


def test_predicted_action_actor_copy_is_the_policy_of_the_last_update():
    learner = learner_for("predicted-action-target")
    rng = np.random.default_rng(2)
    learner.update_group(sample_like(rng, 6))
    learner.update_group(sample_like(rng, 6))  # past the warm-up: the actor moved
    assert learner.actor_steps == 2
    live, frozen = learner.actor.state_dict(), learner.critic_target.frozen_actor.state_dict()
    assert all(torch.equal(live[k], frozen[k]) for k in live)
    assert not any(q.requires_grad for q in learner.critic_target.frozen_actor.parameters())
    before = params(learner.critic_target.frozen_actor)
    learner.actor_step(one(sample_like(rng, 1)))  # an actor step alone is not a policy update
    assert not changed(before, learner.critic_target.frozen_actor) and changed(before, learner.actor)


@pytest.mark.parametrize("variant,steps", [("rapolicy", 1), ("flow-steps-2", 2), ("flow-steps-3", 3)])
def test_flow_steps_variants_evaluate_the_velocity_net_k_times_per_sample(variant, steps):
    cfg = apply_variant(TrainConfig(learner=LearnerConfig(**SMALL)), variant)
    assert (cfg.rollout.flow_steps or 1) == steps  # one value: the learner's is the rollout's
    learner = Learner(make_actor(), F, P, cfg.learner, behaviour=cfg.rollout.behaviour)
    assert learner.models.flow_steps == steps
    calls = []
    count_calls(learner.actor, calls)
    learner.actor_step(one(sample_like(np.random.default_rng(3), 1)))
    assert [rows for _, rows in calls] == [B] * steps

    class ActorPolicy:  # the rollout's Policy.sample, on the real actor
        chunk_len, action_dim = H, A

        def sample(self, feats, prop, z, k):
            t = [torch.as_tensor(np.asarray(v, np.float32)) for v in (feats, prop, z)]
            return learner.actor.sample(*t, k).detach().numpy()

    calls.clear()
    RolloutWorker(None, ActorPolicy(), None, cfg.rollout).propose(np.zeros(F, np.float32), np.zeros(P, np.float32))
    assert [rows for _, rows in calls] == [1] * steps


@pytest.mark.parametrize("critic_updates", [0, 4])  # the variant's group shape, and bc under rapolicy's shape
def test_hg_dagger_never_trains_the_critic_and_clones_from_the_first_group(critic_updates):
    cfg = dataclasses.replace(learner_for("hg-dagger").config, critic_updates=critic_updates)
    learner = Learner(make_actor(), F, P, cfg, seed=0)
    rng = np.random.default_rng(6)
    n = critic_updates + cfg.actor_updates
    critic, target, actor = params(learner.critic), params(learner.target), params(learner.actor)
    m = learner.update_group(sample_like(rng, n))
    assert m["learner/actor_updated"] == 1.0 and learner.actor_steps == cfg.actor_updates
    assert learner.critic_steps == 0 and "loss/q" not in m and np.isfinite(m["loss/actor"])
    assert changed(actor, learner.actor)
    assert not changed(critic, learner.critic) and not changed(target, learner.target)
    assert not learner.opt_critic.state
    # Batches without any demo row: no actor step, nothing to publish.
    actor = params(learner.actor)
    m = learner.update_group(sample_like(rng, n, demo=0.0))
    assert m["learner/actor_updated"] == 0.0 and "loss/actor" not in m
    assert learner.actor_steps == cfg.actor_updates and not changed(actor, learner.actor)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_each_variant_runs_update_groups_and_moves_what_it_trains(variant):
    learner = learner_for(variant)
    cfg = learner.config
    n = cfg.critic_updates + cfg.actor_updates
    critic, target, actor = params(learner.critic), params(learner.target), params(learner.actor)
    rng = np.random.default_rng(7)
    for _ in range(3):
        m = learner.update_group(sample_like(rng, n))
        assert all(np.isfinite(v) for v in m.values()), m
    assert changed(critic, learner.critic) == cfg.trains_critic == changed(target, learner.target)
    assert changed(actor, learner.actor) and m["learner/actor_updated"] == 1.0
    assert set(m) >= ({"loss/q", "loss/v", "critic/v_mean"} if cfg.trains_critic else set())
    assert ("actor/weight_mean" in m) == isinstance(learner.objective, Weighted)
    # The critic's warm-up holds the actor for the groups before it; behaviour cloning has none.
    acting = sum(not cfg.trains_critic or g * cfg.critic_updates >= cfg.critic_warmup for g in (1, 2, 3))
    assert "loss/actor" in m and learner.actor_steps == acting * cfg.actor_updates


@pytest.mark.parametrize("variant", ["flow-matching-actor", "predicted-action-target", "hg-dagger"])
def test_variant_learner_state_round_trips(variant):
    a, b = learner_for(variant), learner_for(variant)
    rng = np.random.default_rng(8)
    n = a.config.critic_updates + a.config.actor_updates
    a.update_group(sample_like(rng, n))
    a.update_group(sample_like(rng, n))
    b.load_state_dict(a.state_dict())
    batches = sample_like(rng, n)
    ma, mb = a.update_group(batches), b.update_group(batches)
    assert ma == {**mb, "time/compute_s": ma["time/compute_s"]}


# -- the named variants ---------------------------------------------------------------------------------
EXPECTED_CHANGES = {
    "rapolicy": set(),
    "flow-steps-2": {"rollout.flow_steps"},
    "flow-steps-3": {"rollout.flow_steps"},
    "predicted-action-target": {"learner.q_target"},
    "flow-matching-actor": {"learner.actor_objective"},
    "hg-dagger": {"learner.actor_objective", "learner.critic_updates"},
    "takeover-cost": {"learner.q_target"},
    "takeover-cost-own": {"learner.q_target"},
    "demo-actor": {"learner.actor_demo_share"},
    "actor-reset": {"learner.actor_demo_share", "learner.actor_reset_group"},
    "actor-average": {"learner.actor_average"},
    "fastest-autonomous": {"fastest_autonomous"},
    "sequential": {"mode"},
    "sft": {"mode"},
    "aloe": {"learner.actor_objective", "learner.q_target", "learner.critic.ensemble", "learner.critic.aggregate"},
    "hil-serl": {"learner.actor_objective", "learner.q_target", "learner.batch_size", "learner.critic_updates",
                 "learner.actor_updates", "learner.critic_warmup", "rollout.sigma", "start_sft_steps", "offline_demos",
                 "fastest_successes", *(f"start_actor.{f.name}" for f in dataclasses.fields(ActorConfig))},
    "expo-ft": {"learner.actor_objective", "learner.q_target", "learner.critic.ensemble", "learner.critic.aggregate",
                "learner.critic.aggregate_k", "learner.actor_updates", "rollout.sigma",
                *(f"start_actor.{f.name}" for f in dataclasses.fields(ActorConfig))},
}


def test_each_variant_changes_only_its_own_fields_and_is_tagged():
    base = TrainConfig()
    assert set(VARIANTS) == set(EXPECTED_CHANGES)
    for name, fields in EXPECTED_CHANGES.items():
        cfg = apply_variant(base, name)
        diff = {k for k, v in cfg.flat().items() if base.flat().get(k) != v}
        assert diff == fields | ({"variant"} if name != "rapolicy" else set()), name
        assert cfg.variant == name and apply_variant(cfg, name) == cfg
        assert dataclasses.replace(cfg.learner) == cfg.learner  # still a valid LearnerConfig


def test_unknown_names_are_rejected_with_the_closest_valid_one():
    with pytest.raises(ValueError, match="Did you mean 'hg-dagger'"):
        apply_variant(TrainConfig(), "hg-dager")
    with pytest.raises(ValueError, match="Did you mean 'flow-matching'.*stored-latent"):
        LearnerConfig(actor_objective="flow-matchin")
    with pytest.raises(ValueError, match="Did you mean 'predicted-action'"):
        LearnerConfig(q_target="predicted_action")
    with pytest.raises(ValueError, match="Did you mean 'sequential'"):
        TrainConfig(mode="sequentail")
    with pytest.raises(ValueError, match="no effect"):
        LearnerConfig(actor_objective="bc", q_target="predicted-action")
    with pytest.raises(ValueError, match="already"):
        apply_variant(apply_variant(TrainConfig(), "hg-dagger"), "flow-steps-2")


def test_a_new_actor_objective_is_one_object_that_the_learner_runs_without_knowing_its_name(monkeypatch):
    """A method is an objective object (rapolicy_ray.objectives): registering one is all a new method needs."""
    from rapolicy_ray.objectives import ACTOR_OBJECTIVES

    class ChunkTowardZero:  # a deliberately different toy method: every chunk toward 0, no weights
        trains_critic = True
        no_critic_reason = ""

        def usable_rows(self, b):
            return None

        def loss(self, m, b):
            pred = m.actor.sample(b["features"], b["proprio"], b["latents"], m.flow_steps)
            return (pred ** 2).mean(), {"actor/toy_norm": float(pred.detach().abs().mean())}

    monkeypatch.setitem(ACTOR_OBJECTIVES, "toward-zero", ChunkTowardZero)
    learner = Learner(make_actor(), F, P, LearnerConfig(**SMALL, actor_objective="toward-zero"), seed=0)
    rng = np.random.default_rng(9)
    norms = [learner.update_group(sample_like(rng, 6)).get("actor/toy_norm") for _ in range(8)]
    assert norms[0] is None and learner.critic_steps == 8 * SMALL["critic_updates"]  # the warm-up held it back
    assert learner.actor_steps == 7 * SMALL["actor_updates"] and norms[-1] < 0.5 * norms[1]
    with pytest.raises(ValueError, match="Did you mean 'toward-zero'"):
        LearnerConfig(actor_objective="toward-zer")
