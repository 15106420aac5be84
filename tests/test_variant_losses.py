"""The SPEC §5 variants' losses: what each touches, which rows it reads, what its target queries.

Plain torch, no Ray, tiny networks: seconds. Actor calls are counted by
wrapping ``predict_chunk`` (the velocity net's one entry point), never mocked.
"""


import numpy as np
import pytest
import torch

from rapolicy_ray.policy.critic import Critic, CriticConfig, make_target
from rapolicy_ray.method.losses import (actor_loss, advantage_weights, bc_loss, flow_matching_actor_loss,
                                        gaussian_log_prob, predicted_action_q_target, q_loss, q_target)
from rapolicy_ray.method.flow_matching import flow_matching_loss
from rapolicy_ray.policy.actor import flow_matching_prediction
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import Dims, Episode

from tests.variant_parts import BEHAVIOUR, A, B, CFG, F, H, P, learner_for, make_actor, one, sample_like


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
    y = predicted_action_q_target(b["chunk_return"], b["done"], q_next, BEHAVIOUR.chunk_discount(H))
    assert not y.requires_grad
    assert torch.allclose(y, q_target(b["chunk_return"], b["done"], q_next.detach(), BEHAVIOUR.chunk_discount(H)))
    assert torch.equal(y[b["done"] == 1], b["chunk_return"][b["done"] == 1])
    q_loss(critic.q(b["features"], b["proprio"], b["actions"]), y).backward()
    assert all(q.grad is None for q in actor.parameters()) and all(q.grad is None for q in target.parameters())
    assert critic.v_head[0].weight.grad is None  # only the Q side learns from y_Q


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


def test_stored_latent_actor_loss_is_still_eq_7(batch):
    """The method's path through ``Learner.objective`` (objectives.StoredLatent) is the eq. (7) loss of test_losses, unchanged."""
    learner = learner_for("rapolicy")
    b = batch
    with torch.no_grad():
        w = advantage_weights(learner.target.q_lower(b["features"], b["proprio"], b["actions"]),
                              learner.critic.v(b["features"], b["proprio"]), CFG.beta, CFG.weight_clip)
    ref = actor_loss(w, gaussian_log_prob(b["actions"], learner.actor.sample(b["features"], b["proprio"],
                                                                             b["latents"], 1), BEHAVIOUR.sigma))
    assert torch.equal(learner.objective.loss(learner.models, b)[0], ref)
