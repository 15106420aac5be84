"""ReplayBuffer semantics on real Arrow files: 50:50, frozen sampling set, top-20, interventions, recovery."""

import logging

import numpy as np
import pytest

from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import Dims, Episode

DIMS = Dims(feature_dim=6, proprio_dim=3, chunk_len=4, action_dim=2)


def episode(t, *, success=False, length=None, intervene=(), marker=0.0, seed=0):
    rng = np.random.default_rng(seed)
    h, a = DIMS.chunk_len, DIMS.action_dim
    inter = np.zeros((t, h), bool)
    for i in intervene:
        inter[i, 1:] = True
    feats = rng.standard_normal((t, DIMS.feature_dim)).astype(np.float16)
    feats[:, 0] = marker
    return Episode(features=feats, proprio=rng.standard_normal((t, 3)).astype(np.float32),
                   actions=rng.uniform(-1, 1, (t, h, a)).astype(np.float32),
                   latents=rng.standard_normal((t, h, a)).astype(np.float32),
                   chunk_return=np.r_[np.zeros(t - 1), 10.0 if success else 0.0].astype(np.float32),
                   done=np.r_[np.zeros(t - 1, bool), success], next_features=feats.copy(),
                   next_proprio=np.zeros((t, 3), np.float32), intervened=inter,
                   policy_version=np.full(t, 3), step=np.arange(t, dtype=np.int32),
                   success=success, length=length or t * h, seed=seed)


def test_batches_are_half_online_half_demo_and_online_only_without_demos():
    buf = ReplayBuffer(DIMS)
    for i in range(5):
        buf.add_episode(episode(10, seed=i))
    buf.begin_group()
    b = buf.sample(3, 16)
    assert b["features"].shape == (3, 16, 6) and b["actions"].shape == (3, 16, 4, 2)
    assert not b["is_demo"].any()
    buf.add_episode(episode(10, intervene=[2, 5], seed=9))
    buf.begin_group()
    b = buf.sample(4, 32)
    assert (b["is_demo"].sum(axis=1) == 16).all()
    assert b["intervened"][b["is_demo"]].any(axis=1).all()  # the demo half is the intervention chunks


def test_each_batch_holds_its_own_demo_share():
    # The critic's batches half and half, the actor's from the demo buffer only (variant demo-actor): the share is
    # per batch, exact, and the demo rows are the intervention chunks.
    buf = ReplayBuffer(DIMS)
    for i in range(4):
        buf.add_episode(episode(10, seed=i))
    buf.add_episode(episode(10, intervene=[2, 5], seed=9))
    buf.begin_group()
    b = buf.sample(5, 16, (0.5, 0.5, 0.5, 1.0, 0.25))
    assert b["is_demo"].sum(axis=1).tolist() == [8, 8, 8, 16, 4]
    assert (b["intervened"][b["is_demo"]].any(axis=1)).all()
    for bad in ((0.5,) * 4, (0.5,) * 4 + (1.5,)):
        with pytest.raises(ValueError, match="demo_shares must be 5 values in \\[0, 1\\]"):
            buf.sample(5, 16, bad)


def test_sampling_set_is_frozen_at_begin_group():
    buf = ReplayBuffer(DIMS)
    buf.add_episode(episode(8, marker=1.0))
    buf.begin_group()
    buf.add_episode(episode(8, marker=2.0))
    assert not (buf.sample(10, 64)["features"][..., 0] == 2.0).any()
    info = buf.begin_group()
    assert info.episodes == 2 and info.online_size == 16
    assert (buf.sample(10, 64)["features"][..., 0] == 2.0).any()
    with pytest.raises(RuntimeError, match="begin_group"):
        ReplayBuffer(DIMS).sample(1, 4)


def test_demo_buffer_keeps_the_twenty_fastest_successes():
    buf = ReplayBuffer(DIMS, top_k=20)
    lengths = np.random.default_rng(0).permutation(np.arange(30, 55))
    ids = {buf.add_episode(episode(3, success=True, length=int(n))): int(n) for n in lengths}
    buf.add_episode(episode(3, success=False, length=5))  # fast but failed: not a demo
    fastest = buf.fastest_episodes()
    assert [ids[e] for e in fastest] == sorted(lengths)[:20]
    slowest = fastest[-1]
    new = buf.add_episode(episode(3, success=True, length=10))
    assert buf.fastest_episodes()[0] == new and slowest not in buf.fastest_episodes()
    assert len(buf.fastest_episodes()) == 20 and buf.demo_size == 20 * 3


def test_with_fastest_autonomous_a_rescue_never_enters_the_fastest_set():
    runs = [dict(length=10, intervene=[1]), dict(length=30), dict(length=20), dict(length=12, intervene=[0])]
    every, alone = ReplayBuffer(DIMS, top_k=2), ReplayBuffer(DIMS, top_k=2, fastest_autonomous=True)
    for kw in runs:
        every.add_episode(episode(3, success=True, **kw))
        alone.add_episode(episode(3, success=True, **kw))
    assert every.fastest_episodes() == [0, 3] and alone.fastest_episodes() == [2, 1]
    assert list(alone.demo_rows()) == [1, 3, 4, 5, 6, 7, 8, 9]  # the rescues' operator chunks stay demo rows
    assert every.as_of(10, fastest_autonomous=True).fastest_episodes() == [2, 1]
    assert alone.as_of(10).fastest_episodes() == [2, 1]  # a copy keeps the buffer's rule


def test_the_variant_builds_and_recovers_the_autonomous_rule(tmp_path):
    from rapolicy_ray.config.builder import Builder
    from rapolicy_ray.config.train_config import TrainConfig
    from rapolicy_ray.config.variants import apply_variant

    builder = Builder(apply_variant(TrainConfig(), "fastest-autonomous"))
    buf = builder.replay(DIMS, tmp_path)
    buf.add_episode(episode(3, success=True, length=5, intervene=[0]))
    assert buf.fastest_autonomous and buf.fastest_episodes() == []
    assert builder.replay(DIMS, tmp_path, recover=True).fastest_autonomous


def test_intervention_chunks_join_the_demo_buffer():
    buf = ReplayBuffer(DIMS)
    buf.add_episode(episode(6, intervene=[1, 4]))
    buf.add_episode(episode(6))
    rows = buf.demo_rows()
    assert list(rows) == [1, 4]


def test_the_buffer_as_of_a_version_holds_only_what_older_policies_recorded():
    buf = ReplayBuffer(DIMS, top_k=2)
    for version, length, intervene in ((0, 30, [1]), (1, 20, ()), (2, 10, [0]), (1, 25, ())):
        ep = episode(3, success=True, length=length, intervene=intervene)
        ep.policy_version = np.r_[np.zeros(2, int), version]  # the version of each chunk's policy
        buf.add_episode(ep)
    old = buf.as_of(2)
    assert old.episodes == 3 and old.online_size == 9 and old.dir is None
    assert old.fastest_episodes() == [1, 3] and buf.fastest_episodes() == [2, 1]
    assert list(old.demo_rows()) == [1, 3, 4, 5, 6, 7, 8]  # episode 0's intervention, episodes 1 and 3 (rows anew)
    assert np.array_equal(old.store.cols["actions"][:9], buf.store.cols["actions"][[0, 1, 2, 3, 4, 5, 9, 10, 11]])


def test_persistence_round_trip(tmp_path):
    buf = ReplayBuffer(DIMS, tmp_path, shard_rows=25)
    for i in range(12):
        buf.add_episode(episode(5 + i % 3, success=i % 2 == 0, length=40 - i, intervene=[0] if i % 4 == 0 else (),
                                seed=i))
    assert list(tmp_path.glob("shard_*.arrow")) and list((tmp_path / "open").glob("episode_*.arrow"))
    back = ReplayBuffer.recover(tmp_path)
    assert back.online_size == buf.online_size
    for name, col in buf.store.cols.items():
        assert np.array_equal(col[: buf.store.n], back.store.cols[name][: back.store.n]), name
    assert back.fastest_episodes() == buf.fastest_episodes()
    assert np.array_equal(back.demo_rows(), buf.demo_rows())
    # It keeps writing where it stopped; a fresh buffer refuses to write over it.
    assert back.add_episode(episode(4)) == 12
    with pytest.raises(FileExistsError, match="already holds recorded replay"):
        ReplayBuffer(DIMS, tmp_path)


def test_corrupt_shard_is_named_and_skipped(tmp_path, caplog):
    buf = ReplayBuffer(DIMS, tmp_path, shard_rows=10)
    for i in range(6):
        buf.add_episode(episode(5, seed=i))
    shard = sorted(tmp_path.glob("shard_*.arrow"))[0]
    shard.write_bytes(shard.read_bytes()[:100])
    with caplog.at_level(logging.WARNING):
        back = ReplayBuffer.recover(tmp_path)
    assert shard.name in caplog.text
    assert 0 < back.online_size < buf.online_size
    # Kept, set aside (a later resume does not meet it again), and its shard number never reused.
    assert not shard.exists() and (tmp_path / "damaged" / shard.name).is_file()
    assert [d["set_aside"] for d in back.damaged] == [str(tmp_path / "damaged" / shard.name)]
    assert back.episodes_read == back.episodes == 4  # the first shard held two 5-step episodes
    for i in range(6):
        back.add_episode(episode(5, seed=10 + i))
    assert (tmp_path / "damaged" / shard.name).read_bytes() != b"" and shard.name not in {
        p.name for p in tmp_path.glob("shard_*.arrow")}


def test_capacity_evicts_oldest_episodes_first():
    buf = ReplayBuffer(DIMS, capacity=20)
    for i in range(6):
        buf.add_episode(episode(5, marker=float(i)))
    assert buf.online_size <= 20
    buf.begin_group()
    seen = set(np.unique(buf.sample(20, 64)["features"][..., 0]).tolist())
    assert seen == {2.0, 3.0, 4.0, 5.0}


def test_wrong_shapes_name_the_field():
    buf = ReplayBuffer(DIMS)
    ep = episode(4)
    ep.latents = ep.latents[:, :2]
    with pytest.raises(ValueError, match="latents has shape"):
        buf.add_episode(ep)


def test_foreign_arrow_file_is_named_and_skipped_and_the_rest_loads(tmp_path, caplog):
    import pyarrow as pa

    buf = ReplayBuffer(DIMS, tmp_path, shard_rows=10)
    for i in range(6):
        buf.add_episode(episode(5, seed=i))
    foreign = tmp_path / "shard_000999.arrow"  # an Arrow file of someone else's schema among the shards
    with pa.OSFile(str(foreign), "wb") as f, pa.ipc.new_file(f, pa.schema([("x", pa.int32())])) as w:
        w.write_table(pa.table({"x": pa.array([1, 2, 3], pa.int32())}))
    with caplog.at_level(logging.WARNING):
        back = ReplayBuffer.recover(tmp_path, DIMS)
    assert foreign.name in caplog.text
    assert back.online_size == buf.online_size and back.episodes == 6


def test_a_stop_between_sealing_and_removing_the_episode_files_recovers_each_episode_once(tmp_path):
    buf = ReplayBuffer(DIMS, tmp_path, shard_rows=20)
    for i in range(3):
        buf.add_episode(episode(6, seed=i))
    kept = {f.name: f.read_bytes() for f in (tmp_path / "open").glob("episode_*.arrow")}
    buf.add_episode(episode(6, seed=3))  # 24 rows: sealed, the episode files removed
    assert list(tmp_path.glob("shard_*.arrow")) and not list((tmp_path / "open").glob("episode_*.arrow"))
    for name, data in kept.items():  # as if stopped before the removal
        (tmp_path / "open" / name).write_bytes(data)
    back = ReplayBuffer.recover(tmp_path)
    assert back.online_size == buf.online_size == 24 and not back.episode_ids(unsealed=True)
    assert np.array_equal(back.store.cols["episode_id"][:24], buf.store.cols["episode_id"][:24])
    assert not list((tmp_path / "open").glob("episode_*.arrow"))  # the shard holds them


def test_shards_the_store_refused_are_sent_when_the_buffer_recovers(tmp_path):
    import pyarrow.fs as pafs

    from rapolicy_ray.core.storage import Mirror

    buf = ReplayBuffer(DIMS, tmp_path / "replay", shard_rows=10)  # the store unreachable the whole run
    for i in range(5):
        buf.add_episode(episode(5, seed=i))
    (tmp_path / "store").mkdir()
    mirror = Mirror(pafs.LocalFileSystem(), str(tmp_path / "store"))
    back = ReplayBuffer.recover(tmp_path / "replay", mirror=mirror, shard_rows=10)
    assert mirror.names("shard_") == sorted(p.name for p in (tmp_path / "replay").glob("shard_*.arrow")) != []
    assert back.online_size == buf.online_size
