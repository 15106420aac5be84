"""A learning check (seeded, not timed): online RAPolicy beats its SFT start by 20 points in 30 robot minutes.

State-only plug-charger (no rendering), the `state` policy fine-tuned on 10 expert
demonstrations, then online RAPolicy with the simulated operator on a real local
Ray, on the paced robot clock (SPEC §8: 2 robot seconds per update group, so a
slower machine runs the same learning, only slower); both evaluated on the same
50 unseen seeds. The margin asked for (10 more successes in 50: 20 points) sits
below what the same 30-minute runs reached (docs/RESULTS.md §8: from the 11/50 start
30 and 38 on seeds 0 and 1) and far outside the evaluation noise at the SFT start's
rate. (At 20 robot minutes, from the 5/50 start of before the input clip, it passed;
from the 11/50 start it read 12/50 once: 30 minutes is the budget the paper's
plug-charger claim and these runs use.)
"""

import pytest

from rapolicy_ray.experiment.job import train
from rapolicy_ray.config.train_config import Budget, train_preset


@pytest.mark.learning
def test_rapolicy_improves_on_its_sft_start(ray_local, tmp_path):
    cfg = train_preset("state").replace(task="plug-charger", seed=0,
                                        budget=Budget(online_minutes=40.0, robot_minutes=30.0))
    s = train(cfg, tmp_path / "run", experiment="learning-check", progress=False, log=lambda *a: None)
    print(f"learning check: SFT {s['sft_success']} -> RAPolicy {s['final_success']} "
          f"({s['episodes']} episodes, {s['groups']} groups, {s['robot_s'] / 60:.1f} robot minutes)")
    assert s["robot_s"] >= 30 * 60, "the robot-minute budget was not reached within the 40-minute wall ceiling"
    # Paced: the groups follow from the robot time, whatever this machine's speed.
    assert abs(s["groups"] - (30 * 60 - s["pace"]["origin_s"]) / 2.0) <= 1
    assert s["final_success"][0] >= s["sft_success"][0] + 10
