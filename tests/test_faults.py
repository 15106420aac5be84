"""Faults on a real local Ray, nothing mocked: a rollout actor or a learner worker killed, the whole job
stopped and resumed, an operator that raises inside an episode.

Each test runs the debug preset for a few update groups with an untrained
state policy as the SFT start (the faults, not learning, are under test).
"""

import os
import signal
import subprocess
import sys
import threading
import time

import mlflow

from rapolicy_ray.config.builder import Builder
from rapolicy_ray.envs import PROPRIO_DIM, make_env
from rapolicy_ray.experts.operator import NoOperator
from rapolicy_ray.distributed.launch import OnlineRun
from rapolicy_ray.distributed.remote import ray_actors
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.schema import Dims
from rapolicy_ray.rollout.worker import RolloutConfig
from rapolicy_ray.distributed.services import ServiceNames
from rapolicy_ray.experiment.tracking import Tracker, sqlite_uri
from rapolicy_ray.config.train_config import Budget, train_preset

TASK = "pick-banana"


def sft_start(tmp_path, task=TASK):
    """An untrained debug-state policy saved as the SFT checkpoint, and the replay's shapes."""
    env = make_env(task, render=False)
    policy = Policy.build(task, env.task.chunk_len, preset("debug-state").policy, state_dim=env.task.state_dim)
    path = policy.save(tmp_path / "sft")
    return path, Dims(policy.feature_dim, PROPRIO_DIM, policy.chunk_len, policy.action_dim)


def wait_for(predicate, timeout_s: float, what: str):
    t0 = time.time()
    while time.time() - t0 < timeout_s:
        got = predicate()
        if got:
            return got
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def run_with(online: OnlineRun, dims: Dims, fault) -> tuple[dict, dict]:
    """Start the run, inject ``fault(online) -> dict`` from a thread while it runs; (totals, fault's dict)."""
    out: dict = {}

    def inject():
        try:
            out.update(fault(online))
        except BaseException as e:  # noqa: BLE001 - reported by the test, not lost in the thread
            out["error"] = e

    online.start(dims)
    killer = threading.Thread(target=inject, daemon=True)
    killer.start()
    try:
        totals = online.run()
        killer.join(timeout=5)
        if "error" in out:
            raise out["error"]
        return totals, out
    finally:
        online.replay_sizes = _sizes_and_seeds(online)
        online.shutdown()


def _sizes_and_seeds(online: OnlineRun):
    import ray

    return ray.get(online.replay.sizes.remote()), ray.get(online.replay.last_seeds.remote())


def recorded_seeds(replay_dir) -> list[int]:
    return [e["seed"] for e in ReplayBuffer.recover(replay_dir).episode_starts().values()]


def test_rollout_actor_killed_mid_episode_is_restarted_and_training_goes_on(ray_local, tmp_path):
    import ray

    policy_dir, dims = sft_start(tmp_path)
    # Slowed to about 1.5 s per episode, so the kill lands inside one.
    cfg = train_preset("debug").replace(task=TASK, budget=Budget(online_minutes=3.0, groups=24),
                                        rollout=RolloutConfig(realtime_factor=10.0), log_every_s=1.0)
    logs: list[str] = []
    online = OnlineRun(cfg, tmp_path / "run", policy_dir, log=logs.append)

    def kill(o):
        wait_for(lambda: ray.get(o.replay.sizes.remote())["episodes"] >= 3, 60, "3 episodes in replay")
        time.sleep(0.5)  # inside the next episode
        t = time.time()
        ray.kill(o.rollouts[0], no_restart=False)
        return {"killed_at": t}

    totals, fault = run_with(online, dims, kill)
    sizes, _ = online.replay_sizes
    print(f"rollout kill: {totals['episodes']} episodes, {totals['dropped_episodes']} dropped, "
          f"{totals['rollout_restarts']} restarts, {totals['groups']} groups")
    assert totals["rollout_restarts"] == 1 and totals["dropped_episodes"] == 1, totals
    assert any("robot 0 restarted; its unfinished episode" in m for m in logs), logs
    # Every finished episode is in replay, no seed twice, and the restarted actor went on recording.
    assert sizes["episodes"] == totals["episodes"]
    seeds = recorded_seeds(tmp_path / "run" / "replay")
    assert len(seeds) == len(set(seeds)) == totals["episodes"]
    after = [h for h in online.history if h["time"] > fault["killed_at"]]
    assert after, "no episode finished after the restart"
    assert min(h["seed"] for h in after) >= max(h["seed"] for h in online.history if h["time"] <= fault["killed_at"]) + 2
    # Training went on past the kill, to the budget.
    assert any(m["time"] > fault["killed_at"] for m in online.learner_history)
    assert totals["groups"] == 24


def test_learner_worker_killed_restarts_from_the_checkpoint_in_the_same_mlflow_run(ray_local, tmp_path):
    policy_dir, dims = sft_start(tmp_path)
    cfg = train_preset("debug").replace(task=TASK, budget=Budget(online_minutes=3.0, groups=40), log_every_s=1.0)
    tracker = Tracker(sqlite_uri(tmp_path), "learner-kill", "kill")
    online = OnlineRun(cfg, tmp_path / "run", policy_dir, tracker=tracker, log=lambda *a: None)
    ckpt_dir = tmp_path / "run" / "ray_results" / "learner"

    def kill(o):
        pid = wait_for(lambda: o.learner_starts and o.learner_starts[0]["pid"], 90, "the learner's start")
        wait_for(lambda: list(ckpt_dir.glob("checkpoint_*/learner.pt")), 90, "a learner checkpoint")
        time.sleep(1.0)  # the checkpoint's report reaches the Train controller
        os.kill(int(pid), signal.SIGKILL)
        return {"pid": pid, "killed_at": time.time()}

    totals, fault = run_with(online, dims, kill)
    tracker.finish()
    groups = [int(m["learner/groups"]) for m in online.learner_history]
    # The first group after the kill (on the paced clock a learner waiting for robot time may have lost none).
    restart = next(i for i, m in enumerate(online.learner_history) if m["time"] > fault["killed_at"])
    restored = totals["learner_restored_from"]
    print(f"learner kill: pid {fault['pid']}, restored from {restored}, groups {groups[restart - 1]} -> "
          f"{groups[restart]}, final {totals['groups']}")
    assert totals["learner_restarts"] == 1 and restored[0] is None and restored[1] > 0
    assert restored[1] % cfg.checkpoint_every == 0 and restored[1] <= groups[restart - 1]
    # The counter goes back to the checkpoint at most, then only forward, to the budget.
    assert groups[restart] == restored[1] + 1
    assert groups[restart:] == sorted(groups[restart:]) and totals["groups"] == 40
    # One MLflow run holds the learner's metrics from before and after the restart.
    mlflow.set_tracking_uri(sqlite_uri(tmp_path))
    assert len(mlflow.search_runs(experiment_names=["learner-kill"])) == 1
    steps = {m.step for m in mlflow.tracking.MlflowClient().get_metric_history(tracker.run_id, "loss/q")}
    assert {groups[restart - 1], 40} <= steps


def _files_bytes(run) -> dict:
    """Every file of a run's end (final policy, summary) by name, as bytes."""
    return {p.relative_to(run): p.read_bytes() for p in [run / "summary.json", *(run / "final_policy").iterdir()]}


def _one_line_refusal(argv) -> str:
    import contextlib
    import io

    from rapolicy_ray.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(argv)
    assert rc == 2 and len(err.getvalue().strip().splitlines()) == 1, (rc, err.getvalue())
    return err.getvalue()


def test_stopped_job_resumes_from_checkpoint_and_replay_in_the_same_mlflow_run(ray_local, tmp_path):
    from rapolicy_ray.experiment.job import train

    policy_dir, _ = sft_start(tmp_path)
    # Small shards: the first run seals some, and a sealed shard is what the damage below hits.
    cfg = train_preset("debug").replace(task=TASK, budget=Budget(online_minutes=3.0, groups=4), eval_trials=1,
                                        shard_rows=20)
    run = tmp_path / "run"
    quiet = {"progress": False, "log": lambda *a: None, "experiment": "resume"}
    first = train(cfg, run, sft_checkpoint=policy_dir, **quiet)
    before = recorded_seeds(run / "replay")
    # The flags of a resume may extend the budget, not change what is learnt: refused, by name, before any work.
    r = subprocess.run([sys.executable, "-m", "rapolicy_ray.cli", "train", "--resume", str(run), "--seed", "5"],
                       check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "seed: run 0, flags 5" in r.stderr, r.stderr
    # A finished run resumed without new budget, or with less: refused in one line, its end untouched (issue 40).
    end = _files_bytes(run)
    assert "budget is already spent (4 update groups done, the budget is 4)" in _one_line_refusal(
        ["train", "--resume", str(run)])
    assert "--groups N (N > 4)" in _one_line_refusal(["train", "--resume", str(run), "--groups", "2"])
    assert _files_bytes(run) == end
    # A damaged replay file: said on the driver's console, counted, kept aside; every other episode loaded.
    damaged = run / "replay" / "shard_000000.arrow"
    lost = seeds_in(damaged)
    damaged.write_bytes(damaged.read_bytes()[:200])
    lines: list[str] = []
    second = train(cfg.replace(budget=Budget(online_minutes=3.0, groups=8)), run, resume=True,
                   **{**quiet, "log": lines.append})
    after = recorded_seeds(run / "replay")
    print(f"resume: groups {first['groups']} -> {second['groups']} (restored from "
          f"{second['learner_restored_from']}), version {first['final_version']} -> {second['final_version']}, "
          f"replay episodes {len(before)} -> {len(after)}; damaged: {[x for x in lines if 'damaged' in x]}")
    assert any(str(damaged) in x and "unreadable" in x for x in lines), lines
    assert (run / "replay" / "damaged" / damaged.name).is_file()
    assert second["replay_damaged_files"] == 1 and second["replay_episodes_skipped"] == len(lost) >= 1
    kept = [x for x in before if x not in lost]
    assert first["groups"] == 4 and second["groups"] == 8 and second["learner_restored_from"] == [4]
    assert second["final_version"] > first["final_version"]
    assert second["episodes_before"] == len(kept) and len(after) == len(kept) + second["episodes"]
    assert set(kept) <= set(after) and len(set(after)) == len(after)  # the resumed rollout used fresh seeds
    mlflow.set_tracking_uri(sqlite_uri(tmp_path))
    runs = mlflow.search_runs(experiment_names=["resume"])
    assert len(runs) == 1 and second["mlflow_run_id"] == first["mlflow_run_id"]
    assert runs.iloc[0]["status"] == "FINISHED"
    assert runs.iloc[0]["metrics.replay/episodes_skipped"] == len(lost)
    steps = [m.step for m in mlflow.tracking.MlflowClient().get_metric_history(first["mlflow_run_id"], "loss/q")]
    assert max(steps) == 8 and min(steps) <= 4


def seeds_in(replay_file) -> set[int]:
    """The reset seeds of the episodes one replay file holds (one seed per episode)."""
    import pyarrow as pa

    with pa.memory_map(str(replay_file)) as src:
        return set(pa.ipc.open_file(src).read_all().column("seed").to_pylist())


class RaisingOperator(NoOperator):
    """An Operator (the protocol a person's device implements) that fails mid-episode on chosen seeds."""

    def __init__(self, bad_seeds, after_decisions: int = 2):
        self.bad_seeds, self.after = set(bad_seeds), after_decisions
        self.seed, self.decisions = None, 0

    def reset(self, seed=None):
        self.seed, self.decisions = seed, 0

    def begin_decision(self):
        self.decisions += 1
        if self.seed in self.bad_seeds and self.decisions > self.after:
            raise RuntimeError(f"operator device lost at seed {self.seed}")


class RaisingOperatorFactory:
    """``(env, seed) -> Operator``, picklable for the rollout actor."""

    def __init__(self, bad_seeds):
        self.bad_seeds = bad_seeds

    def __call__(self, env, seed):
        return RaisingOperator(self.bad_seeds)


def test_operator_raising_inside_an_episode_drops_it_and_rollout_goes_on(ray_local, tmp_path):
    import ray

    policy_dir, dims = sft_start(tmp_path)
    store_cls, replay_cls, coord_cls, rollout_cls = ray_actors()
    names = ServiceNames.for_new_run()
    coordinator, store = coord_cls.options(name=names.coordinator).remote(), store_cls.options(name=names.store).remote()
    builder = Builder(train_preset("debug").replace(task=TASK), operator_factory=RaisingOperatorFactory({1, 3}))
    replay = replay_cls.options(name=names.replay).remote(builder, dims, str(tmp_path / "replay"))
    actor = rollout_cls.remote(builder, TASK, str(policy_dir), RolloutConfig(), names, 0)
    try:
        started = ray.get(actor.run.remote(max_episodes=5))
        events, counts = ray.get(coordinator.drain_events.remote())
        sizes = ray.get(replay.sizes.remote())
    finally:
        for a in (actor, replay, store, coordinator):
            ray.kill(a)
    print(f"operator raises: {started} episodes started, {counts}, replay {sizes['episodes']}, events {events}")
    assert started == 5 and counts["dropped_episodes"] == counts["failed_episodes"] == 2
    assert sizes["episodes"] == 3 and sorted(recorded_seeds(tmp_path / "replay")) == [0, 2, 4]
    assert [e for e in events if "dropped: RuntimeError: operator device lost at seed" in e] == events
    assert len(events) == 2
