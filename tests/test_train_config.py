"""Bad input to the training job: a clear error before anything starts."""

import dataclasses
import json
import subprocess
import sys

import pytest

from rapolicy_ray.cli import build_parser, train_config_from_args
from rapolicy_ray.learner.learner import LearnerConfig
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.config.train_config import Budget, TrainConfig, train_preset


def test_unknown_preset_names_the_closest():
    with pytest.raises(ValueError, match="Did you mean 'debug'"):
        train_preset("debgu")


def test_batch_must_split_across_learner_workers():
    with pytest.raises(ValueError, match="not divisible by 3 learner workers"):
        TrainConfig(learner_workers=3)
    assert TrainConfig(learner_workers=2, learner=LearnerConfig(batch_size=112)).learner_workers == 2


@pytest.mark.parametrize("kw", [{"online_minutes": 0}, {"online_minutes": -1}, {"groups": 0},
                                {"online_minutes": None, "robot_minutes": None, "groups": None}])
def test_budget_must_be_positive(kw):
    with pytest.raises(ValueError, match="budget"):
        Budget(**kw)


def test_flat_params_cover_every_field():
    flat = TrainConfig().flat()
    assert flat["learner.losses.beta"] == "0.5" and flat["operator.patience"] == "4"
    assert flat["learner.batch_size"] == "112" and flat["learner.critic_warmup"] == "2560"


def test_train_refuses_a_checkpoint_of_another_task_before_starting(tmp_path):
    ckpt = Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10).save(tmp_path / "plug")
    r = subprocess.run([sys.executable, "-m", "rapolicy_ray.cli", "train", "--task", "pick-banana", "--preset", "debug",
                        "--sft-checkpoint", str(ckpt), "--run-dir", str(tmp_path / "run")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "is for task 'plug-charger', not 'pick-banana'" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "run" / "replay").exists()
    r = subprocess.run([sys.executable, "-m", "rapolicy_ray.cli", "train", "--task", "pick-banana", "--preset", "debug",
                        "--budget-minutes", "0", "--run-dir", str(tmp_path / "run")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "argument --budget-minutes: must be a finite number > 0, got 0" in r.stderr


def test_set_overrides_reach_the_config_and_round_trip_through_json():
    import dataclasses
    import json

    from rapolicy_ray.cli import build_parser, train_config_from_args
    from rapolicy_ray.config.overrides import config_from_dict

    args = build_parser().parse_args(["train", "--task", "plug-charger", "--preset", "debug", "--learner-workers", "3",
                                      "--set", "learner.batch_size=111", "--set", "learner.losses.beta=0.1",
                                      "--set", "operator.enabled=off", "--set", "replay_capacity=none",
                                      "--set", "budget.groups=7"])
    cfg = train_config_from_args(args)
    assert (cfg.learner_workers, cfg.learner.batch_size, cfg.learner.losses.beta) == (3, 111, 0.1)
    assert cfg.operator.enabled is False and cfg.replay_capacity is None and cfg.budget.groups == 7
    # Untouched fields keep the preset's values.
    assert cfg.learner.critic == train_preset("debug").learner.critic
    back = config_from_dict(TrainConfig, json.loads(json.dumps(dataclasses.asdict(cfg))))
    assert back == cfg


def test_the_vision_train_preset_is_the_state_learner_on_the_cameras():
    # Issue 13's comparison of cameras against privileged state changes the features and nothing else.
    vision, state = train_preset("vision"), train_preset("state")
    assert vision.start_preset().policy == preset("default").policy
    assert vision.start_preset().policy.encoder != state.start_preset().policy.encoder
    assert vision.replace(policy_preset="state") == state


def test_set_policy_edits_the_preset_the_start_is_made_with_and_a_resume_keeps_it(tmp_path):
    from rapolicy_ray.config.overrides import config_from_dict

    args = build_parser().parse_args(["train", "--task", "plug-charger", "--preset", "debug", "--set",
                                      "policy.actor.hidden=48", "--set", "sft.steps=7", "--set", "learner.lr=2e-4"])
    cfg = train_config_from_args(args)
    assert cfg.start_preset().policy.actor.hidden == 48 and cfg.start_preset().sft.steps == 7
    assert cfg.learner.lr == 2e-4 and cfg.preset_overrides == ("policy.actor.hidden=48", "sft.steps=7")
    # The edits are part of the run's record: read back, the start is the same.
    back = config_from_dict(TrainConfig, json.loads(json.dumps(dataclasses.asdict(cfg))))
    assert back == cfg and back.start_preset() == cfg.start_preset()
    # A key the preset does not have is refused by name, before any work.
    with pytest.raises(ValueError, match="unknown config key in policy.actor 'hiden'. Did you mean 'hidden'"):
        train_config_from_args(build_parser().parse_args(["train", "--task", "plug-charger", "--set",
                                                          "policy.actor.hiden=48"]))


def test_one_sigma_one_discount_one_euler_count_for_rollout_and_learner():
    """Issue 41: ``--set rollout.sigma=0.05`` is the rollout's noise and the likelihood's sigma at once (the learner the
    run builds reads it), and so for the discount and the Euler steps; an old job file's second copy of the same value
    is no change, another value is refused by the field's new name."""
    from rapolicy_ray.config.builder import Builder

    args = build_parser().parse_args(["train", "--task", "plug-charger", "--preset", "debug", "--set", "rollout.sigma=0.05",
                                      "--set", "rollout.gamma_step=0.95", "--set", "rollout.flow_steps=2",
                                      "--set", "learner.losses.sigma=0.05"])  # as the old job files wrote it
    cfg = train_config_from_args(args).check()
    policy = Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10)
    models = Builder(cfg).learner(policy).models
    assert cfg.rollout.sigma == models.sigma == 0.05 and models.gamma_step == 0.95 and models.flow_steps == 2
    assert models.discount == pytest.approx(0.95 ** 5)
    for old in ("learner.losses.sigma=0.1", "learner.flow_steps=3"):
        with pytest.raises(ValueError, match=rf"{old.split('=')[0]} is rollout\.\w+ now"):
            train_config_from_args(build_parser().parse_args(["train", "--task", "plug-charger", "--preset", "debug",
                                                              "--set", "rollout.sigma=0.05", "--set", old]))


def test_a_run_record_of_before_the_one_value_still_loads():
    from rapolicy_ray.config.train_config import TrainConfig as TC

    old = train_preset("debug").replace(task="plug-charger")
    old = old.replace(rollout=dataclasses.replace(old.rollout, sigma=0.1))  # the default before session 27
    data = dataclasses.asdict(old)
    data["learner"]["losses"].update(sigma=0.1, gamma_step=0.99)  # the copies every old record holds
    data["learner"]["flow_steps"] = 1
    assert TC.from_dict(data) == old and TC.from_dict(data).rollout.sigma == 0.1  # its own noise, not today's default
    data["learner"]["losses"]["sigma"] = 0.3  # a copy that disagrees: named, not silently dropped
    with pytest.raises(ValueError, match="learner.losses.sigma is rollout.sigma now"):
        TC.from_dict(data)
