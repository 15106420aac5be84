"""Offline demonstrations initialise the replay (SPEC §2): real recorded demos, real Arrow shards."""

import numpy as np
import pytest

from rapolicy_ray.data.demos import column_numpy, read_demos
from rapolicy_ray.data.record import record_demos
from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import OFFLINE_VERSION
from rapolicy_ray.workflows.offline import demo_episodes
from rapolicy_ray.replay.schema import Dims


def test_demos_become_chunk_transitions_in_the_demo_buffer_and_survive_recovery(tmp_path):
    record_demos("plug-charger", 3, 0, tmp_path / "demos", image_size=None, progress=False)
    table = read_demos(tmp_path / "demos")
    policy = Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10)
    eps = demo_episodes(table, policy, gamma_step=0.99, seed=0)
    assert len(eps) == 3
    steps = table.column("episode_id").to_numpy()
    for i, ep in enumerate(eps):
        n = int((steps == i).sum())
        assert len(ep) == -(-n // 5) and ep.length == n and ep.success
        # The chunk at decision k is the demo's actions k*H .. k*H + H - 1.
        acts = column_numpy(table, "action")[steps == i]
        np.testing.assert_allclose(ep.actions[1], acts[5:10])
        # Sparse reward 10 on the last step only: the last chunk's return, done there and nowhere else.
        last_k = (n - 1) % 5
        assert ep.done[-1] and not ep.done[:-1].any()
        np.testing.assert_allclose(ep.chunk_return[-1], 10 * 0.99 ** last_k, rtol=1e-5)
        assert (ep.chunk_return[:-1] == 0).all() and (ep.policy_version == OFFLINE_VERSION).all()
        np.testing.assert_array_equal(ep.next_features[0], ep.features[1])
    dims = Dims(policy.feature_dim, PROPRIO_DIM, 5, 5)
    buf = ReplayBuffer(dims, tmp_path / "replay", shard_rows=16, top_k=1)
    for ep in eps:
        buf.add_episode(ep)
    offline_rows = sum(len(ep) for ep in eps)
    # All of every demo in the demo buffer, whatever the fastest-k size (1 here).
    assert buf.demo_size == offline_rows and buf.fastest_episodes() == []
    back = ReplayBuffer.recover(tmp_path / "replay", dims, shard_rows=16, top_k=1)
    assert back.demo_size == offline_rows and back.online_size == offline_rows
    back.begin_group()
    b = back.sample(2, 8)
    assert b["is_demo"].sum() == 8 and (b["policy_version"] == OFFLINE_VERSION).all()


def test_a_stride_of_one_cuts_a_chunk_at_every_step_as_sft_does(tmp_path):
    # TrainConfig.offline_chunk_stride=1: the online demo rows are the SFT's chunks (every start), not one in H.
    record_demos("plug-charger", 1, 0, tmp_path / "demos", image_size=None, progress=False)
    table = read_demos(tmp_path / "demos")
    policy = Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10)
    (ep,) = demo_episodes(table, policy, gamma_step=0.99, seed=0, stride=1)
    acts = column_numpy(table, "action")
    n = len(acts)
    assert len(ep) == n and ep.length == n and list(ep.step[:3]) == [0, 1, 2]
    np.testing.assert_allclose(ep.actions[3], acts[3:8])
    # Each row's next state is H steps on, its return the discounted reward inside its own chunk.
    np.testing.assert_array_equal(ep.next_features[3], ep.features[8])
    assert ep.done[n - 5:].all() and not ep.done[:n - 5].any()
    np.testing.assert_allclose(ep.chunk_return[n - 1], 10.0, rtol=1e-6)
    np.testing.assert_allclose(ep.chunk_return[n - 5], 10 * 0.99 ** 4, rtol=1e-5)
    with pytest.raises(ValueError, match="stride"):
        demo_episodes(table, policy, stride=0)
