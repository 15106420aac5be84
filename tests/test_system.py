"""The whole online system on a real local Ray: rollout and learning at once, MLflow, Arrow shards."""

import time
from dataclasses import replace

import mlflow
import numpy as np
import pytest

from rapolicy_ray.config.builder import Builder
from rapolicy_ray.data.demos import read_demos
from rapolicy_ray.experiment.job import train
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.experiment.tracking import sqlite_uri
from rapolicy_ray.config.train_config import train_preset


def test_end_to_end_debug_run_two_learner_workers(ray_local, tmp_path):
    # offline_demos: the SFT start's 2 demos initialise the replay (SPEC §2), as the five-task setting asks.
    cfg = train_preset("debug").replace(task="pick-banana", learner_workers=2, offline_demos=True, record_episodes=True)
    # The actor reset (variant actor-reset) at group 3, on both workers at once: a fresh actor from demo rows.
    cfg = cfg.replace(learner=replace(cfg.learner, actor_reset_group=3, actor_reset_steps=30))
    t0 = time.time()
    lines = []
    s = train(cfg, tmp_path / "run", experiment="e2e", progress=False, log=lines.append)
    elapsed = time.time() - t0
    print(f"end-to-end debug run: {elapsed:.0f} s, {s['episodes']} episodes, {s['groups']} groups")
    # Rollout used several published policies while learning went on.
    assert len([v for v in s["policy_versions_used"] if v > 0]) >= 3, s["policy_versions_used"]
    assert s["groups"] == cfg.budget.groups and s["episodes"] > 0
    # Within one episode the policy version never goes back, and it moves between episodes.
    for h in s["episodes_history"]:
        assert h["policy_versions"] == sorted(h["policy_versions"])
    # MLflow (sqlite) holds the run with SPEC §6 metrics against both clocks.
    mlflow.set_tracking_uri(sqlite_uri(tmp_path))
    runs = mlflow.search_runs(experiment_names=["e2e"])
    assert len(runs) == 1 and runs.iloc[0]["status"] == "FINISHED"
    client = mlflow.tracking.MlflowClient()
    rid = s["mlflow_run_id"]
    for key in ("loss/q", "loss/v", "loss/actor", "critic/v_mean", "actor/weight_mean", "time/group_s",
                "rollout/success_rate", "rollout/intervention_rate", "robot_time/rollout/success_rate",
                "replay/online_size", "eval/success_rate",
                # the instruments (issue 11): critic against the Monte-Carlo return, weights, actor, operator
                "critic/v_mc_bias", "critic/adv_std", "actor/weight_ess", "actor/weight_mean_demo",
                "actor/latent_spread", "operator/step_share", "time/learner_pace_wait_s"):
        assert client.get_metric_history(rid, key), key
    assert [m.value for m in client.get_metric_history(rid, "actor/reset_steps")] == [30.0]  # once, every step
    assert (tmp_path / "run" / "instruments.png").stat().st_size > 10_000  # rapolicy diagnose's figure
    # Periodic noise-free evaluation (every 0.1 robot minutes in debug): published weights, on both clocks,
    # each with its Wilson interval; the final evaluation is the latest eval/ value.
    periodic = s["periodic_eval"]
    assert len(periodic) >= 2 and all(p["trials"] == 2 and p["ci_low"] <= p["successes"] / 2 <= p["ci_high"]
                                      for p in periodic), periodic
    assert [p["robot_s"] for p in periodic] == sorted(p["robot_s"] for p in periodic)
    assert all(p["version"] > 0 for p in periodic)  # newest published weights, not the SFT start
    assert sum(line.startswith("eval at robot ") for line in lines) == len(periodic)
    evals = client.get_metric_history(rid, "eval/success_rate")
    assert len(evals) == len(periodic) + 1
    assert len(client.get_metric_history(rid, "robot_time/eval/ci_high")) == len(periodic)
    assert runs.iloc[0]["metrics.eval/trials"] == cfg.eval_trials  # the final evaluation, not a periodic one
    # Each of the job's six stages (encoder, demos, SFT, its evaluation, online, final evaluation) announced
    # itself, of how many, and the job ended with their times.
    starts = [line for line in lines if line.startswith("[stage ") and ": " not in line]
    assert [line.split("]")[0] for line in starts] == [f"[stage {k}/6" for k in range(1, 7)], starts
    assert len(s["stage_seconds"]) == 6 and any(line.startswith("stage times:\n| stage | time |") for line in lines)
    assert runs.iloc[0]["params.learner_workers"] == "2"
    # Artefacts beside the sqlite file, not in ./mlruns of whatever the working directory is.
    assert runs.iloc[0]["artifact_uri"].startswith((tmp_path / "artifacts").resolve().as_uri())
    assert any((tmp_path / "artifacts").rglob("summary.json"))
    # Every finished episode is in the Arrow replay on disk, and whole (every step) in the rollout's recording.
    back = ReplayBuffer.recover(tmp_path / "run" / "replay")
    assert back.episodes == s["episodes"] + cfg.sft_demos
    recorded = read_demos(tmp_path / "run" / "episodes" / "robot-0")
    assert len(set(recorded.column("episode_id").to_pylist())) == s["episodes"]
    assert len(recorded) == sum(h["steps"] for h in s["episodes_history"])
    assert np.isfinite(back.store.cols["chunk_return"][: back.store.n]).all()
    # The offline demos came first and sit whole in the demo buffer; the first group already sampled them.
    offline = back.store.cols["policy_version"][: back.store.n] == -1
    assert offline[:offline.sum()].all() and set(np.flatnonzero(offline)) <= set(back.demo_rows())
    assert client.get_metric_history(rid, "replay/demo_size")[0].value >= offline.sum()


def test_replay_actor_killed_rebuilds_from_its_shards(ray_local, tmp_path):
    import ray

    from rapolicy_ray.distributed.remote import ray_actors
    from tests.test_replay import DIMS, episode

    _, replay_cls, _, _ = ray_actors()
    # As launch.OnlineRun makes it: Ray restarts it, and calls in flight are retried on the new one.
    build = Builder(train_preset("debug").replace(shard_rows=20, replay_capacity=None, fastest_successes=20))
    a = replay_cls.options(max_restarts=1, max_task_retries=-1).remote(build, DIMS, str(tmp_path))
    ray.get([a.add_episode.remote(episode(6, success=i % 2 == 0, length=80 - i, intervene=[1] if i % 4 == 0 else (),
                                          seed=i)) for i in range(45)])
    before, fastest = ray.get(a.sizes.remote()), ray.get(a.fastest_episodes.remote())
    ray.kill(a, no_restart=False)  # a crash: the same handle, a restarted actor behind it
    # The kill lands asynchronously: the restarted actor is the one that read its shards back.
    deadline = time.time() + 60
    while ray.get(a.recovery.remote())["episodes_read"] != 45:
        assert time.time() < deadline, "the replay actor was not restarted from its shards within 60 s"
        time.sleep(0.1)
    assert ray.get(a.sizes.remote()) == before           # zero finished transitions lost, demo buffer the same
    assert ray.get(a.fastest_episodes.remote()) == fastest and len(fastest) == 20  # of 23 successes
    ray.get(a.begin_group.remote())
    batch = ray.get(a.sample.remote(2, 8))
    assert batch["features"].shape == (2, 8, DIMS.feature_dim) and batch["is_demo"].sum() == 8
    # A run directory opened again without recovery is refused: nothing recorded is overwritten.
    b = replay_cls.remote(build, DIMS, str(tmp_path))
    with pytest.raises(ray.exceptions.RayActorError, match="already holds recorded replay"):
        ray.get(b.sizes.remote())
    ray.kill(a)


def test_non_finite_loss_stops_the_learner_and_keeps_the_last_good_weights(ray_local, tmp_path):
    from rapolicy_ray.learner.learner import LearnerConfig

    # An absurd learning rate overflows the parameters after the first step.
    cfg = train_preset("debug").replace(task="pick-banana",
                                        learner=LearnerConfig(batch_size=32, critic_warmup=40, lr=1e30))
    s = train(cfg, tmp_path / "run", experiment="nan", progress=False, log=lambda *a: None)
    assert s["final_version"] == 0 and s["groups"] <= 1   # nothing was published
    assert s["policy_versions_used"] == [0]
    mlflow.set_tracking_uri(sqlite_uri(tmp_path))
    run = mlflow.tracking.MlflowClient().get_run(s["mlflow_run_id"])
    assert "non-finite loss/q" in run.data.tags["learner_error"]
    assert run.info.status == "FINISHED" and s["episodes"] > 0


def test_learner_checkpoint_holds_models_counters_and_the_mlflow_run(ray_local, tmp_path):
    import torch

    from rapolicy_ray.policy.policy import Policy

    # The averaged actor (variant actor-average): the weight store's policy, so the run ends on it.
    cfg = train_preset("debug").replace(task="stack-blocks")
    cfg = cfg.replace(learner=replace(cfg.learner, actor_average=0.3))
    s = train(cfg, tmp_path / "run", experiment="ckpt", progress=False, log=lambda *a: None)
    files = sorted((tmp_path / "run" / "ray_results").rglob("learner.pt"))
    assert files, "no learner checkpoint written"
    state = torch.load(files[-1], weights_only=True)
    assert state["mlflow_run_id"] == s["mlflow_run_id"]
    assert state["counters"]["groups"] in {4, 8, 12} and {"critic", "target", "actor", "opt_critic"} <= set(state)
    final = Policy.load(tmp_path / "run" / "final_policy").actor.state_dict()
    assert state["counters"]["groups"] == s["groups"]  # the last checkpoint is the last group's
    assert all(torch.equal(v, state["actor_average"][k]) for k, v in final.items())
    assert not torch.equal(final["out.1.weight"], state["actor"]["out.1.weight"])
