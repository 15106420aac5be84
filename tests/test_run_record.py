"""Without Ray: placement options, the run record a resume reads back, the rollout ledger, the tracking URI,
and the learner's device plumbing on CPU."""

import os

import numpy as np
import pytest
import torch

from rapolicy_ray.cli import build_parser, main, train_config_from_args
from rapolicy_ray.config.placement import Placement
from rapolicy_ray.workflows.evaluate import EvalResult
from rapolicy_ray.distributed.run_files import damage_report, read_progress, write_progress
from rapolicy_ray.experiment.resume import (RunRecord, check_budget_left, check_not_older, check_resume,
                                            config_for_resume, read_run_record, write_run_record)
from rapolicy_ray.distributed.services import Coordinator
from rapolicy_ray.experiment.tracking import default_uri, sqlite_uri
from rapolicy_ray.config.train_config import Budget, TrainConfig, train_preset


def test_placement_options_and_bad_input():
    p = Placement(num_cpus=1, resources={"sim": 1})
    assert p.actor_options() == {"num_cpus": 1, "num_gpus": 0.0, "resources": {"sim": 1}}
    assert p.per_worker() == {"CPU": 1.0, "sim": 1.0}
    assert TrainConfig().learner_placement.per_worker() == {"CPU": 1.0}
    assert TrainConfig().rollout_placement.actor_options()["num_cpus"] == 0  # today's behaviour
    with pytest.raises(ValueError, match="give CPUs and GPUs as num_cpus"):
        Placement(resources={"GPU": 1})
    with pytest.raises(ValueError, match="'num_cpus' must be a finite number >= 0"):
        Placement(num_cpus=-1)
    with pytest.raises(ValueError, match="rollout_max_restarts and learner_max_failures must be >= 0"):
        TrainConfig(rollout_max_restarts=-1)


def record(tmp_path, cfg):
    rec = RunRecord(cfg, str(tmp_path / "sft"), EvalResult("pick-banana", [("pick", 1, 3)], [40]),
                    sqlite_uri(tmp_path), "exp", "abc123")
    write_run_record(tmp_path, rec)
    return rec


def test_run_record_round_trips_the_config_and_the_sft_start(tmp_path):
    cfg = train_preset("debug").replace(task="pick-banana", rollout_placement=Placement(1, 0, {"sim": 1}))
    rec = record(tmp_path, cfg)
    back = read_run_record(tmp_path)
    assert back.config == cfg and back.sft_eval == rec.sft_eval and back.mlflow_run_id == "abc123"
    with pytest.raises(FileNotFoundError, match="no train_config.json or run.json"):
        read_run_record(tmp_path / "elsewhere")


def test_resume_may_extend_the_budget_but_not_change_what_is_learnt(tmp_path):
    cfg = train_preset("debug").replace(task="pick-banana")
    assert check_resume(cfg, cfg.replace(budget=Budget(groups=40), use_gpu=True)).budget.groups == 40
    with pytest.raises(ValueError, match="learner_workers: run 1, flags 2; seed: run 0, flags 3"):
        check_resume(cfg, cfg.replace(seed=3, learner_workers=2))
    with pytest.raises(ValueError, match="trains on task 'pick-banana', the flags say 'plug-charger'"):
        check_resume(cfg, cfg.replace(task="plug-charger"))


def test_a_spent_budget_is_refused_by_each_limit_it_reached(tmp_path):
    write_progress(tmp_path, online_s=90.0, robot_s=600.0, groups=16, episodes=7)
    assert read_progress(tmp_path) == {"online_s": 90.0, "robot_s": 600.0, "groups": 16, "episodes": 7}
    check_budget_left(tmp_path, Budget(online_minutes=3.0, groups=17))  # one group left: goes on
    with pytest.raises(ValueError, match=r"16 update groups done, the budget is 5\); extend it with --groups N "
                                         r"\(N > 16\)"):
        check_budget_left(tmp_path, Budget(online_minutes=3.0, groups=5))
    with pytest.raises(ValueError, match=r"10 robot minutes done, the budget is 10; 1.5 online minutes done, the "
                                         r"budget is 1.5\); extend it with --robot-minutes N \(N > 10\) and "
                                         r"--budget-minutes N \(N > 1.5\)"):
        check_budget_left(tmp_path, Budget(online_minutes=1.5, robot_minutes=10.0))
    check_budget_left(tmp_path / "never-ran", Budget(groups=1))  # no progress file: nothing spent
    (tmp_path / "online_progress.json").write_text("{")
    with pytest.raises(ValueError, match="online_progress.json is unreadable"):
        read_progress(tmp_path)


def test_an_older_end_is_never_written_over_a_newer_one(tmp_path):
    check_not_older(tmp_path / "summary.json", 0, 0)  # no earlier end
    (tmp_path / "summary.json").write_text('{"final_version": 12, "groups": 12}')
    check_not_older(tmp_path / "summary.json", 12, 12)
    with pytest.raises(RuntimeError, match=r"final_version 0 < 12, groups 0 < 12\); final_policy and summary.json "
                                           "are kept"):
        check_not_older(tmp_path / "summary.json", 0, 0)


def test_a_damage_report_names_each_file_and_counts_the_episodes_lost():
    damaged = [{"file": "replay/shard_000000.arrow", "set_aside": "replay/damaged/shard_000000.arrow",
                "error": "Not an Arrow file"}]
    counts, lines = damage_report({"damaged": damaged, "episodes_read": 3}, recorded=5)
    assert counts == {"replay_damaged_files": 1, "replay_episodes_skipped": 2}
    assert "replay/shard_000000.arrow is unreadable (Not an Arrow file)" in lines[0]
    assert "kept as replay/damaged/shard_000000.arrow" in lines[0] and "(2 skipped)" in lines[1]
    assert damage_report({"damaged": [], "episodes_read": 5}, recorded=5) == (
        {"replay_damaged_files": 0, "replay_episodes_skipped": 0}, [])


def test_resume_command_line_reads_the_run_config_and_refuses_contradictions(tmp_path, capsys):
    cfg = train_preset("debug").replace(task="pick-banana")
    record(tmp_path, cfg)
    parse = build_parser().parse_args
    got = config_for_resume(parse(["train", "--resume", str(tmp_path), "--groups", "9"]), train_config_from_args)
    assert got == cfg.replace(budget=Budget(online_minutes=cfg.budget.online_minutes, groups=9))
    # The original command line plus --resume gives back the run's config.
    again = parse(["train", "--resume", str(tmp_path), "--task", "pick-banana", "--preset", "debug"])
    assert config_for_resume(again, train_config_from_args) == cfg
    assert main(["train", "--resume", str(tmp_path), "--set", "learner.lr=0.1"]) == 2
    assert "learner.lr: run 0.0003, flags 0.1" in capsys.readouterr().err
    assert main(["train", "--groups", "3"]) == 2
    assert "--task is required (unless --resume RUN_DIR)" in capsys.readouterr().err


def test_use_gpu_and_rollout_resources_flags_set_the_config(capsys):
    args = build_parser().parse_args(["train", "--task", "pick-banana", "--preset", "debug", "--use-gpu",
                                      "--rollout-resources", '{"sim": 1}', "--set", "rollout_placement.num_cpus=1"])
    cfg = train_config_from_args(args)
    assert cfg.use_gpu and cfg.rollout_placement == Placement(num_cpus=1, resources={"sim": 1})
    assert main(["train", "--task", "pick-banana", "--rollout-resources", "{sim}"]) == 2
    assert "--rollout-resources '{sim}' is not JSON" in capsys.readouterr().err
    assert not train_config_from_args(build_parser().parse_args(["train", "--task", "pick-banana"])).use_gpu


def test_rollout_resources_also_take_quote_free_pairs_for_rayjob_entrypoints(capsys):
    from rapolicy_ray.config.placement import parse_resources

    assert parse_resources("sim=1") == {"sim": 1.0} == parse_resources('{"sim": 1}')
    assert parse_resources(" sim=0.5, robot_arm=1 ") == {"sim": 0.5, "robot_arm": 1.0}
    for bad in ("sim", "sim=one", "=1", ","):
        assert main(["train", "--task", "pick-banana", "--rollout-resources", bad]) == 2
        err = capsys.readouterr().err
        assert "--rollout-resources" in err and "sim=1" in err and "Traceback" not in err, err


def test_tracking_uri_from_the_environment_before_sqlite(tmp_path, monkeypatch):
    import subprocess
    import sys

    assert default_uri(tmp_path) == sqlite_uri(tmp_path)  # conftest: no variable in the tests
    assert default_uri(tmp_path, env_uri="http://mlflow.example:5000") == "http://mlflow.example:5000"
    # A process started with the variable uses it.
    env = {**os.environ, "MLFLOW_TRACKING_URI": "http://mlflow.example:5000"}
    out = subprocess.run([sys.executable, "-c", "from rapolicy_ray.experiment.tracking import default_uri; print(default_uri('.'))"],
                         check=True, capture_output=True, text=True, env=env, timeout=60).stdout
    assert out.strip() == "http://mlflow.example:5000"


def test_coordinator_ledger_counts_a_restart_and_its_lost_episode_and_never_reuses_an_index():
    c = Coordinator({0: 7})
    assert c.register_rollout(0) is False
    assert c.claim_episode(0) == 7
    c.push_rollout({"robot_id": 0})
    assert c.claim_episode(0) == 8                     # running when the actor dies
    assert c.register_rollout(0) is True               # Ray ran the constructor again
    assert c.claim_episode(0) == 9
    c.episode_failed(0, 9, "RuntimeError: boom")
    events, counts = c.drain_events()
    assert counts == {"dropped_episodes": 2, "failed_episodes": 1, "rollout_restarts": 1}
    assert events == ["rollout: robot 0 restarted; its unfinished episode 8 was dropped",
                      "rollout: robot 0 episode 9 dropped: RuntimeError: boom"]
    c.stop()
    assert c.claim_episode(0) is None


def test_learner_on_an_explicit_cpu_device_matches_the_default():
    from rapolicy_ray.learner.learner import Learner
    from tests.test_learner import A, F, H, P, bandit_batches, make_learner

    a = make_learner()
    torch.manual_seed(0)
    actor = type(a.actor)(F, P, H, A, a.actor.config)
    b = Learner(actor, F, P, a.config, device=torch.device("cpu"))
    assert b.device.type == "cpu" and next(b.critic.parameters()).device.type == "cpu"
    batches = bandit_batches(np.random.default_rng(0), 25, 64)
    assert a.update_group(batches)["loss/q"] == b.update_group(batches)["loss/q"]
    assert all(isinstance(v, np.ndarray) for v in b.actor_numpy_state().values())


def test_a_window_logs_the_same_values_in_every_mode():
    """Window.values: what the concurrent run logs live and the sequential run from its history (one definition)."""
    from rapolicy_ray.core.metrics import EPISODES, INTERVENTION_RATE, SUCCESS_RATE, Window

    eps = [{"autonomous": True, "intervened": False, "robot_seconds": 10.0, "idle_s": 1.0, "steps": 100,
            "operator_steps": 0, "takeovers": []},
           {"autonomous": False, "intervened": True, "robot_seconds": 10.0, "idle_s": 0.0, "steps": 100,
            "operator_steps": 30, "takeovers": ["no progress", "dropped", "no progress"], "sync_latency_s": 0.2}]
    v = Window.of(eps).values(episodes=7)
    assert v[SUCCESS_RATE] == v[INTERVENTION_RATE] == 0.5 and v[EPISODES] == 7
    assert v["operator/step_share"] == 0.15 and v["operator/takeovers_per_episode"] == 1.5
    assert v["operator/takeovers/no_progress"] == 1.0 and v["time/robot_idle_fraction"] == 0.05
    assert v["sync/latency_s"] == 0.2


def test_a_records_instrument_cache_from_before_an_instrument_is_read_again(tmp_path):
    """A cache beside a run that lacks an instrument recorded since is refreshed from the run's MLflow store."""
    import json

    from mlflow.tracking import MlflowClient

    from rapolicy_ray.experiment.records import RECORDED, run_instruments

    uri = sqlite_uri(tmp_path)
    client = MlflowClient(uri)
    run_id = client.create_run(client.create_experiment("e")).info.run_id
    for step, value in enumerate([9.0, 9.0, 1.0]):  # the last third's mean: 1.0
        client.log_metric(run_id, "critic/mc_gap_summoning", value, step=step)
    summary = {"mlflow_uri": uri, "mlflow_run_id": run_id}
    (tmp_path / "instruments_summary.json").write_text(json.dumps({"critic/adv_std": 0.5}))  # older, stale
    got = run_instruments(summary, tmp_path)
    assert got["critic/mc_gap_summoning"] == pytest.approx(1.0)
    assert set(got) == {key for _, key in RECORDED}
    assert got["critic/adv_std"] != got["critic/adv_std"]  # never logged here: NaN, not the stale cache's value
    assert json.loads((tmp_path / "instruments_summary.json").read_text()).keys() == got.keys()

    # A run copied without its MLflow store: the cache's values stand, the instrument recorded since reads NaN.
    other = tmp_path / "copied"
    other.mkdir()
    (other / "instruments_summary.json").write_text(json.dumps({"critic/adv_std": 0.5}))
    kept = run_instruments({"mlflow_uri": sqlite_uri(other), "mlflow_run_id": "0" * 32}, other)
    assert kept["critic/adv_std"] == 0.5 and kept["critic/mc_gap_summoning"] != kept["critic/mc_gap_summoning"]
