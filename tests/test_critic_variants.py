"""Issue 42's variants: the take-over as a cost on the chunk that summons the operator (RLIF), its replay signal,
its critic target and the instrument that says whether A tells those chunks apart; advantages weighed on the
batch's scale."""

import numpy as np
import pytest
import torch

from rapolicy_ray.method.instruments import summoning_gap
from rapolicy_ray.method.losses import LossConfig, batch_standardised, takeover_cost_return
from rapolicy_ray.objectives.targets import RecordedNextValue, TakeoverCost, TakeoverCostOnPolicyChunk
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import Episode
from rapolicy_ray.replay.takeovers import takeover_marks

from tests.test_replay import DIMS, episode  # the replay tests' episodes: H = 4
from tests.variant_parts import learner_for, one, sample_like


def masks(*rows: str) -> np.ndarray:
    """Per-step take-over masks from strings, one per chunk: "..xx" is a take-over from the chunk's third step."""
    return np.array([[c == "x" for c in r] for r in rows])


def test_a_chunk_summons_the_operator_where_a_take_over_begins_in_it_or_at_the_next_decision():
    #   0: policy;  1: take-over from step 2 (summons);  2: the take-over goes on (not a new one);
    #   3: it hands back at step 2;  4: policy, and at 5's first step the operator takes over again (4 summons);
    #   5: the operator's own chunk.   Then a second episode whose first chunk the operator starts: nothing before it.
    iv = masks("....", "..xx", "xxxx", "xx..", "....", "xxxx", "xxxx", "....")
    ep = np.array([0, 0, 0, 0, 0, 0, 1, 1])
    got = takeover_marks(iv, ep, np.arange(8), 8)
    assert got["summons"].tolist() == [False, True, False, False, True, False, False, False]
    # Within two chunks: itself or the episode's next one (never across the episode's end).
    assert got["summons_soon"].tolist() == [True, True, False, True, True, False, False, False]
    # The policy's last whole chunk before a take-over: 0 (before 1's, which begins inside it) and 4 (before 5's).
    assert got["summons_own"].tolist() == [True, False, False, False, True, False, False, False]
    # A store's last row has no next row to read.
    assert not takeover_marks(masks("....", "...."), np.array([0, 0]), np.array([1]), 2)["summons"].any()


def test_replay_batches_carry_the_marks_of_their_rows():
    buf = ReplayBuffer(DIMS, None, seed=3)
    first = episode(6, seed=1)
    first.intervened[2, :] = True  # a take-over at the third decision's first step: the second chunk summons it
    buf.add_episode(first)
    buf.add_episode(episode(5, intervene=(1,), seed=2))  # from step 1 of its second chunk
    buf.begin_group()
    b = buf.sample(4, 16)
    rows_of = {(int(e), int(s)): (bool(m), bool(k)) for e, s, m, k in
               zip(b["episode_id"].ravel(), b["step"].ravel(), b["summons"].ravel(), b["summons_soon"].ravel())}
    summoning = {(0, 1), (1, 1)}  # (episode, decision)
    for key, (m, soon) in rows_of.items():
        assert m == (key in summoning), key
        assert soon == (key in summoning or (key[0], key[1] + 1) in summoning), key


def test_the_take_over_cost_lowers_y_by_c_on_summoning_chunks_only_and_takes_no_gradient():
    learner = learner_for("takeover-cost")
    m = learner.models
    b = one(sample_like(np.random.default_rng(0), 1))
    b["summons"] = torch.tensor([i % 3 == 0 for i in range(len(b["done"]))])
    y = TakeoverCost(learner.actor)(m, b)
    y0 = RecordedNextValue(learner.actor)(m, b)
    assert torch.allclose(y0 - y, m.losses.takeover_cost * b["summons"].float())
    assert not y.requires_grad  # a target: no gradient reaches the critic through it
    r = torch.ones(3, requires_grad=True)
    assert not takeover_cost_return(r, torch.tensor([True, False, True]), 2.0).requires_grad
    b["summons_own"] = ~b["summons"]
    y_own = TakeoverCostOnPolicyChunk(learner.actor)(m, b)  # the same cost on the other column's rows
    assert torch.allclose(y0 - y_own, m.losses.takeover_cost * b["summons_own"].float())
    del b["summons"]
    with pytest.raises(ValueError, match="'summons' column"):
        TakeoverCost(learner.actor)(m, b)


def test_the_summoning_gap_is_in_standard_deviations_of_a_on_the_policys_own_rows():
    adv = torch.tensor([-1.0, -1.0, 1.0, 1.0, 5.0])
    own = torch.tensor([True, True, True, True, False])  # the last row is the operator's: not counted
    soon = torch.tensor([True, True, False, False, True])
    assert summoning_gap(adv, own, soon)["critic/adv_gap_summoning"] == pytest.approx(-2.0 / float(adv.std()))
    assert summoning_gap(adv, own, torch.zeros(5, dtype=torch.bool)) == {}  # nothing to compare
    # The truth's gap beside it: a return that the take-over costs nothing gives summoning chunks no lower G - V.
    mc_adv = torch.tensor([2.0, 2.0, 0.0, 0.0, -9.0])
    gaps = summoning_gap(adv, own, soon, mc_adv)
    assert gaps["critic/mc_gap_summoning"] == pytest.approx(2.0 / float(mc_adv.std()))
    assert gaps["critic/adv_gap_summoning"] == pytest.approx(-2.0 / float(adv.std()))


def test_old_episodes_need_nothing_new():
    """The marks are derived when a batch is drawn: an episode as recorded before the variant existed samples."""
    assert "summons" not in Episode.__dataclass_fields__


def test_batch_standardised_weights_do_not_depend_on_the_critics_scale():
    """``advantage_scale=batch-std``: w from A's z-score over the batch, so a critic whose A is ten times wider (or
    shifted) weighs the rows alike, where the method's raw weights would not; the z-score takes no gradient."""
    import dataclasses

    from rapolicy_ray.method.losses import advantage_weights
    from rapolicy_ray.objectives.weighted import weights_and_instruments

    adv = torch.tensor([0.01, -0.02, 0.03, 0.0, 0.005], requires_grad=True)
    z = batch_standardised(adv)
    assert not z.requires_grad and abs(float(z.mean())) < 1e-6 and abs(float(z.std()) - 1) < 1e-5
    assert torch.allclose(batch_standardised(10 * adv + 3), z, atol=1e-5)
    raw = advantage_weights(adv, torch.zeros(5), 0.5, 3.0)
    assert not torch.allclose(raw, advantage_weights(10 * adv, torch.zeros(5), 0.5, 3.0))
    # Through the objective: the weights are exp(clip(z / beta)) of the batch's own A = min Q' - V.
    learner = learner_for("rapolicy")
    b = one(sample_like(np.random.default_rng(1), 1))
    m = dataclasses.replace(learner.models, losses=LossConfig(advantage_scale="batch-std"))
    w, metrics = weights_and_instruments(m, b)
    with torch.no_grad():
        a = m.target.q_lower(b["features"], b["proprio"], b["actions"]) - m.critic.v(b["features"], b["proprio"])
    assert torch.allclose(w, torch.exp(torch.clamp(batch_standardised(a) / 0.5, -3.0, 3.0)), atol=1e-5)
    assert metrics["critic/adv_std"] == pytest.approx(float(a.std()), rel=1e-4)  # the critic's own spread, logged
    with pytest.raises(ValueError, match="advantage_scale"):
        LossConfig(advantage_scale="rank")


def test_demo_actor_draws_the_actors_batches_from_the_demo_buffer_and_the_critics_half_and_half():
    from rapolicy_ray.config.train_config import TRAIN_PRESETS
    from rapolicy_ray.config.variants import apply_variant
    from rapolicy_ray.learner.learner import LearnerConfig

    lc = apply_variant(TRAIN_PRESETS["debug"], "demo-actor").learner
    shares = lc.demo_shares()
    assert shares == (0.5,) * lc.critic_updates + (1.0,) * lc.actor_updates
    assert TRAIN_PRESETS["debug"].learner.demo_shares() == (0.5,) * (lc.critic_updates + lc.actor_updates)
    buf = ReplayBuffer(DIMS, None, seed=0)
    for i in range(3):
        buf.add_episode(episode(8, seed=i))
    buf.add_episode(episode(8, intervene=[3], seed=7))
    buf.begin_group()
    b = buf.sample(len(shares), 8, shares)
    assert b["is_demo"][lc.critic_updates:].all() and b["is_demo"][:lc.critic_updates].sum(1).tolist() == [4] * lc.critic_updates
    with pytest.raises(ValueError, match="actor_demo_share must be in \\[0, 1\\]"):
        LearnerConfig(actor_demo_share=1.2)
