"""EXPO-FT as an objective of the same learner (docs/BASELINES.md "expo-ft"): the on-the-fly selection, what
its three losses touch, its selector following the target critic, its start around the SFT policy."""

import numpy as np
import torch

from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import apply_variant
from rapolicy_ray.policy.config import preset as policy_preset
from tests.variant_parts import B, F, H, P, A, learner_for, one, sample_like


def expo_learner():
    learner = learner_for("expo-ft")
    learner.policy_updated()  # as the train loop does at start: the selector takes Q'
    return learner


def test_expo_acts_with_the_highest_q_of_its_base_and_edited_candidates_repeatably():
    actor = expo_learner().actor
    f, p, z = torch.randn(4, F), torch.randn(4, P), torch.randn(4, H, A)
    with torch.no_grad():
        cands = actor.candidates(f, p, z)
        n = actor.config.candidates
        assert cands.shape == (4, 2 * n, H, A)
        assert torch.allclose(cands[:, 0], actor.base.sample(f, p, z).clamp(-1, 1))  # z_0 is the given z
        assert (cands[:, n:] - cands[:, :n]).abs().max() <= actor.config.edit_scale + 1e-6  # bounded edits
        q = actor.selector.q_lower(f.repeat_interleave(2 * n, 0), p.repeat_interleave(2 * n, 0),
                                   cands.flatten(0, 1)).view(4, 2 * n)
        chosen = actor.sample(f, p, z)
        assert torch.equal(chosen, cands[torch.arange(4), q.argmax(1)])
        assert torch.equal(chosen, actor.sample(f, p, z))  # the stored z gives the same candidates
        assert not torch.equal(chosen, actor.sample(f, p, torch.randn(4, H, A)))


def test_expo_loss_clones_on_good_rows_edits_toward_q_and_never_trains_a_critic():
    learner = expo_learner()
    b = one(sample_like(np.random.default_rng(6), 1))
    for good in (True, False):
        learner.actor.zero_grad(set_to_none=True)
        batch = {**b, "success": torch.zeros(B, dtype=torch.bool), "is_demo": torch.full((B,), good)}
        loss, metrics = learner.objective.loss(learner.models, batch)
        loss.backward()
        base = [q.grad for q in learner.actor.base.parameters()]
        assert any(g is not None and g.abs().sum() > 0 for g in base) == good  # BC on success / demo rows only
        assert all(q.grad is not None for q in learner.actor.edit.parameters())  # edit and its temperature
        assert all(q.grad is None for q in learner.actor.selector.parameters())
        assert all(q.grad is None for q in learner.critic.parameters())
        assert all(q.grad is None for q in learner.target.parameters())
        assert metrics["actor/bc_rows"] == float(good)


def test_expo_selector_follows_the_target_critic_and_its_target_selects_at_the_next_state():
    learner = expo_learner()
    rng = np.random.default_rng(7)
    n = learner.config.critic_updates + learner.config.actor_updates
    for _ in range(3):
        learner.update_group(sample_like(rng, n))
    target, selector = learner.target.state_dict(), learner.actor.selector.state_dict()
    assert all(torch.equal(target[k], selector[k]) for k in target)
    assert learner.actor_steps > 0
    calls = []
    frozen = learner.critic_target.frozen_actor
    inner = frozen.candidates

    def counted(features, proprio, z, steps=None):
        calls.append(features.detach().clone())
        return inner(features, proprio, z, steps)

    frozen.candidates = counted
    b = one(sample_like(rng, 1))
    learner.critic_step(b)
    assert len(calls) == 1 and torch.equal(calls[0], b["next_features"])


def test_expo_start_wraps_the_sft_flow_policy_unchanged(tmp_path):
    from rapolicy_ray.experiment.start import check_start_actor, wrap_flow_start
    from rapolicy_ray.policy.policy import Policy

    cfg = apply_variant(TrainConfig(policy_preset="debug-state"), "expo-ft")
    flow = Policy.build("plug-charger", 5, policy_preset("debug-state").policy, state_dim=10)
    flow.actor.obs_mean.add_(0.3)
    ckpt, expo = wrap_flow_start(cfg, flow, tmp_path / "start")
    back = Policy.load(ckpt)
    f, p, z = torch.randn(3, 10), torch.randn(3, 11), torch.randn(3, 5, 5)
    assert torch.equal(back.actor.base.sample(f, p, z), flow.actor.sample(f, p, z))
    assert back.config.selector == cfg.learner.critic and back.actor.config.kind == "expo"
    assert torch.equal(back.actor.edit.obs_mean[:10], flow.actor.obs_mean[:10])
    check_start_actor(cfg, back, ckpt)
