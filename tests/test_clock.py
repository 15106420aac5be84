"""The paced robot clock (SPEC §8): the update-to-data ratio is the config's, not the machine's."""

import math

import pytest

from rapolicy_ray.core.clock import DONE, GO, WAIT, RobotClock
from rapolicy_ray.experiment.job import train
from rapolicy_ray.config.train_config import Budget, train_preset


def test_robot_runs_free_until_the_replay_holds_a_batch_then_leads_by_one_group_at_most():
    c = RobotClock(2.0, batch_rows=10)
    assert c.learner_state(0) == WAIT  # nothing to learn from yet
    for _ in range(30):                # no learner yet: a robot's time passes anyway
        c.advance(0.5)
        assert c.rollout_state() == GO
    c.episode_finished(12)
    assert c.origin == 15.0
    c.advance(0.5)
    c.advance(1.0)                     # 16.5 >= 15 + (0 + 1) * 2? no, 16.5 < 17
    assert c.rollout_state() == GO
    c.advance(0.5)
    assert c.rollout_state() == WAIT   # 17.0: one group of robot time ahead of the learner
    assert c.learner_state(0) == GO
    assert c.learner_state(1) == GO    # 17 >= 15 + 1 * 2
    assert c.rollout_state() == GO     # group 1 done: the robot may go on to 19
    assert c.learner_state(2) == WAIT  # 17 < 15 + 2 * 2: the learner waits for robot time


def test_budget_ends_rollout_at_the_limit_and_the_learner_once_its_groups_cover_it():
    c = RobotClock(2.0, batch_rows=1, limit_s=20.0)
    c.advance(4.0)
    c.episode_finished(3)              # origin 4: ceil((20 - 4) / 2) = 8 groups
    assert c.expected_groups() == 8
    groups = 0
    while True:
        while c.rollout_state() == GO:
            c.advance(0.5)
        state = c.learner_state(groups)
        if state == DONE:
            break
        assert state == GO, "neither side may wait on the other for ever"
        groups += 1
    assert groups == 8 and c.rollout_state() == DONE and 20.0 <= c.robot_s <= 20.5


def test_free_running_never_waits_and_stops_at_the_budget():
    c = RobotClock(None, batch_rows=1, limit_s=3.0)
    c.episode_finished(5)
    for g in range(100):
        assert c.learner_state(g) == GO
    c.advance(3.0)
    assert c.rollout_state() == DONE and c.learner_state(100) == DONE


def test_a_restored_learner_goes_on_in_step_with_the_robot_time_so_far():
    c = RobotClock(2.0, batch_rows=1, robot_s=50.0, rows=100)  # a resumed run: replay already full
    c.resync(10)
    assert c.origin == 30.0 and c.learner_state(10) == GO and c.learner_state(11) == WAIT


def test_bad_pace_is_refused_with_the_fix():
    with pytest.raises(ValueError, match="robot_seconds_per_group must be > 0"):
        RobotClock(0.0, batch_rows=1)
    with pytest.raises(ValueError, match="robot_seconds_per_group"):
        train_preset("debug").replace(robot_seconds_per_group=-1.0)


def test_a_slowed_learner_runs_the_same_groups_in_the_same_robot_minutes(ray_local, tmp_path):
    """Must show (issue 11): the same robot-minute budget, one learner slowed on purpose."""
    base = train_preset("debug").replace(task="plug-charger", budget=Budget(online_minutes=5.0, robot_minutes=1.0))
    runs, sft = {}, None
    for slow in (0.0, 0.25):
        cfg = base.replace(learner_slowdown_s=slow)
        runs[slow] = train(cfg, tmp_path / f"slow{slow}", sft_checkpoint=sft, experiment="pace", progress=False,
                           log=lambda *a: None)
        sft = sft or tmp_path / f"slow{slow}" / "sft" / "policy"
    fast, slow = runs[0.0], runs[0.25]
    print("paced:", {k: (r["groups"], round(r["robot_s"], 1), r["pace"]) for k, r in runs.items()})
    assert abs(fast["groups"] - slow["groups"]) <= max(1, 0.02 * fast["groups"])
    assert abs(fast["robot_s"] - slow["robot_s"]) <= 0.02 * fast["robot_s"]
    for r in runs.values():
        p = r["pace"]
        assert 60.0 <= r["robot_s"] <= 61.0
        assert r["groups"] == math.ceil((60.0 - p["origin_s"]) / 2.0)
        # Learning overlaps the robot: the simulated wall (issue 16) is the robot time, the robot acts all of it but
        # the end of the last group, which in step with the clock may close up to one group (2 s) after the robot's
        # last decision (origin + groups * 2 with groups = ceil((60 - origin) / 2)).
        assert r["robot_s"] <= r["sim_wall_s"] <= max(r["robot_s"], p["origin_s"] + r["groups"] * 2.0) + 1e-9
        assert r["sim_wall_s"] - r["robot_s"] <= 2.0
        assert r["robot_utilisation"] == pytest.approx(r["robot_s"] / r["sim_wall_s"])
