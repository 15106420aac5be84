"""Issue 42's averaged actor (variant actor-average, learner/average.py): the weight store gets a Polyak average of
the actor's weights, the live actor learns as the method's; the average follows the input statistics, a reset and a
checkpoint; and the configs it refuses. Plain torch, tiny networks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import AVERAGE_RATE, apply_variant
from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.learner.reset import retrain_actor

from tests.variant_parts import SMALL, F, P, make_actor, one, sample_like

RATE = 0.25


def learner(rate: float = RATE) -> Learner:
    return Learner(make_actor(), F, P, LearnerConfig(**{**SMALL, "critic_warmup": 0}, actor_average=rate))


def published(lrn: Learner) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v) for k, v in lrn.actor_numpy_state().items()}


def test_the_store_gets_the_average_and_the_live_actor_learns_as_the_methods():
    avg, plain = learner(), learner(0.0)
    start = {k: v.clone() for k, v in avg.actor.state_dict().items()}
    batches = sample_like(np.random.default_rng(0), 6)
    avg.update_group(batches), plain.update_group(batches)
    live = avg.actor.state_dict()
    assert all(torch.equal(live[k], v) for k, v in plain.actor.state_dict().items())  # the average never trains it
    assert all(torch.equal(v, live[k]) for k, v in published(plain).items())  # rate 0: the live actor published
    # Two actor steps: bar = (1 - r)^2 start + r (1 - r) theta_1 + r theta_2; between the start and the live actor.
    name = "out.1.weight"
    got, s, t = published(avg)[name], start[name], live[name]
    assert not torch.allclose(got, t) and not torch.allclose(got, s)
    assert (got - s).norm() < (t - s).norm()
    assert torch.equal(published(avg)["obs_std"], live["obs_std"])


def test_the_average_keeps_its_function_when_the_statistics_move_and_restarts_at_a_reset():
    lrn = learner()
    rng = np.random.default_rng(1)
    lrn.update_group(sample_like(rng, 6))
    x = (torch.full((4, F), 0.3), torch.full((4, P), -0.2))
    z = torch.randn(4, lrn.chunk_len, lrn.action_dim, generator=torch.Generator().manual_seed(0))
    before = lrn.average.model.sample(*x, z)
    wide = sample_like(rng, 2)
    wide["features"] = (wide["features"].astype(np.float32) * 1.5).astype(np.float16)
    lrn.restandardise(wide)
    assert torch.equal(lrn.average.model.obs_std, lrn.actor.obs_std)
    assert torch.allclose(lrn.average.model.sample(*x, z), before, atol=1e-4)
    chunks = [{k: sample_like(rng, 3)[k] for k in ("features", "proprio", "actions", "step", "length")}]
    retrain_actor(lrn, iter(chunks), 3, seed=2)
    assert all(torch.equal(v, lrn.actor.state_dict()[k]) for k, v in published(lrn).items())


def test_the_average_is_checkpointed_and_an_older_checkpoint_starts_it_at_the_actor():
    a = learner()
    a.update_group(sample_like(np.random.default_rng(2), 6))
    b = learner()
    b.load_state_dict(a.state_dict())
    assert all(torch.equal(v, published(a)[k]) for k, v in published(b).items())
    older = {k: v for k, v in a.state_dict().items() if k != "actor_average"}  # a run without the average
    c = learner()
    c.load_state_dict(older)
    assert all(torch.equal(v, a.actor.state_dict()[k]) for k, v in published(c).items())
    b.actor_step(one(sample_like(np.random.default_rng(3), 1)))  # the copies own their tensors
    assert not torch.equal(published(b)["out.1.weight"], published(a)["out.1.weight"])


def test_the_variant_and_the_configs_it_refuses():
    cfg = apply_variant(TrainConfig(), "actor-average")
    assert cfg.learner.actor_average == AVERAGE_RATE
    with pytest.raises(ValueError, match=r"actor_average must be in \[0, 1\)"):
        LearnerConfig(actor_average=1.0)
    with pytest.raises(ValueError, match="mode 'sequential' runs the live actor"):
        cfg.replace(mode="sequential")
