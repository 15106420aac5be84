"""Sequential (collect-then-train) mode: same components, rounds instead of concurrency."""

import pytest

from rapolicy_ray.data.record import record_demos
from rapolicy_ray.envs import TASKS
from rapolicy_ray.learner.learner import LearnerConfig
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.distributed.sequential import run_sequential
from rapolicy_ray.config.train_config import Budget, SequentialConfig, train_preset
from rapolicy_ray.core.metrics import RunLog
from rapolicy_ray.experiment.tracking import Tracker


def test_rounds_alternate_collection_and_training(tmp_path):
    record_demos("stack-blocks", 1, seed=0, out=tmp_path / "demos", image_size=None, progress=False)
    policy = Policy.build("stack-blocks", 10, preset("debug-state").policy, state_dim=TASKS["stack-blocks"].state_dim)
    ckpt = policy.save(tmp_path / "sft")
    cfg = train_preset("debug").replace(task="stack-blocks", budget=Budget(online_minutes=5, groups=6),
                                        learner=LearnerConfig(batch_size=16, critic_warmup=20),
                                        sequential=SequentialConfig(episodes_per_round=2, groups_per_round=3))
    tracker = Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}", "seq", "rounds")
    logged = []  # after each round (its "sequential: ..." line): the rollout windows and groups MLflow holds

    def log(line):
        if not line.startswith("sequential:"):
            return
        history = tracker.client.get_metric_history
        logged.append((len(history(tracker.run_id, "rollout/episodes")), len(history(tracker.run_id, "loss/q"))))

    out = run_sequential(cfg, ckpt, tmp_path / "run", log=log, run_log=RunLog(tracker))
    assert out["groups"] == 6 and out["episodes"] == 4
    # Logged as each round ends (not after the run), by the concurrent run's logger: a window of the round's two
    # episodes (rollout/episodes counts them), then its three groups at their numbers.
    assert logged == [(1, 3), (2, 6)]
    episodes = tracker.client.get_metric_history(tracker.run_id, "rollout/episodes")
    assert [m.value for m in episodes] == [2, 4]
    assert tracker.client.get_metric_history(tracker.run_id, "operator/step_share")
    versions = [h["policy_versions"] for h in out["history"]]
    # Round 1 collected with version 0, round 2 with the weights deployed after 3 groups.
    assert versions[:2] == [[0], [0]] and versions[2:] == [[3], [3]]
    assert (tmp_path / "run" / "replay" / "open").exists()


@pytest.mark.slow  # a training run or its own Ray head: the whole suite, not make test-fast
def test_a_sequential_runs_wall_is_its_robot_time_plus_its_groups(tmp_path):
    """Issue 16: collect-then-train on the robot clock; rounds at the concurrent update-to-data ratio; the wall, the
    robot's share of it and the periodic evaluation against the three clocks, in the summary and in MLflow."""
    import mlflow

    from rapolicy_ray.config.variants import apply_variant
    from rapolicy_ray.experiment.job import train

    cfg = apply_variant(train_preset("debug").replace(task="plug-charger", budget=Budget(online_minutes=5.0,
                                                                                          robot_minutes=1.0)),
                        "sequential")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = train(cfg, tmp_path / "run", mlflow_uri=uri, experiment="seq", progress=False, log=lambda *a: None)
    per_group = cfg.robot_seconds_per_group
    assert s["mode"] == "sequential" and s["groups"] > 0 and s["robot_s"] >= 60.0
    assert abs(s["sim_wall_s"] - (s["robot_s"] + s["groups"] * per_group)) <= 0.01 * s["sim_wall_s"]
    assert abs(s["robot_utilisation"] - s["robot_s"] / s["sim_wall_s"]) < 1e-9 and s["robot_utilisation"] < 0.9
    # Matched rounds: about one group per robot_seconds_per_group collected (the last round may be cut short).
    assert s["groups"] <= s["robot_s"] / per_group + 1 and s["groups"] >= 0.5 * s["robot_s"] / per_group
    walls = [h["sim_wall_s"] for h in s["episodes_history"]]
    # Each episode's whole report, as a concurrent run keeps it: take-overs and their reasons, operator steps.
    assert all({"takeovers", "operator_steps", "steps", "robot_seconds"} <= set(h) for h in s["episodes_history"])
    assert all(len(h["takeovers"]) > 0 for h in s["episodes_history"] if h["intervened"])
    assert walls == sorted(walls) and walls[-1] < s["sim_wall_s"]
    assert s["periodic_eval"] and all(e["sim_wall_s"] >= e["robot_s"] for e in s["periodic_eval"])
    client = mlflow.tracking.MlflowClient(uri)
    # The same window metrics as a concurrent run logs live (Window.values), the operator's among them.
    for name in ("sim_wall/rollout/success_rate", "sim_wall/eval/success_rate", "time/robot_utilisation",
                 "operator/step_share", "robot_time/operator/takeovers_per_episode"):
        assert client.get_metric_history(s["mlflow_run_id"], name), name
