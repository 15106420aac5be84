"""Learner update groups without Ray: warm-up, critic signal, advantage-weighted actor improvement."""

import numpy as np
import torch

from rapolicy_ray.policy.critic import CriticConfig
from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.policy.actor import FlowActor
from rapolicy_ray.policy.config import ActorConfig

F, P, H, A = 4, 3, 3, 2


def make_learner(**changes):
    torch.manual_seed(0)
    actor = FlowActor(F, P, H, A, ActorConfig(hidden=32, blocks=1, time_dim=8))
    cfg = LearnerConfig(critic=CriticConfig(hidden=32, chunk_hidden=16), lr=3e-3, batch_size=64,
                        critic_warmup=40, **changes)
    return Learner(actor, F, P, cfg)


GOOD, BAD = np.full((H, A), 0.6, np.float32), np.full((H, A), -0.6, np.float32)


def bandit_batches(rng, n, batch):
    """One-decision episodes: the same states, a good chunk (reward 10) or a bad one (0)."""
    good = rng.random((n, batch)) < 0.5
    feats = np.tile(np.array([1.0, 0.0, 0.5, -0.5], np.float16), (n, batch, 1))
    return {"features": feats, "proprio": np.zeros((n, batch, P), np.float32),
            "actions": np.where(good[..., None, None], GOOD, BAD) + rng.normal(0, 0.05, (n, batch, H, A)).astype(np.float32),
            "latents": rng.standard_normal((n, batch, H, A)).astype(np.float32),
            "chunk_return": np.where(good, 10.0, 0.0).astype(np.float32), "done": np.ones((n, batch), bool),
            "next_features": feats, "next_proprio": np.zeros((n, batch, P), np.float32)}


def test_warmup_holds_the_actor_then_updates_it():
    learner = make_learner()
    rng = np.random.default_rng(0)
    before = [p.clone() for p in learner.actor.parameters()]
    m1 = learner.update_group(bandit_batches(rng, 25, 64))
    assert m1["learner/actor_updated"] == 0.0 and "loss/actor" not in m1
    assert all(torch.equal(a, b) for a, b in zip(before, learner.actor.parameters()))
    m2 = learner.update_group(bandit_batches(rng, 25, 64))
    assert m2["learner/actor_updated"] == 1.0 and learner.actor_steps == 5 and learner.critic_steps == 40
    assert not all(torch.equal(a, b) for a, b in zip(before, learner.actor.parameters()))
    for key in ("loss/q", "loss/v", "loss/actor", "critic/v_mean", "actor/weight_mean", "time/compute_s"):
        assert np.isfinite(m2[key])


def test_critic_values_and_advantage_weighting_move_the_actor_to_the_good_chunk():
    learner = make_learner()
    rng = np.random.default_rng(1)
    for _ in range(30):
        m = learner.update_group(bandit_batches(rng, 25, 64))
    feats = torch.tensor([[1.0, 0.0, 0.5, -0.5]])
    with torch.no_grad():
        q_good = float(learner.critic.q_lower(feats, torch.zeros(1, P), torch.from_numpy(GOOD)[None]))
        q_bad = float(learner.critic.q_lower(feats, torch.zeros(1, P), torch.from_numpy(BAD)[None]))
        v = float(learner.critic.v(feats, torch.zeros(1, P)))
    assert q_good > 8 and q_bad < 2, (q_good, q_bad)
    assert 5 < v < q_good  # the 0.7-expectile of a 50:50 mix of 10 and 0
    z = torch.randn(256, H, A)
    chunk = learner.actor.sample(feats.repeat(256, 1), torch.zeros(256, P), z, 1).detach()
    dist_good = float(((chunk - torch.from_numpy(GOOD)) ** 2).mean())
    dist_bad = float(((chunk - torch.from_numpy(BAD)) ** 2).mean())
    assert dist_good < 0.25 * dist_bad, (dist_good, dist_bad)
    assert m["actor/weight_mean"] > 1.0


def test_learner_state_round_trips():
    a, b = make_learner(), make_learner()
    rng = np.random.default_rng(2)
    a.update_group(bandit_batches(rng, 25, 64))
    a.update_group(bandit_batches(rng, 25, 64))
    b.load_state_dict(a.state_dict())
    assert (b.critic_steps, b.actor_steps, b.groups) == (40, 5, 2)
    batch = bandit_batches(np.random.default_rng(3), 25, 64)
    ma, mb = a.update_group(batch), b.update_group(batch)
    assert ma["loss/q"] == mb["loss/q"] and ma["loss/actor"] == mb["loss/actor"]


def varied_batches(rng, n, batch, scale=1.0):
    b = bandit_batches(rng, n, batch)
    b["features"] = (rng.normal(0, scale, (n, batch, F)) + 2.0).astype(np.float16)
    b["proprio"] = rng.normal(0, 0.3 * scale, (n, batch, P)).astype(np.float32)
    return b


def test_restandardise_fits_the_batches_and_leaves_actor_and_critic_functions_unchanged():
    learner = make_learner()
    rng = np.random.default_rng(3)
    probe = {k: torch.from_numpy(v[0, :16].astype(np.float32)) for k, v in varied_batches(rng, 1, 16, 0.2).items()}
    f, p, a, z = probe["features"], probe["proprio"], probe["actions"], probe["latents"]
    before = (learner.actor.sample(f, p, z), learner.critic.v(f, p), learner.target.q_lower(f, p, a))
    batches = varied_batches(rng, 25, 64, scale=3.0)  # a much wider spread than the actor's statistics (0, 1)
    m = learner.restandardise(batches)
    rows = np.concatenate([batches["features"].reshape(-1, F), batches["proprio"].reshape(-1, P)], 1).astype(float)
    assert np.allclose(learner.actor.obs_mean.numpy(), rows.mean(0), atol=1e-3)
    assert np.allclose(learner.actor.obs_std.numpy(), rows.std(0, ddof=1), rtol=1e-3)
    for c in (learner.critic, learner.target):
        assert torch.equal(c.obs_mean, learner.actor.obs_mean) and torch.equal(c.obs_std, learner.actor.obs_std)
    after = (learner.actor.sample(f, p, z), learner.critic.v(f, p), learner.target.q_lower(f, p, a))
    for x, y in zip(before, after):
        assert torch.allclose(x, y, atol=1e-4), float((x - y).abs().max())
    assert m["learner/input_std_change"] > 2.0


def test_input_refit_every_restandardises_at_its_groups_only():
    learner = make_learner(input_refit_every=2)
    rng = np.random.default_rng(4)
    ms = [learner.update_group(varied_batches(rng, 25, 64, scale=1.0 + g)) for g in range(5)]
    assert ["learner/input_std_change" in m for m in ms] == [False, False, True, False, True]
    assert float(learner.actor.obs_std[0]) > 3.0  # the fifth group's spread (scale 5), not the start's 1
    assert make_learner().config.input_refit_every == 0  # off by default: the SFT statistics stay
