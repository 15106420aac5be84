"""SPEC §4 losses: values, and gradient isolation (only the intended parameters get gradients)."""

import math

import pytest
import torch

from rapolicy_ray.policy.critic import Critic, CriticConfig, make_target
from rapolicy_ray.method.losses import (Behaviour, LossConfig, actor_loss, advantage_weights, ema_update, gaussian_log_prob, q_loss,
                                 q_target, v_loss)
from rapolicy_ray.policy.actor import FlowActor
from rapolicy_ray.policy.config import ActorConfig

F, P, H, A, B = 12, 11, 5, 5, 16
CFG = LossConfig()
BEHAVIOUR = Behaviour()  # the rollout's sigma and discount (TrainConfig.rollout's defaults)


@pytest.fixture
def nets():
    torch.manual_seed(0)
    critic = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16))
    target = make_target(critic)
    actor = FlowActor(F, P, H, A, ActorConfig(hidden=32, blocks=1, time_dim=8))
    return critic, target, actor


@pytest.fixture
def batch():
    g = torch.Generator().manual_seed(1)
    return dict(s=torch.randn(B, F, generator=g), p=torch.randn(B, P, generator=g),
                a=torch.rand(B, H, A, generator=g) * 2 - 1, z=torch.randn(B, H, A, generator=g),
                r=(torch.rand(B, generator=g) > 0.7).float() * 10, d=(torch.rand(B, generator=g) > 0.5).float(),
                s2=torch.randn(B, F, generator=g), p2=torch.randn(B, P, generator=g))


def grads(module):
    return {n: p.grad for n, p in module.named_parameters()}


def has_grad(module, prefix=""):
    return {n: (g is not None and bool(g.abs().sum() > 0)) for n, g in grads(module).items() if n.startswith(prefix)}


def test_q_loss_touches_only_q_side_of_the_critic(nets, batch):
    critic, target, actor = nets
    y = q_target(batch["r"], batch["d"], target.v(batch["s2"], batch["p2"]), BEHAVIOUR.chunk_discount(H))
    assert not y.requires_grad
    q_loss(critic.q(batch["s"], batch["p"], batch["a"]), y).backward()
    assert all(has_grad(critic, "q1").values()) and all(has_grad(critic, "q2").values())
    assert all(has_grad(critic, "chunk").values()) and any(has_grad(critic, "backbone").values())
    assert not any(has_grad(critic, "v_head").values())
    assert all(p.grad is None for p in target.parameters()) and all(p.grad is None for p in actor.parameters())


def test_v_loss_touches_only_v_side(nets, batch):
    critic, target, actor = nets
    q_min = target.q_lower(batch["s"], batch["p"], batch["a"])
    v_loss(q_min, critic.v(batch["s"], batch["p"]), CFG.expectile).backward()
    assert all(has_grad(critic, "v_head").values()) and any(has_grad(critic, "backbone").values())
    assert not any(has_grad(critic, "q1").values()) and not any(has_grad(critic, "chunk").values())
    assert all(p.grad is None for p in target.parameters()) and all(p.grad is None for p in actor.parameters())


def test_actor_loss_touches_only_the_actor_and_weights_carry_no_gradient(nets, batch):
    critic, target, actor = nets
    w = advantage_weights(target.q_lower(batch["s"], batch["p"], batch["a"]), critic.v(batch["s"], batch["p"]),
                          CFG.beta, CFG.weight_clip)
    assert not w.requires_grad and torch.all(w <= math.exp(CFG.weight_clip) + 1e-6)
    lp = gaussian_log_prob(batch["a"], actor.sample(batch["s"], batch["p"], batch["z"], 1), BEHAVIOUR.sigma)
    actor_loss(w, lp).backward()
    assert all(p.grad is not None for p in actor.parameters())
    assert all(p.grad is None for p in critic.parameters()) and all(p.grad is None for p in target.parameters())


def test_q_target_bootstraps_only_when_not_done():
    r, v2 = torch.tensor([1.0, 1.0]), torch.tensor([5.0, 5.0])
    y = q_target(r, torch.tensor([0.0, 1.0]), v2, 0.9)
    assert torch.allclose(y, torch.tensor([1.0 + 0.9 * 5.0, 1.0]))


def test_v_loss_is_an_upper_expectile():
    q = torch.tensor([1.0, -1.0])
    v = torch.zeros(2)
    # Under-estimates (delta > 0) weigh tau, over-estimates 1 - tau.
    assert float(v_loss(q[:1], v[:1], 0.7)) == pytest.approx(0.7)
    assert float(v_loss(q[1:], v[1:], 0.7)) == pytest.approx(0.3)


def test_gaussian_log_prob_matches_torch_normal():
    a, m = torch.randn(4, H, A), torch.randn(4, H, A)
    ref = torch.distributions.Normal(m, 0.1).log_prob(a).flatten(1).sum(1)
    assert torch.allclose(gaussian_log_prob(a, m, 0.1), ref, atol=1e-3)


def test_ema_moves_targets_by_the_rate(nets):
    critic, target, _ = nets
    for p in critic.parameters():
        p.data.add_(1.0)
    before = [t.clone() for t in target.parameters()]
    ema_update(list(target.parameters()), list(critic.parameters()), 0.1)
    for b, t, o in zip(before, target.parameters(), critic.parameters()):
        assert torch.allclose(t, 0.9 * b + 0.1 * o)


def test_actor_loss_pulls_the_stored_latent_prediction_harder_for_higher_advantage(nets):
    _, _, actor = nets
    torch.manual_seed(3)
    s, p = torch.randn(1, F).repeat(2, 1), torch.randn(1, P).repeat(2, 1)
    z = torch.randn(2, H, A)           # the two stored latents
    a_b = torch.rand(2, H, A) * 2 - 1  # the two recorded chunks
    w = torch.tensor([math.exp(3.0), math.exp(-3.0)])
    opt = torch.optim.SGD(actor.parameters(), lr=1e-5)
    err0 = ((actor.sample(s, p, z, 1) - a_b) ** 2).flatten(1).sum(1).detach()
    for _ in range(30):
        # sigma 0.1 (SPEC §4): the SGD step above is sized to it (the gradient scales as 1 / sigma^2).
        loss = actor_loss(w, gaussian_log_prob(a_b, actor.sample(s, p, z, 1), 0.1))
        opt.zero_grad()
        loss.backward()
        opt.step()
    err1 = ((actor.sample(s, p, z, 1) - a_b) ** 2).flatten(1).sum(1).detach()
    gain = (err0 - err1) / err0
    assert gain[0] > 0.2 and gain[0] > 5 * gain[1].abs(), gain


def test_likelihood_ignores_the_steps_after_the_episode_ended():
    from rapolicy_ray.method.instruments import valid_steps

    a_b, pred = torch.zeros(2, 5, 3), torch.zeros(2, 5, 3, requires_grad=True)
    step, length = torch.tensor([0, 10]), torch.tensor([100, 12])  # the second chunk: 2 of 5 steps ran
    mask = valid_steps(step, length, 5)
    assert mask.sum(1).tolist() == [5, 2]
    moved = a_b.clone()
    moved[1, 2:] = 0.7  # the unexecuted proposal after the end
    assert torch.equal(gaussian_log_prob(moved, pred, 0.1, mask), gaussian_log_prob(a_b, pred, 0.1, mask))
    gaussian_log_prob(moved, pred, 0.1, mask).sum().backward()
    assert pred.grad[1, 2:].abs().sum() == 0 and pred.grad[0].abs().sum() == 0  # a_b = pred on the valid steps


def test_clip_aware_likelihood_does_not_pull_a_saturated_action_back_inside():
    """The robot ran clip(F + eps): a recorded 1.0 says F + eps >= 1; the density at 1 would drag F = 1.2 down."""
    a_b = torch.ones(1, 1, 1)
    pred = torch.full((1, 1, 1), 1.2, requires_grad=True)
    gaussian_log_prob(a_b, pred, 0.1).sum().backward()
    assert pred.grad.item() < 0  # plain Gaussian: ascent moves F towards 1
    pred.grad = None
    gaussian_log_prob(a_b, pred, 0.1, clip_aware=True).sum().backward()
    assert pred.grad.item() > 0  # censored: more mass beyond the bound, F stays out
    inside = torch.full((1, 1, 1), 0.3)
    assert torch.equal(gaussian_log_prob(inside, pred, 0.1, clip_aware=True), gaussian_log_prob(inside, pred, 0.1))


def test_instruments_monte_carlo_return_and_effective_sample_size():
    from rapolicy_ray.method.instruments import monte_carlo_return, weight_instruments

    g = monte_carlo_return(torch.tensor([95, 0, 40]), torch.tensor([100, 100, 60]), torch.tensor([1.0, 1.0, 0.0]), 0.99)
    assert torch.allclose(g, torch.tensor([10 * 0.99 ** 4, 10 * 0.99 ** 99, 0.0]))
    adv = torch.tensor([0.0, 0.0, 0.0, 0.0])
    flags = torch.tensor([True, False, True, False])
    m = weight_instruments(adv, torch.ones(4), 0.5, 3.0, flags, ~flags, flags)
    assert m["actor/weight_ess"] == pytest.approx(1.0) and m["actor/weight_clip_share"] == 0.0
    m = weight_instruments(torch.tensor([5.0, 0, 0, 0]), torch.tensor([20.0, 1, 1, 1]), 0.5, 3.0, flags, ~flags, flags)
    assert m["actor/weight_ess"] == pytest.approx(23 ** 2 / (4 * 403)) and m["actor/weight_clip_share"] == 0.25
    assert m["actor/weight_mean_demo"] == pytest.approx(10.5) and m["actor/weight_mean_operator"] == 1.0
    assert "actor/weight_mean_own" not in m  # every row here is demo or operator: left out, not NaN
