"""A node lost mid-run, on a real multi-node Ray cluster (tests/multinode.py), nothing mocked.

The robot's node goes mid-episode: the run says so, the learner waits on the robot clock, and when a node with
``sim`` joins the robot restarts there with a fresh seed; the learner's node goes: the learner restarts from its
checkpoint on the node that replaces it, in the same MLflow run. The replay's node goes with the run root on the
S3 server: the replay comes back on another node from the store's shards; a robot that never returns ends the run
in one line after ``robot_lost_after_s``, every sealed episode kept.
"""

import json
import shutil
import subprocess
import sys
import time

import mlflow
import pytest

from rapolicy_ray.core.storage import RunRoot
from rapolicy_ray.replay.buffer import ReplayBuffer
from tests.multinode import start_cluster
from tests.test_faults import recorded_seeds, sft_start, wait_for

pytestmark = pytest.mark.slow

TRAIN = [sys.executable, "-m", "rapolicy_ray.cli", "train", "--task", "pick-banana", "--preset", "debug",
         "--seed", "3", "--budget-minutes", "10", "--env", "tests.user_parts:make_short_robot", "--quiet"]


def start_train(tmp_path, cluster, run_dir: str, extra: list[str], env: dict | None = None):
    """The train command on ``cluster`` from an untrained SFT start; its stdout and stderr go to files."""
    policy_dir, _ = sft_start(tmp_path)
    out, err = open(tmp_path / "out.txt", "w"), open(tmp_path / "err.txt", "w")
    cmd = [*TRAIN, "--run-dir", run_dir, "--sft-checkpoint", str(policy_dir), "--mlflow-uri",
           f"sqlite:///{tmp_path}/m.db", "--experiment", "node-loss", *extra]
    return subprocess.Popen(cmd, env={**cluster.env(), **(env or {})}, stdout=out, stderr=err)


def said(tmp_path, text: str) -> bool:
    return text in (tmp_path / "out.txt").read_text()


def progress(run) -> dict:
    path = run / "online_progress.json"
    return json.loads(path.read_text()) if path.exists() else {"episodes": 0, "groups": 0}


def registered_checkpoint_groups(run) -> int:
    """The group of the newest checkpoint the Train controller has registered (what a restarted worker group is
    given; a checkpoint folder on disk is not registered until the controller has polled its report)."""
    path = run / "ray_results" / "learner" / "checkpoint_manager_snapshot.json"
    try:
        latest = json.loads(path.read_text())["latest_checkpoint_result"]
    except (FileNotFoundError, json.JSONDecodeError):  # not written yet, or caught mid-write
        return -1
    return int(latest["metrics"]["groups"]) if latest else -1


def one_mlflow_run(tmp_path) -> "mlflow.entities.Run":
    mlflow.set_tracking_uri(f"sqlite:///{tmp_path}/m.db")
    runs = mlflow.search_runs(experiment_names=["node-loss"], output_format="list")
    assert len(runs) == 1, runs
    return runs[0]


def test_robot_node_then_learner_node_lost_and_replaced_mid_run(tmp_path):
    cluster = start_cluster(("robot", "learner"))
    run = tmp_path / "run"
    try:
        proc = start_train(tmp_path, cluster, str(run), ["--groups", "36", "--rollout-resources", "sim=1",
                                                         "--learner-resources", "learner=1"])
        wait_for(lambda: progress(run)["episodes"] >= 3 and progress(run)["groups"] >= 2, 300,
                 "3 recorded episodes and the learner's first groups")
        cluster.command("remove robot")
        removed_at = time.time()
        wait_for(lambda: said(tmp_path, "robot 0 (on node"), 60, "the driver saying the robot is gone")
        # The learner waits on the robot clock: no robot time, no groups (beyond the lead the clock allows).
        stalled = progress(run)["groups"]
        time.sleep(4.0)
        assert progress(run)["groups"] <= stalled + 1
        robot = cluster.command("add robot")["node"]
        wait_for(lambda: said(tmp_path, "robot 0 is back on node"), 120, "the robot back on the new node")
        back_at, progress_at_back = time.time(), progress(run)["groups"]
        # A learner checkpoint the Train controller holds, written after the robot came back; then the learner's
        # node goes and another joins.
        wait_for(lambda: registered_checkpoint_groups(run) > progress_at_back, 300,
                 "a learner checkpoint after the robot's return, registered by the Train controller")
        cluster.command("remove learner")
        learner = cluster.command("add learner")["node"]
        assert proc.wait(timeout=600) == 0, (tmp_path / "err.txt").read_text()[-3000:]
    finally:
        cluster.stop()
    summary = json.loads((run / "summary.json").read_text())
    where = json.loads((run / "placement.json").read_text())
    log = (tmp_path / "out.txt").read_text()
    print(f"node loss: robot gone {back_at - removed_at:.0f} s, {summary['episodes']} episodes, restarts "
          f"{summary['rollout_restarts']} rollout / {summary['learner_restarts']} learner (restored from "
          f"{summary['learner_restored_from']}), groups {summary['groups']}")
    # Each role ended on the node that replaced its lost one.
    assert where["roles"]["rollout-0"] == [robot] and where["roles"]["learner"] == [learner]
    # The robot: restarted once, its unfinished episode dropped, every recorded episode in the replay, no seed twice.
    assert summary["rollout_restarts"] == 1 and summary["dropped_episodes"] == 1
    seeds = recorded_seeds(run / "replay")
    assert len(seeds) == len(set(seeds)) == summary["replay_episodes"]
    # The learner: restarted once from a checkpoint past the start, on to the budget's groups.
    assert summary["learner_restarts"] == 1 and summary["learner_restored_from"][1] > progress_at_back
    assert summary["groups"] == 36 and "learner started" in log
    # One MLflow run holds the learner's losses from before the robot left to the budget's end.
    run_id = one_mlflow_run(tmp_path).info.run_id
    steps = {m.step for m in mlflow.tracking.MlflowClient().get_metric_history(run_id, "loss/q")}
    assert min(steps) <= stalled and max(steps) == 36


def test_replay_node_lost_on_a_store_root_then_a_robot_that_never_returns(tmp_path, s3_server):
    uri = s3_server.bucket("node-loss") + "/run"
    staging = tmp_path / "staging"
    cluster = start_cluster(("robot", "replay"))  # started after the S3 server: its nodes reach the store
    local = RunRoot.of(uri, staging).local
    mirror = RunRoot.of(uri).mirror("replay")

    def sealed() -> list[str]:
        return [k for k in s3_server.keys("node-loss", "run/replay/") if k.endswith(".arrow")]

    try:
        proc = start_train(tmp_path, cluster, uri, [
            "--groups", "400", "--rollout-resources", "sim=1", "--replay-resources", "replay=1",
            "--set", "shard_rows=16", "--set", "robot_lost_after_s=15"], env={"RAPOLICY_STAGING": str(staging)})
        wait_for(lambda: len(sealed()) >= 2, 240, "two sealed shards on the store")
        cluster.command("remove replay")
        before = ReplayBuffer.recover(tmp_path / "copy-before", mirror=mirror).episode_ids()
        shutil.rmtree(local / "replay")  # the lost node's disk went with it: only the store has the shards
        cluster.command("add replay")
        wait_for(lambda: said(tmp_path, "replay restarted on node"), 120, "the replay back on the new node")
        n = len(sealed())
        wait_for(lambda: len(sealed()) > n, 240, "a shard sealed by the restarted replay")
        cluster.command("remove robot")  # and no node with `sim` joins again
        assert proc.wait(timeout=300) == 2
    finally:
        cluster.stop()
    err = (tmp_path / "err.txt").read_text().strip().splitlines()
    assert "robot 0 has not answered for" in err[-1] and "--resume" in err[-1], err[-5:]
    # Nothing sealed was lost, the episodes recorded after the restart were sealed to the store at the stop, and
    # no seed was used twice.
    after = ReplayBuffer.recover(tmp_path / "copy-after", mirror=mirror)
    assert before <= after.episode_ids() and after.episodes > len(before)
    seeds = [e["seed"] for e in after.episode_starts().values()]
    assert len(seeds) == len(set(seeds))
    got = one_mlflow_run(tmp_path)
    assert got.info.status == "FAILED" and "robot 0 has not answered" in got.data.tags["error"]
    print(f"replay node loss: {len(before)} sealed episodes before, {after.episodes} on the store at the stop")
