"""The published baselines (docs/BASELINES.md) as objectives of the same learner: what each loss touches,
what each critic target queries, and the ensemble critic they share. Plain torch, tiny networks: seconds."""

import dataclasses

import numpy as np
import pytest
import torch
from torch.distributions import Independent, Normal, TanhTransform, TransformedDistribution

from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import apply_variant
from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.policy.critic import Critic, CriticConfig, make_target
from rapolicy_ray.method.flow_matching import flow_matching_loss
from rapolicy_ray.method.losses import advantage_weights, q_loss, sac_actor_loss, sac_temperature_loss
from rapolicy_ray.objectives.aloe import POLICY_SAMPLES, policy_value
from rapolicy_ray.policy.config import ActorConfig
from rapolicy_ray.policy.config import preset as policy_preset
from rapolicy_ray.policy.gaussian import GaussianActor
from rapolicy_ray.policy.policy import evaluation_latent
from tests.variant_parts import (A, B, CFG, F, H, P, SMALL, count_calls, learner_for, make_actor, one,
                                 sample_like)


# -- the ensemble critic ---------------------------------------------------------------------------------
def test_two_heads_and_mean_minus_one_std_is_the_methods_minimum():
    torch.manual_seed(0)
    f, p, a = torch.randn(B, F), torch.randn(B, P), torch.rand(B, H, A) * 2 - 1
    base = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16))
    lcb = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16, aggregate="mean-minus-std"))
    lcb.load_state_dict(base.state_dict())
    q1, q2 = base.q(f, p, a)
    assert torch.equal(base.q_lower(f, p, a), torch.minimum(q1, q2))
    assert torch.allclose(lcb.q_lower(f, p, a), torch.minimum(q1, q2), atol=1e-6)
    # The method's checkpoints keep their keys: two heads are q1 and q2, nothing more.
    heads = {k.split(".")[0] for k in base.state_dict() if k.startswith("q")}
    assert heads == {"q1", "q2"}


def test_every_head_of_a_k_ensemble_learns_from_y_and_the_lower_estimate_sits_below_the_mean():
    torch.manual_seed(1)
    critic = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16, ensemble=5, aggregate="mean-minus-std"))
    target = make_target(critic)
    f, p, a = torch.randn(B, F), torch.randn(B, P), torch.rand(B, H, A) * 2 - 1
    qs = critic.q(f, p, a)
    assert len(qs) == 5
    q_loss(qs, torch.ones(B)).backward()
    for name in ("q1", "q3", "q5"):
        assert all(prm.grad is not None and prm.grad.abs().sum() > 0 for prm in getattr(critic, name).parameters())
    assert all(prm.grad is None for prm in critic.v_head.parameters())
    assert all(prm.grad is None for prm in target.parameters())
    with torch.no_grad():
        assert torch.all(critic.q_lower(f, p, a) <= torch.stack(critic.q(f, p, a)).mean(0) + 1e-6)


def test_a_bad_ensemble_is_refused_with_the_rule():
    with pytest.raises(ValueError, match="ensemble must be >= 2"):
        CriticConfig(ensemble=1)
    with pytest.raises(ValueError, match="Did you mean 'mean-minus-std'"):
        CriticConfig(aggregate="mean-minus-sd")


# -- aloe -----------------------------------------------------------------------------------------------------
def test_aloe_is_a_five_head_ensemble_evaluating_the_current_policy():
    cfg = apply_variant(TrainConfig(), "aloe")
    assert cfg.variant == "aloe" and cfg.mode == "concurrent"  # asynchronous, as the paper ran it
    assert cfg.learner.q_target == "predicted-action" and cfg.learner.actor_objective == "aloe"
    assert cfg.learner.critic.ensemble == 5 and cfg.learner.critic.aggregate == "mean-minus-std"


def test_aloe_critic_step_queries_the_policy_at_the_next_state():
    learner = learner_for("aloe")
    calls = []
    count_calls(learner.critic_target.frozen_actor, calls)
    count_calls(learner.actor, calls)
    b = one(sample_like(np.random.default_rng(1), 1))
    learner.critic_step(b)
    assert len(calls) == 1 and torch.equal(calls[0][0], b["next_features"]) and calls[0][1] == B


def test_aloe_weighs_against_the_current_policys_value_and_touches_only_the_actor():
    learner = learner_for("aloe")
    m, b = learner.models, one(sample_like(np.random.default_rng(2), 1))
    f, p, a = b["features"], b["proprio"], b["actions"]
    state = learner.generator.get_state()
    loss, metrics = learner.objective.loss(m, b)
    # The same draws by hand: V^pi from POLICY_SAMPLES fresh chunks, then the weighted flow-matching loss.
    learner.generator.set_state(state)
    v_pi = policy_value(m, f, p)
    with torch.no_grad():
        w = advantage_weights(learner.target.q_lower(f, p, a), v_pi, CFG.beta, CFG.weight_clip)
    ref = flow_matching_loss(learner.actor, f, p, a, learner.generator, weights=w, steps=1)
    assert torch.equal(loss, ref)
    assert metrics["critic/policy_value_mean"] == pytest.approx(float(v_pi.mean()))
    # V^pi is not the critic's V head: the baseline moves with the actor, V(s) does not.
    assert not torch.allclose(v_pi, learner.critic.v(f, p))
    loss.backward()
    assert all(q.grad is not None for q in learner.actor.parameters())
    assert all(q.grad is None for q in learner.critic.parameters())
    assert all(q.grad is None for q in learner.target.parameters())


def test_aloe_policy_value_averages_the_actors_clipped_chunks():
    learner = learner_for("aloe")
    m = learner.models
    f, p = torch.randn(4, F), torch.randn(4, P)
    calls = []
    count_calls(learner.actor, calls)
    learner.generator.manual_seed(3)
    v = policy_value(m, f, p)
    assert [rows for _, rows in calls] == [POLICY_SAMPLES * 4] and v.shape == (4,)
    learner.generator.manual_seed(3)
    z = torch.randn((POLICY_SAMPLES * 4, H, A), generator=learner.generator)
    chunks = learner.actor.sample(f.repeat(POLICY_SAMPLES, 1), p.repeat(POLICY_SAMPLES, 1), z, 1).clamp(-1, 1)
    q = learner.target.q_lower(f.repeat(POLICY_SAMPLES, 1), p.repeat(POLICY_SAMPLES, 1), chunks)
    assert torch.allclose(v, q.view(POLICY_SAMPLES, 4).mean(0))


def test_aloe_learner_state_round_trips_with_its_five_heads():
    cfg = apply_variant(TrainConfig(learner=LearnerConfig(**SMALL)), "aloe").learner
    a, c = Learner(make_actor(), F, P, cfg, seed=0), Learner(make_actor(), F, P, cfg, seed=0)
    rng = np.random.default_rng(8)
    n = cfg.critic_updates + cfg.actor_updates
    for _ in range(2):
        a.update_group(sample_like(rng, n))
    assert {k.split(".")[0] for k in a.state_dict()["critic"] if k.startswith("q")} == {f"q{i}" for i in range(1, 6)}
    c.load_state_dict(a.state_dict())
    batches = sample_like(rng, n)
    ma, mc = a.update_group(batches), c.update_group(batches)
    assert ma == {**mc, "time/compute_s": ma["time/compute_s"]}


# -- hil-serl ---------------------------------------------------------------------------------------------------
def gaussian(seed=0, h=H):
    torch.manual_seed(seed)
    return GaussianActor(F, P, h, A, ActorConfig(kind="gaussian", hidden=32))


def test_the_gaussian_policy_is_a_tanh_gaussian_sampled_by_the_rollouts_z():
    actor = gaussian()
    f, p, z = torch.randn(B, F), torch.randn(B, P), torch.randn(B, H, A)
    a, log_p = actor.sample_with_log_prob(f, p, z)
    mu, std = actor.distribution(f, p)
    assert torch.allclose(a.flatten(1), torch.tanh(mu + std * z.flatten(1)))
    assert torch.equal(actor.sample(f, p, torch.zeros(B, H, A)).flatten(1), torch.tanh(mu))  # z = 0: the mean
    ref = TransformedDistribution(Independent(Normal(mu, std), 1), [TanhTransform()])
    assert torch.allclose(log_p, ref.log_prob(a.flatten(1)), atol=1e-3)


def test_evaluation_acts_with_a_gaussians_mean_and_a_flow_policys_sampled_z():
    class Holder:  # what evaluation reads of a policy: its actor and shapes
        chunk_len, action_dim = H, A

        def __init__(self, actor):
            self.actor = actor

    draws = np.random.default_rng(4).standard_normal((H, A)).astype(np.float32)
    assert np.array_equal(evaluation_latent(Holder(make_actor()), np.random.default_rng(4)), draws)
    assert not evaluation_latent(Holder(gaussian()), np.random.default_rng(4)).any()


def test_sac_loss_trains_actor_and_temperature_never_the_critic():
    learner = learner_for("hil-serl")
    b = one(sample_like(np.random.default_rng(3), 1))
    loss, metrics = learner.objective.loss(learner.models, b)
    loss.backward()
    actor = dict(learner.actor.named_parameters())
    assert actor["log_alpha"].grad is not None and all(actor[k].grad.abs().sum() > 0 for k in actor)
    assert all(q.grad is None for q in learner.critic.parameters())
    assert all(q.requires_grad for q in learner.critic.parameters())  # frozen only inside the loss
    assert all(q.grad is None for q in learner.target.parameters())
    assert metrics["actor/alpha"] == pytest.approx(0.01) and "actor/entropy" in metrics


def test_sac_temperature_rises_while_the_entropy_is_below_its_target_and_the_actor_term_leaves_it_alone():
    log_alpha = torch.tensor(0.0, requires_grad=True)
    low_entropy = torch.full((B,), 5.0)  # log pi = 5: entropy -5, below a target of -1
    sac_temperature_loss(log_alpha, low_entropy, target_entropy=-1.0).backward()
    assert log_alpha.grad < 0  # descent raises alpha
    log_alpha.grad = None
    log_p = torch.randn(B, requires_grad=True)
    sac_actor_loss(log_alpha.exp(), log_p, torch.randn(B)).backward()
    assert log_alpha.grad is None and log_p.grad is not None


def test_hil_serl_critic_target_samples_the_policy_at_the_next_state():
    learner = learner_for("hil-serl")
    calls = []
    frozen_actor = learner.critic_target.frozen_actor
    inner = frozen_actor.sample_with_log_prob

    def counted(features, proprio, z):
        calls.append(features.detach().clone())
        return inner(features, proprio, z)

    frozen_actor.sample_with_log_prob = counted
    b = one(sample_like(np.random.default_rng(5), 1))
    y1 = learner.critic_target(learner.models, b)
    y2 = learner.critic_target(learner.models, b)
    assert len(calls) == 2 and torch.equal(calls[0], b["next_features"])
    live = b["done"] == 0
    assert not torch.allclose(y1[live], y2[live])  # a' ~ pi(s'): a fresh sample each time, not the mean
    assert torch.equal(y1[~live], b["chunk_return"][~live])


def test_hil_serl_is_a_gaussian_single_step_policy_from_scratch_with_the_demos_in_replay():
    cfg = apply_variant(TrainConfig(), "hil-serl").check()
    start = cfg.start_preset()
    assert start.policy.actor.kind == "gaussian" and start.policy.actor.chunk_len == 1 and start.sft.steps == 0
    assert cfg.offline_demos and cfg.fastest_successes == 0 and cfg.rollout.sigma == 0.0
    assert cfg.learner.critic_updates == 2 * cfg.learner.actor_updates  # HIL-SERL's cta_ratio
    # Two critic updates per recorded transition: one transition per control step, 10 Hz, 2 robot s a group.
    assert cfg.learner.critic_updates / (cfg.robot_seconds_per_group * 10) == 2
    assert TrainConfig().start_preset() == policy_preset("default")  # the method's start is the preset's
    # A sweep hands every cell its task's SFT start, but hil-serl's own (from scratch) is made in its run.
    assert not cfg.starts_from_sft and TrainConfig().starts_from_sft
    assert apply_variant(TrainConfig(), "expo-ft").starts_from_sft  # expo-ft wraps the SFT policy


def test_hil_serl_refuses_a_flow_start_and_names_the_fix(tmp_path):
    from rapolicy_ray.experiment.start import check_start_actor
    from rapolicy_ray.policy.policy import Policy

    cfg = apply_variant(TrainConfig(policy_preset="debug-state"), "hil-serl")
    flow = Policy.build("plug-charger", 5, policy_preset("debug-state").policy, state_dim=10)
    with pytest.raises(ValueError, match="holds a flow actor.*drop --sft-checkpoint"):
        check_start_actor(cfg, flow, tmp_path / "sft")
    own = Policy.build("plug-charger", 5, cfg.start_preset().policy, state_dim=10)
    check_start_actor(cfg, own, tmp_path / "sft")  # its own start passes
    check_start_actor(TrainConfig(), flow, tmp_path / "sft")  # and the method takes any flow start
    with pytest.raises(ValueError, match="starts from scratch: set SFT steps to 0"):
        from rapolicy_ray.workflows.sft import ChunkDataset, train_sft

        data = ChunkDataset(np.zeros((4, 10), np.float32), np.zeros((4, 11), np.float32), np.zeros((4, 1, 5), np.float32))
        train_sft(own, data, dataclasses.replace(policy_preset("debug-state").sft, steps=3), progress=False)


@pytest.mark.parametrize("variant", ["hil-serl", "expo-ft"])
def test_objectives_without_weights_still_log_the_critic_against_the_returns(variant):
    learner = learner_for(variant)
    learner.policy_updated()  # as the train loop does at start (expo-ft's selector takes Q')
    b = one(sample_like(np.random.default_rng(9), 1))
    b["success"] = torch.arange(B) % 2 == 0  # some rows of successful episodes: a return to compare V with
    b["length"] = torch.full((B,), 20, dtype=torch.int32)
    b["step"] = torch.arange(B, dtype=torch.int32) % 20
    _, metrics = learner.objective.loss(learner.models, b)
    assert {"critic/v_mc_corr", "critic/v_mc_bias"} <= set(metrics)


def test_a_critic_can_normalise_every_layer_and_the_methods_keeps_its_keys():
    from rapolicy_ray.analysis.checkpoints import critic_config

    base = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16))
    every = Critic(F, P, A, CriticConfig(hidden=32, chunk_hidden=16, layer_norm_every=True))
    for module in (every.backbone, every.v_head, every.q1):
        layers = list(module)
        linear = [i for i, m in enumerate(layers) if isinstance(m, torch.nn.Linear)]
        # every hidden Linear (all but a head's output layer) is followed by a LayerNorm
        hidden = linear if module is every.backbone else linear[:-1]
        assert all(isinstance(layers[i + 1], torch.nn.LayerNorm) for i in hidden), module
    assert sum(isinstance(m, torch.nn.LayerNorm) for m in base.backbone) == 1
    # The method's checkpoints load as before: Linear, LayerNorm, SiLU, Linear, SiLU.
    assert [k for k in base.state_dict() if k.startswith("backbone")] == [
        f"backbone.{i}.{p}" for i in (0, 1, 3) for p in ("weight", "bias")]
    assert not critic_config(base.state_dict()).layer_norm_every and critic_config(every.state_dict()).layer_norm_every


def test_a_learner_refuses_an_actor_its_objective_cannot_train():
    cfg = apply_variant(TrainConfig(learner=LearnerConfig(**SMALL)), "hil-serl").learner
    with pytest.raises(ValueError, match="trains a gaussian actor, not a flow one.*--variant hil-serl"):
        Learner(make_actor(), F, P, cfg, seed=0)
