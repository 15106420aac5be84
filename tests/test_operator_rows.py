"""Demo rows cut at the operator's steps (RolloutConfig.operator_stride): what each row holds, in a real sim episode
with the simulated operator, and how the replay keeps them (demo buffer, its own episode, recovery, as_of)."""

import numpy as np
import pytest

from rapolicy_ray.envs import make_env
from rapolicy_ray.experts.operator import OperatorConfig, SimulatedOperator
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import OPERATOR_ROWS_VERSION, Dims
from rapolicy_ray.rollout.operator_rows import StepLog, operator_rows, operator_starts
from rapolicy_ray.rollout.worker import RolloutConfig, RolloutWorker


def test_rows_start_at_the_operators_steps_off_the_decision_grid():
    mask = np.zeros(14, bool)
    mask[3:11] = True  # the operator acts steps 3-10; decisions start at 0, 5, 10
    assert operator_starts(mask, 5, 1).tolist() == [3, 4, 6, 7, 8, 9]
    assert operator_starts(mask, 5, 2).tolist() == [4, 6, 8]


def synthetic_log(n=9, h=4):
    obs = [{"proprio": np.full(2, t, np.float32), "t": t} for t in range(n + 1)]
    log = StepLog(obs[:1])
    for t in range(n):
        log.step(np.full(3, t, np.float32), 10.0 if t == n - 1 else 0.0, t == n - 1, False, 2 <= t <= 6, obs[t + 1],
                 {})
    return log


def test_each_row_holds_the_next_h_executed_steps_and_the_state_h_steps_on():
    log, h = synthetic_log(), 4
    ep = operator_rows(log, lambda o: np.array([[x["t"], 0.0] for x in o], np.float32), h, 0.5, 1,
                       np.random.default_rng(0))
    assert ep.step.tolist() == [2, 3, 5, 6]  # 4 starts a decision: its row is the decision's
    assert ep.actions[:, :, 0].tolist() == [[2, 3, 4, 5], [3, 4, 5, 6], [5, 6, 7, 8], [6, 7, 8, 8]]  # last repeated
    assert ep.features[:, 0].tolist() == [2, 3, 5, 6] and ep.proprio[:, 0].tolist() == [2, 3, 5, 6]
    assert ep.next_features[:, 0].tolist() == [6, 7, 9, 9]  # the episode's last observation past its end
    assert ep.intervened.tolist() == [[1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 0, 0], [1, 0, 0, 0]]
    # Step 8 earns the 10: three steps on from 5 (0.5 ** 3), two from 6; the episode terminated inside both.
    assert ep.chunk_return.tolist() == [0.0, 0.0, 1.25, 2.5] and ep.done.tolist() == [False, False, True, True]
    assert (ep.policy_version == OPERATOR_ROWS_VERSION).all() and ep.latents.shape == (4, h, 3)


def test_an_episode_the_operator_never_touched_has_no_rows():
    log = StepLog([{"proprio": np.zeros(2)}])
    log.step(np.zeros(3), 0.0, False, True, False, {"proprio": np.zeros(2)}, {})
    assert operator_rows(log, lambda o: np.zeros((len(o), 1)), 4, 0.99, 1, np.random.default_rng(0)) is None


def rollout(stride):
    env = make_env("pick-banana", render=False, max_steps=60)
    policy = Policy.build(env.task.name, env.task.chunk_len, preset("debug-state").policy, state_dim=env.task.state_dim)
    op = SimulatedOperator(env, OperatorConfig(), seed=0)
    worker = RolloutWorker(env, policy, op, RolloutConfig(sigma=0.3, operator_stride=stride), seed=7)
    return policy, worker.run_episode(seed=2)


def test_a_sim_episodes_operator_rows_agree_with_its_decisions():
    policy, (ep, stats) = rollout(1)
    h, n = policy.chunk_len, stats.steps
    executed = ep.actions.reshape(-1, ep.actions.shape[-1])[:n]
    mask = ep.intervened.reshape(-1)[:n]
    rows = ep.operator_rows
    assert stats.intervened and rows is not None
    assert rows.step.tolist() == [k for k in np.flatnonzero(mask) if k % h]
    for i, k in enumerate(rows.step):
        np.testing.assert_array_equal(rows.actions[i, :min(h, n - k)], executed[k:k + h])
        np.testing.assert_array_equal(rows.intervened[i, :min(h, n - k)], mask[k:k + h])
    # A row's next state is the state of the row H steps on, where the operator still acts there.
    at = {int(k): i for i, k in enumerate(rows.step)}
    pairs = [(i, at[k + h]) for i, k in enumerate(rows.step) if k + h in at]
    assert pairs
    for i, j in pairs:
        np.testing.assert_array_equal(rows.next_proprio[i], rows.proprio[j])
        np.testing.assert_array_equal(rows.next_features[i], rows.features[j])
    assert (rows.seed, rows.success, rows.length) == (ep.seed, ep.success, ep.length)


def test_without_a_stride_the_episode_carries_no_operator_rows():
    _, (ep, stats) = rollout(None)
    assert stats.intervened and ep.operator_rows is None


def test_a_stride_below_one_is_refused_by_name():
    with pytest.raises(ValueError, match="operator_stride"):
        RolloutConfig(operator_stride=0)


def test_the_replay_keeps_them_in_the_demo_buffer_only_as_their_own_episode_and_recovers_them(tmp_path):
    policy, (ep, _) = rollout(1)
    dims = Dims(ep.features.shape[1], ep.proprio.shape[1], policy.chunk_len, policy.action_dim)
    buf = ReplayBuffer(dims, tmp_path / "replay", top_k=20)
    rows, n = ep.operator_rows, len(ep)
    assert buf.add_episode(ep) == 0 and buf.episodes == 2 and buf.online_size == n
    demo = buf.demo_rows()
    assert set(range(n, n + len(rows))) <= set(demo.tolist())
    assert buf.fastest_episodes() in ([], [0])  # the rows never race for the fastest set
    buf.begin_group()
    b = buf.sample(20, 8)
    online, from_demo = b["policy_version"][~b["is_demo"]], b["policy_version"][b["is_demo"]]
    assert (online >= 0).all() and (from_demo == OPERATOR_ROWS_VERSION).any()  # online: the decisions' rows only
    cut = b["policy_version"] == OPERATOR_ROWS_VERSION  # no decision, so no take-over cost (replay.takeovers)
    assert not any(b[k][cut].any() for k in ("summons", "summons_soon", "summons_own"))
    again = ReplayBuffer.recover(tmp_path / "replay", dims)
    np.testing.assert_array_equal(again.demo_rows(), demo)
    assert again.online_size == n
    # The rows go with their episode: a buffer as of a version before it holds neither.
    assert buf.as_of(int(ep.policy_version.min())).episodes == 0 and buf.as_of(10**6).episodes == 2
