"""A run root on an object store (issue 19), against a real S3 API server on 127.0.0.1 (tests/s3.py).

Nothing is mocked inside the process: pyarrow's S3 filesystem, boto3 (MLflow's
artefacts) and Ray Train talk HTTP to moto's standalone server.
"""

import io
import json
import sqlite3
import time

import pyarrow.fs as pafs
import pytest

from rapolicy_ray.core.storage import RunRoot, StorageError
from rapolicy_ray.replay.buffer import ReplayBuffer
from tests.test_replay import DIMS, episode


def test_a_local_root_is_the_directory_itself(tmp_path):
    root = RunRoot.of(tmp_path / "run")
    assert not root.remote and root.local == (tmp_path / "run").resolve() and root.mirror("replay") is None
    assert root.train_storage() == (str(root.local / "ray_results"), None)
    root.check()  # nothing to reach
    assert root.sync() == 0 and not (tmp_path / "run").exists()


def test_sync_writes_what_changed_and_pull_brings_it_to_a_fresh_node(s3_server, tmp_path):
    uri = s3_server.bucket("sync-bucket") + "/runs/a"
    root = RunRoot.of(uri, staging=tmp_path / "node-1")
    root.check()
    assert root.local == (tmp_path / "node-1" / "s3" / "sync-bucket" / "runs" / "a").resolve()
    (root.local / "final_policy").mkdir(parents=True)
    (root.local / "run.json").write_text('{"a": 1}')
    (root.local / "final_policy" / "policy.json").write_text("{}")
    (root.local / "replay").mkdir()
    (root.local / "replay" / "shard_000000.arrow").write_bytes(b"the replay actor writes its own")
    with sqlite3.connect(root.local / "mlflow.db") as db:  # an open sqlite file goes through its backup API
        db.execute("create table t (x)")
        db.execute("insert into t values (42)")
    assert root.sync() == 3 and root.sync() == 0  # nothing changed, nothing written again
    (root.local / "run.json").write_text('{"a": 2}')
    assert root.sync() == 1
    assert s3_server.keys("sync-bucket") == ["runs/a/final_policy/policy.json", "runs/a/mlflow.db", "runs/a/run.json"]
    # A rollout actor on another node fetches just the checkpoint it loads (Builder.policy).
    other = RunRoot.of(uri, staging=tmp_path / "node-3")
    assert other.ensure_local(other.local / "final_policy") == other.local / "final_policy"
    assert [p.name for p in other.local.rglob("*") if p.is_file()] == ["policy.json"]
    fresh = RunRoot.of(uri, staging=tmp_path / "node-2")
    assert fresh.pull() == 3 and json.loads((fresh.local / "run.json").read_text()) == {"a": 2}
    with sqlite3.connect(fresh.local / "mlflow.db") as db:
        assert db.execute("select x from t").fetchall() == [(42,)]
    assert fresh.sync() == 0  # what was pulled is known to be on the store


def test_sealed_shards_are_written_through_and_a_lost_disk_costs_only_unsealed_episodes(s3_server, tmp_path):
    root = RunRoot.of(s3_server.bucket("replay-bucket") + "/run", staging=tmp_path / "node-1")
    mirror = root.mirror("replay")
    buf = ReplayBuffer(DIMS, root.local / "replay", shard_rows=20, mirror=mirror)
    for i in range(23):
        buf.add_episode(episode(6, success=i % 2 == 0, length=60 - i, seed=i))
    sealed = buf.episode_ids(unsealed=False)
    assert mirror.names("shard_") == sorted(p.name for p in (root.local / "replay").glob("shard_*.arrow"))
    assert len(mirror.names("shard_")) == 5 and buf.episode_ids(unsealed=True) == {20, 21, 22}  # a shard per 4 episodes of 6 rows
    # The node and its disk are gone: a fresh node rebuilds the sealed part from the store.
    other = RunRoot.of(root.uri, staging=tmp_path / "node-2")
    back = ReplayBuffer.recover(other.local / "replay", DIMS, mirror=other.mirror("replay"), shard_rows=20)
    assert back.episode_ids() == sealed == set(range(20))
    assert back.add_episode(episode(6, seed=99)) == 20  # and goes on after the last sealed episode
    back.seal()
    assert mirror.names("shard_")[-1] == "shard_000005.arrow"


def test_a_start_on_the_store_is_copied_whole_or_refused(s3_server, tmp_path):
    from rapolicy_ray.core.storage import fetch_tree

    root = RunRoot.of(s3_server.bucket("starts-bucket") + "/sft", staging=tmp_path / "node")
    (root.local / "policy").mkdir(parents=True)
    (root.local / "policy" / "policy.json").write_text("{}")
    (root.local / "policy" / "actor.safetensors").write_bytes(b"weights")
    root.sync()
    got = fetch_tree(f"{root.uri}/policy", tmp_path / "run" / "sft-start")
    assert sorted(p.name for p in got.iterdir()) == ["actor.safetensors", "policy.json"]
    with pytest.raises(StorageError, match="no files there"):
        fetch_tree(f"{root.uri}/polcy", tmp_path / "run" / "other")
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["sft-start"]


def test_an_unusable_store_fails_in_seconds_naming_the_fix(s3_server, tmp_path, monkeypatch):
    monkeypatch.setenv("RAPOLICY_STAGING", str(tmp_path / "staging"))
    for uri, env, fragment in [
        ("s3://no-such-bucket/run", {}, "bucket 'no-such-bucket' does not exist"),
        ("s3://any-bucket/run", {"AWS_ENDPOINT_URL": "http://127.0.0.1:9"}, "the store does not answer"),
        ("s3://any-bucket/run", {"AWS_ACCESS_KEY_ID": "", "AWS_SECRET_ACCESS_KEY": "",
                                 "AWS_SHARED_CREDENTIALS_FILE": str(tmp_path / "none"),
                                 "AWS_CONFIG_FILE": str(tmp_path / "none")}, "no AWS credentials found"),
        ("gopher://x/y", {}, "not a run root pyarrow.fs can open"),
    ]:
        with monkeypatch.context() as m:
            for k, v in env.items():
                m.setenv(k, v)
            t0 = time.time()
            with pytest.raises(StorageError, match=fragment):
                RunRoot.of(uri).check()
            assert time.time() - t0 < 10, uri
    assert not (tmp_path / "staging").exists()  # nothing a retry would trip over


def test_a_missing_bucket_is_one_line_from_the_command_before_anything_is_written(s3_server, tmp_path, monkeypatch,
                                                                                  capsys):
    from rapolicy_ray.cli import main

    monkeypatch.setenv("RAPOLICY_STAGING", str(tmp_path / "staging"))
    t0 = time.time()
    rc = main(["train", "--task", "plug-charger", "--preset", "debug", "--run-dir", "s3://no-such-bucket/run"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "bucket 'no-such-bucket' does not exist" in err, err
    assert time.time() - t0 < 10 and not any(tmp_path.iterdir())


def _store_shards(s3_server, bucket: str, prefix: str) -> list[str]:
    return [k for k in s3_server.keys(bucket, prefix) if "/replay/shard_" in k]


def test_the_replay_actor_killed_with_its_disk_rebuilds_from_the_store(ray_local, s3_server, tmp_path):
    import shutil

    import ray

    from rapolicy_ray.distributed.launch import OnlineRun
    from tests.test_faults import run_with, sft_start, wait_for, TASK
    from rapolicy_ray.config.train_config import Budget, train_preset

    policy_dir, dims = sft_start(tmp_path)
    uri = s3_server.bucket("replay-kill") + "/run"
    root = RunRoot.of(uri, staging=tmp_path / "node")
    cfg = train_preset("debug").replace(task=TASK, shard_rows=40, budget=Budget(online_minutes=3.0, groups=24))
    online = OnlineRun(cfg, root.local, policy_dir, log=lambda *a: None, root=root)
    open_dir = root.local / "replay" / "open"

    def lose_the_node(o):
        for _ in range(cfg.replay_max_restarts):
            wait_for(lambda: _store_shards(s3_server, "replay-kill", "run/") and any(open_dir.glob("episode_*.arrow")),
                     120, "a sealed shard on the store and an unsealed episode on the disk")
            ray.kill(o.replay, no_restart=False)  # the actor dies, and with it its node's disk:
            on_disk = ReplayBuffer.recover(root.local / "replay")  # (what the store holds, and what only the disk did)
            if on_disk.episode_ids(unsealed=True):
                break
            # On a loaded machine the restarted actor can seal the open episodes before this thread reads the disk:
            # that kill lost nothing, so wait for the next unsealed episode and kill again.
        shutil.rmtree(root.local / "replay")
        return {"sealed": seeds(on_disk, on_disk.episode_ids(unsealed=False)),
                "unsealed": seeds(on_disk, on_disk.episode_ids(unsealed=True))}

    totals, fault = run_with(online, dims, lose_the_node)
    sizes = online.replay_sizes[0]
    back = ReplayBuffer.recover(tmp_path / "fresh", mirror=root.mirror("replay"))  # the store alone
    kept = seeds(back, back.episode_ids())
    print(f"replay lost with its disk: {len(fault['sealed'])} sealed episodes kept, {len(fault['unsealed'])} unsealed "
          f"lost, {sizes['episodes']} at the end")
    assert fault["sealed"] and fault["sealed"] <= kept  # no sealed episode lost
    assert fault["unsealed"] and not fault["unsealed"] & kept  # the unsealed ones were, and only they
    assert totals["groups"] == 24 and sizes["episodes"] == back.episodes  # learning went on, all on the store


def seeds(buf: ReplayBuffer, ids: set[int]) -> set[int]:
    """The reset seeds of episodes ``ids`` (unique per episode in a run: ids are reused after a loss, seeds not)."""
    return {e["seed"] for e in buf.episode_starts(ids).values()}


def test_a_run_resumed_from_the_store_on_a_fresh_node_after_its_driver_is_killed(ray_local, s3_server, tmp_path):
    import os
    import signal
    import subprocess
    import sys

    import mlflow

    from rapolicy_ray.config.train_config import Budget, train_preset
    from rapolicy_ray.experiment.job import train
    from tests.test_faults import sft_start, wait_for

    uri = s3_server.bucket("driver-kill") + "/run"
    # The SFT start on the store too (an untrained policy: the faults are under test, not learning).
    start, _ = sft_start(tmp_path, "pick-banana")
    pafs.copy_files(str(start), "driver-kill/starts/sft", destination_filesystem=RunRoot.of(uri).fs)
    # Not the MLFLOW_TRACKING_URI an earlier test's mlflow.set_tracking_uri left in this process: the run's own file.
    env = {**{k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"},
           "RAPOLICY_STAGING": str(tmp_path / "node-1"), "RAY_ADDRESS": ray_local.get_runtime_context().gcs_address}
    cmd = [sys.executable, "-m", "rapolicy_ray.cli", "train", "--task", "pick-banana", "--preset", "debug",
           "--run-dir", uri, "--sft-checkpoint", "s3://driver-kill/starts/sft", "--groups", "400",
           "--set", "shard_rows=16", "--quiet"]
    driver = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: len(_store_shards(s3_server, "driver-kill", "run/")) >= 2
                 and any(k.endswith("learner.pt") for k in s3_server.keys("driver-kill", "run/ray_results/")),
                 240, "two sealed shards and a learner checkpoint on the store")
    finally:
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=30)
    sealed = ReplayBuffer.recover(tmp_path / "store-copy", mirror=RunRoot.of(uri).mirror("replay"))
    before = sealed.episode_ids()
    # A fresh node: nothing of node-1's disk, only the store.
    os.environ["RAPOLICY_STAGING"] = str(tmp_path / "node-2")
    try:
        groups = newest_checkpoint_group(uri) + 4  # a few groups more than the killed job reached
        cfg = train_preset("debug").replace(task="pick-banana", shard_rows=16,
                                            budget=Budget(online_minutes=3.0, groups=groups))
        s = train(cfg, uri, resume=True, progress=False, log=lambda *a: None)
    finally:
        del os.environ["RAPOLICY_STAGING"]
    after = ReplayBuffer.recover(tmp_path / "after", mirror=RunRoot.of(uri).mirror("replay"))
    print(f"driver killed: {len(before)} sealed episodes on the store, resumed at group "
          f"{s['learner_restored_from']}, {after.episodes} episodes at the end")
    assert before <= after.episode_ids()  # no sealed episode lost
    assert s["learner_restored_from"][0] is not None and s["learner_restored_from"][0] >= 4
    mlflow.set_tracking_uri(s["mlflow_uri"])
    assert str(tmp_path / "node-2") in s["mlflow_uri"]  # the run's own sqlite file, copied to the fresh node
    runs = mlflow.search_runs(experiment_names=["rapolicy"])
    assert len(runs) == 1 and runs.iloc[0]["run_id"] == s["mlflow_run_id"] and runs.iloc[0]["status"] == "FINISHED"
    assert runs.iloc[0]["artifact_uri"].startswith(f"{uri}/mlflow-artifacts/")
    # The finished run is on the store: record, clocks, SFT start, final policy, checkpoints, artefacts, replay.
    rel = [k[len("run/"):] for k in s3_server.keys("driver-kill", "run/")]
    for name in ("run.json", "train_config.json", "summary.json", "eval.md", "mlflow.db", "online_progress.json"):
        assert name in rel, name
    for folder in ("final_policy/", "sft-start/", "ray_results/learner/", "mlflow-artifacts/"):
        assert any(r.startswith(folder) for r in rel), folder
    assert any(r.startswith("mlflow-artifacts/") and r.endswith("summary.json") for r in rel)
    assert s["run_root"] == uri and after.episodes == len(before) + s["episodes"]
    assert not any((tmp_path / "after").rglob("episode_*.arrow"))  # every episode sealed into the store's shards


def newest_checkpoint_group(uri: str) -> int:
    """The group counter of the store's newest learner checkpoint (a resume restores it, or an earlier one)."""
    import torch

    root = RunRoot.of(uri)
    infos = root.fs.get_file_info(pafs.FileSelector(f"{root.path}/ray_results", recursive=True))
    newest = max((i for i in infos if i.path.endswith("learner.pt")), key=lambda i: i.mtime)
    with root.fs.open_input_stream(newest.path) as f:
        state = torch.load(io.BytesIO(f.read()), weights_only=True)
    return int(state["counters"]["groups"])
