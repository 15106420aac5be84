"""Issue 42's actor reset (variant actor-reset, learner/reset.py): a fresh actor, the same on every worker, trained on
the demo buffer's rows by flow matching, its input statistics theirs, its optimiser new; and the configs it refuses."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import RESET_GROUP, apply_variant
from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.learner.reset import chunk_sizes, fresh_actor, fresh_weights, retrain_actor
from rapolicy_ray.policy.actor import FlowActor
from rapolicy_ray.policy.config import ActorConfig

F, P, H, A = 6, 3, 4, 2


def actor(seed: int = 0) -> FlowActor:
    torch.manual_seed(seed)
    return FlowActor(F, P, H, A, ActorConfig(hidden=32, blocks=1))


def test_fresh_weights_are_a_new_actors_the_same_for_every_seed_and_leave_torchs_stream_alone():
    a, b = actor(0), actor(1)
    before = [p.clone() for p in a.parameters()]
    state = torch.random.get_rng_state()
    fresh_weights(a, seed=5)
    fresh_weights(b, seed=5)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters()))  # every worker alike
    assert not any(torch.equal(x, y) for x, y in zip(a.parameters(), before) if x.dim() > 1)


def rows(n: int, k: int, seed: int) -> dict[str, np.ndarray]:
    """k batches of n demo rows whose chunk is a fixed function of the state (something to fit)."""
    rng = np.random.default_rng(seed)
    f = (3.0 + 2.0 * rng.standard_normal((k, n, F))).astype(np.float32)
    act = np.tanh(f[..., :A, None].repeat(H, -1).swapaxes(-1, -2) / 3.0).astype(np.float32)
    return {"features": f, "proprio": rng.standard_normal((k, n, P)).astype(np.float32), "actions": act,
            "step": np.zeros((k, n), np.int32), "length": np.full((k, n), 100, np.int32)}


def test_the_reset_fits_a_fresh_actor_to_the_demo_rows_with_their_statistics_and_a_new_optimiser():
    learner = Learner(actor(), F, P, LearnerConfig(batch_size=16, actor_reset_group=3, actor_reset_steps=120))
    learner.opt_actor.state[learner.actor_params[0]]["step"] = torch.tensor(9.0)  # moments of the old actor
    chunks = [rows(32, k, seed=i) for i, k in enumerate(chunk_sizes(120))]
    assert chunk_sizes(120) == [100, 20] and chunk_sizes(100) == [100]
    got = retrain_actor(learner, iter(chunks), 120, seed=3)
    assert got["actor/reset_steps"] == 120 and got["actor/reset_loss_last"] < 0.5 * got["actor/reset_loss_first"]
    obs = np.concatenate([chunks[0]["features"].reshape(-1, F), chunks[0]["proprio"].reshape(-1, P)], axis=1)
    assert torch.allclose(learner.actor.obs_mean, torch.from_numpy(obs.mean(0)), atol=1e-3)
    assert torch.allclose(learner.critic.obs_mean, learner.actor.obs_mean)  # the critic reads the same inputs
    assert not learner.opt_actor.state  # the old actor's Adam moments are gone
    assert not learner.actor.training


def test_the_fresh_actor_is_drawn_in_the_new_statistics_space_and_the_critic_keeps_its_function():
    """A start whose statistics are narrow (an SFT start's 10 demos) and rows four times wider: the fresh actor's
    weights are a new actor's, not rescaled by the ratio, and the critic answers as before inside the clip."""
    learner = Learner(actor(), F, P, LearnerConfig(batch_size=16, actor_reset_group=3))
    with torch.no_grad():
        for m in (learner.actor, learner.critic, learner.target):
            m.obs_std.fill_(0.5)
    first = rows(64, 1, seed=7)
    probe = (torch.full((8, F), 0.5), torch.linspace(-0.4, 0.4, 8 * P).view(8, P))  # inside both clips
    v_before = learner.critic.v(*probe).detach()
    fresh_actor(learner, first, seed=11)
    new = actor(1)
    fresh_weights(new, seed=11)
    assert all(torch.equal(x, y) for x, y in zip(learner.actor.parameters(), new.parameters()))
    assert learner.actor.obs_std.mean() > 1.0  # the rows' statistics (std about 2), not the start's 0.5
    assert torch.allclose(learner.critic.v(*probe), v_before, atol=1e-4)


def test_the_variant_and_the_configs_it_refuses():
    cfg = apply_variant(TrainConfig(), "actor-reset")
    assert (cfg.learner.actor_reset_group, cfg.learner.actor_demo_share) == (RESET_GROUP, 1.0)
    with pytest.raises(ValueError, match="actor_reset_group must be >= 0"):
        LearnerConfig(actor_reset_group=-1)
    with pytest.raises(ValueError, match="actor_reset_steps > 0"):
        LearnerConfig(actor_reset_steps=0)
    with pytest.raises(ValueError, match="mode 'sequential' has none"):
        cfg.replace(mode="sequential")
