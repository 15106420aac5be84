"""SPEC §5 comparison variants: their losses, the learner's mechanics under each, and the named config edits.

Plain torch, no Ray, tiny networks: seconds. Actor calls are counted by
wrapping ``predict_chunk`` (the velocity net's one entry point), never mocked.
"""

import dataclasses

import numpy as np
import pytest
import torch

from rapolicy_ray.policy.critic import Critic, CriticConfig, make_target
from rapolicy_ray.learner.learner import Learner, LearnerConfig, to_torch
from rapolicy_ray.method.losses import (LossConfig, actor_loss, advantage_weights, bc_loss, flow_matching_actor_loss,
                                 gaussian_log_prob, predicted_action_q_target, q_loss, q_target)
from rapolicy_ray.method.flow_matching import flow_matching_loss
from rapolicy_ray.policy.actor import FlowActor, flow_matching_prediction
from rapolicy_ray.policy.config import ActorConfig
from rapolicy_ray.policy.expo import ExpoActor
from rapolicy_ray.policy.gaussian import GaussianActor
from rapolicy_ray.objectives.weighted import Weighted
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import Dims, Episode
from rapolicy_ray.rollout.worker import RolloutWorker
from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import VARIANTS, apply_variant

F, P, H, A, B = 6, 4, 3, 2, 16
CFG = LossConfig()
SMALL = {"critic": CriticConfig(hidden=32, chunk_hidden=16), "lr": 3e-3, "batch_size": B, "critic_updates": 4,
         "actor_updates": 2, "critic_warmup": 6}


def make_actor(seed=0):
    torch.manual_seed(seed)
    return FlowActor(F, P, H, A, ActorConfig(hidden=32, blocks=1, time_dim=8))


def learner_for(variant: str) -> Learner:
    """The variant's learner on tiny networks; a baseline with a policy of its own (hil-serl) gets that actor."""
    cfg = apply_variant(TrainConfig(learner=LearnerConfig(**SMALL)), variant)
    actor = make_actor()
    if cfg.start_actor is not None:  # the test's chunks (H), the actor's kind, tiny
        torch.manual_seed(0)
        small = dataclasses.replace(cfg.start_actor, hidden=32, blocks=1, time_dim=8, chunk_len=None)
        actor = (ExpoActor(F, P, H, A, small, cfg.learner.critic) if small.kind == "expo"
                 else GaussianActor(F, P, H, A, small))
    return Learner(actor, F, P, cfg.learner, seed=0)


def sample_like(rng, n, batch=B, demo=0.5):
    """(n, batch, ...) batches with every column ``ReplayBuffer.sample`` returns; the first rows are demo rows."""
    shape = (n, batch)
    is_demo = np.zeros(shape, bool)
    is_demo[:, :int(batch * demo)] = True
    f32 = np.float32
    return {"features": rng.standard_normal((*shape, F)).astype(np.float16),
            "proprio": rng.standard_normal((*shape, P)).astype(f32),
            "actions": rng.uniform(-1, 1, (*shape, H, A)).astype(f32),
            "latents": rng.standard_normal((*shape, H, A)).astype(f32),
            "chunk_return": np.where(rng.random(shape) < 0.3, 10.0, 0.0).astype(f32),
            "done": rng.random(shape) < 0.3,
            "next_features": rng.standard_normal((*shape, F)).astype(np.float16),
            "next_proprio": rng.standard_normal((*shape, P)).astype(f32),
            "intervened": is_demo[..., None] & (rng.random((*shape, H)) < 0.5),
            "policy_version": np.zeros(shape, np.int64), "step": np.zeros(shape, np.int32),
            "episode_id": np.zeros(shape, np.int64), "task_id": np.zeros(shape, np.int16),
            "robot_id": np.zeros(shape, np.int16), "success": np.zeros(shape, bool),
            "length": np.full(shape, 100, np.int32), "seed": np.zeros(shape, np.int64), "is_demo": is_demo}


def one(batches, i=0):
    return to_torch({k: v[i] for k, v in batches.items()})


def count_calls(actor: FlowActor, log: list) -> None:
    """Record (features, rows) of every velocity-net evaluation of ``actor``, then run it."""
    inner = actor.predict_chunk

    def counted(features, proprio, x, tau):
        log.append((features.detach().clone(), x.shape[0]))
        return inner(features, proprio, x, tau)

    actor.predict_chunk = counted


def params(module):
    return [p.detach().clone() for p in module.parameters()]


def changed(before, module) -> bool:
    return not all(torch.equal(a, b) for a, b in zip(before, module.parameters()))


@pytest.fixture
def nets():
    torch.manual_seed(0)
    critic = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16))
    return critic, make_target(critic), make_actor(1)


@pytest.fixture
def batch():
    return one(sample_like(np.random.default_rng(0), 1))


# -- the batch fixture is what the replay hands out -------------------------------------------------
def test_synthetic_batches_have_the_replay_sample_columns():
    dims = Dims(F, P, H, A)
    buf = ReplayBuffer(dims, None, seed=0)
    rng = np.random.default_rng(0)
    for intervened in (False, True):
        t = 4
        buf.add_episode(Episode(
            features=rng.standard_normal((t, F)).astype(np.float16), proprio=np.zeros((t, P), np.float32),
            actions=np.zeros((t, H, A), np.float32), latents=np.zeros((t, H, A), np.float32),
            chunk_return=np.zeros(t, np.float32), done=np.zeros(t, bool),
            next_features=np.zeros((t, F), np.float16), next_proprio=np.zeros((t, P), np.float32),
            intervened=np.full((t, H), intervened), policy_version=np.zeros(t, np.int64),
            step=np.arange(t, dtype=np.int32), length=t * H))
    buf.begin_group()
    real, ours = buf.sample(2, 8), sample_like(rng, 2, 8)
    assert real["is_demo"].any() and set(real) == set(ours)
    for k in real:
        assert real[k].shape == ours[k].shape and real[k].dtype == ours[k].dtype, k


# -- losses: values and gradient isolation ----------------------------------------------------------
def test_flow_matching_loss_without_weights_is_the_sft_loss_unchanged(batch):
    actor = make_actor()
    f, p, a = batch["features"], batch["proprio"], batch["actions"]
    got = flow_matching_loss(actor, f, p, a, generator=torch.Generator().manual_seed(5))
    # The SFT loss as it was written before the variants (same draws, same order).
    g = torch.Generator().manual_seed(5)
    z = torch.randn(a.shape, generator=g, dtype=a.dtype)
    uniform = torch.rand(B, generator=g)
    grid = torch.randint(0, 1, (B,), generator=g).float()
    tau = torch.where(torch.rand(B, generator=g) < 0.5, grid, uniform)
    x = (1 - tau[:, None, None]) * z + tau[:, None, None] * a
    assert torch.equal(got, ((actor.predict_chunk(f, p, x, tau) - a) ** 2).mean())
    ones = flow_matching_loss(actor, f, p, a, generator=torch.Generator().manual_seed(5), weights=torch.ones(B))
    assert torch.allclose(ones, got, rtol=1e-6)


def test_flow_matching_actor_loss_touches_only_the_actor(nets, batch):
    critic, target, actor = nets
    f, p, a = batch["features"], batch["proprio"], batch["actions"]
    w = advantage_weights(target.q_lower(f, p, a), critic.v(f, p), CFG.beta, CFG.weight_clip)
    a_hat = flow_matching_prediction(actor, f, p, a, torch.Generator().manual_seed(0))
    flow_matching_actor_loss(w, a_hat, a).backward()
    assert all(q.grad is not None and q.grad.abs().sum() > 0 for q in actor.parameters())
    assert all(q.grad is None for q in critic.parameters()) and all(q.grad is None for q in target.parameters())


def test_flow_matching_actor_loss_weighs_each_chunk():
    pred, a = torch.zeros(2, H, A), torch.ones(2, H, A)
    pred[1] = 1.0  # chunk 1 is exact, chunk 0 has error 1 per entry
    assert float(flow_matching_actor_loss(torch.tensor([3.0, 1.0]), pred, a)) == pytest.approx(1.5)
    assert float(flow_matching_actor_loss(torch.tensor([1.0, 3.0]), pred, a)) == pytest.approx(0.5)


def test_bc_loss_touches_only_the_actor_and_only_through_demo_rows(nets, batch):
    critic, target, actor = nets
    f, p, a, demo = batch["features"], batch["proprio"], batch["actions"], batch["is_demo"]
    a_hat = flow_matching_prediction(actor, f, p, a, torch.Generator().manual_seed(0))
    a_hat.retain_grad()
    bc_loss(a_hat, a, demo).backward()
    assert all(q.grad is not None and q.grad.abs().sum() > 0 for q in actor.parameters())
    assert all(q.grad is None for q in critic.parameters()) and all(q.grad is None for q in target.parameters())
    rows = a_hat.grad.flatten(1).abs().sum(1) > 0
    assert torch.equal(rows, demo.bool())
    assert float(bc_loss(a_hat, a, torch.zeros(B)).detach()) == 0.0


def test_predicted_action_target_carries_no_gradient(nets, batch):
    critic, target, actor = nets
    b = batch
    a_next = actor.sample(b["next_features"], b["next_proprio"], torch.randn(B, H, A), 1)
    q_next = torch.minimum(*critic.q(b["next_features"], b["next_proprio"], a_next))  # even an online critic
    assert q_next.requires_grad
    y = predicted_action_q_target(b["chunk_return"], b["done"], q_next, CFG.chunk_discount(H))
    assert not y.requires_grad
    assert torch.allclose(y, q_target(b["chunk_return"], b["done"], q_next.detach(), CFG.chunk_discount(H)))
    assert torch.equal(y[b["done"] == 1], b["chunk_return"][b["done"] == 1])
    q_loss(critic.q(b["features"], b["proprio"], b["actions"]), y).backward()
    assert all(q.grad is None for q in actor.parameters()) and all(q.grad is None for q in target.parameters())
    assert critic.v_head[0].weight.grad is None  # only the Q side learns from y_Q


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
    assert cfg.learner.flow_steps == steps and (cfg.rollout.flow_steps or 1) == steps
    learner = Learner(make_actor(), F, P, cfg.learner)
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


def test_flow_matching_actor_uses_fresh_noise_not_the_stored_latent():
    learner = learner_for("flow-matching-actor")
    b = one(sample_like(np.random.default_rng(4), 1))
    state = learner.generator.get_state()
    loss, _ = learner.objective.loss(learner.models, b)
    # The same weighted squared error at the stored latent (tau = 0, x = z_t) is another number.
    with torch.no_grad():
        w = advantage_weights(learner.target.q_lower(b["features"], b["proprio"], b["actions"]),
                              learner.critic.v(b["features"], b["proprio"]), CFG.beta, CFG.weight_clip)
        stored = flow_matching_actor_loss(w, learner.actor.sample(b["features"], b["proprio"], b["latents"], 1),
                                          b["actions"])
    assert abs(float(loss.detach()) - float(stored)) > 1e-3 * float(stored)
    # The stored latents do not enter: replacing them changes nothing, while rapolicy's loss moves.
    other = {**b, "latents": torch.randn_like(b["latents"])}
    learner.generator.set_state(state)
    assert torch.equal(learner.objective.loss(learner.models, other)[0], loss)
    rap = learner_for("rapolicy")
    assert not torch.equal(rap.objective.loss(rap.models, b)[0], rap.objective.loss(rap.models, other)[0])


def test_hg_dagger_ignores_non_demo_rows():
    learner = learner_for("hg-dagger")
    b = one(sample_like(np.random.default_rng(5), 1))
    demo = b["is_demo"].bool()
    state = learner.generator.get_state()
    loss, _ = learner.objective.loss(learner.models, b)
    other = dict(b)
    other["actions"] = torch.where(demo[:, None, None], b["actions"], -b["actions"])
    other["chunk_return"] = b["chunk_return"] + 10.0
    other["latents"] = torch.randn_like(b["latents"])
    learner.generator.set_state(state)
    assert torch.equal(learner.objective.loss(learner.models, other)[0], loss)
    moved = dict(b, actions=torch.where(demo[:, None, None], -b["actions"], b["actions"]))
    learner.generator.set_state(state)
    assert not torch.equal(learner.objective.loss(learner.models, moved)[0], loss)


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
    "flow-steps-2": {"learner.flow_steps", "rollout.flow_steps"},
    "flow-steps-3": {"learner.flow_steps", "rollout.flow_steps"},
    "predicted-action-target": {"learner.q_target"},
    "flow-matching-actor": {"learner.actor_objective"},
    "hg-dagger": {"learner.actor_objective", "learner.critic_updates"},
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


def test_stored_latent_actor_loss_is_still_eq_7(batch):
    """The method's path through ``Learner.objective`` (objectives.StoredLatent) is the eq. (7) loss of test_losses, unchanged."""
    learner = learner_for("rapolicy")
    b = batch
    with torch.no_grad():
        w = advantage_weights(learner.target.q_lower(b["features"], b["proprio"], b["actions"]),
                              learner.critic.v(b["features"], b["proprio"]), CFG.beta, CFG.weight_clip)
    ref = actor_loss(w, gaussian_log_prob(b["actions"], learner.actor.sample(b["features"], b["proprio"],
                                                                             b["latents"], 1), CFG.sigma))
    assert torch.equal(learner.objective.loss(learner.models, b)[0], ref)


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
