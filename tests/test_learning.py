"""A learning check (seeded, not timed): online RAPolicy beats its SFT start by 20 points in 30 robot minutes.

State-only plug-charger (no rendering), the `state` policy fine-tuned on 10 expert
demonstrations, then online RAPolicy with the simulated operator on a real local
Ray, on the paced robot clock (SPEC §8: 2 robot seconds per update group, so a
slower machine runs the same learning, only slower); both evaluated on the same
50 unseen seeds. Exploration noise sigma 0.02 (the default, the likelihood's sigma
with it, SPEC §4): at this budget it read 32, 40 and 37 in 50 from the 11/50 start (seeds
0, 1, 2; the notebook §9.1), and sigma 0.1, the SPEC's default, read 30, 38, 26,
32 and 18 (the notebook §6.5), whose tail failed issue 11's 20 points. The
margin asked for, 10 more successes in 50 (20 points), is 11 below the lowest of the
three sigma-0.02 runs and 3.4 standard deviations of the 50-trial evaluation above
the start: a run that learnt nothing passes it about one time in 800. The seed fixes
the data, not the interleaving of rollout and learner, so each run of this check is
one more reading of the setting; the notebook §4 lists the check's readings.
"""

import pytest

from rapolicy_ray.experiment.job import train
from rapolicy_ray.config.overrides import apply_overrides
from rapolicy_ray.config.train_config import Budget, train_preset


@pytest.mark.learning
def test_rapolicy_improves_on_its_sft_start(ray_local, tmp_path):
    cfg = train_preset("state").replace(task="plug-charger", seed=0,
                                        budget=Budget(online_minutes=40.0, robot_minutes=30.0))
    assert cfg.rollout.sigma == 0.02  # the default (the likelihood's too, one value, SPEC §4): the readings below
    # No evaluation during the run (the final one is the check): paced, it changes no group, and it is a twentieth
    # of the check's wall time on 2 cores.
    cfg = apply_overrides(cfg, ["periodic_eval.every_robot_minutes=none"])
    s = train(cfg, tmp_path / "run", experiment="learning-check", progress=False, log=lambda *a: None)
    print(f"learning check: SFT {s['sft_success']} -> RAPolicy {s['final_success']} "
          f"({s['episodes']} episodes, {s['groups']} groups, {s['robot_s'] / 60:.1f} robot minutes)")
    assert s["robot_s"] >= 30 * 60, "the robot-minute budget was not reached within the 40-minute wall ceiling"
    # Paced: the groups follow from the robot time, whatever this machine's speed.
    assert abs(s["groups"] - (30 * 60 - s["pace"]["origin_s"]) / 2.0) <= 1
    assert s["final_success"][0] >= s["sft_success"][0] + 10
