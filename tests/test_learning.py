"""A learning check (seeded, not timed): online RAPolicy beats its SFT start on a debug-sized task.

State-only plug-charger (no rendering), the `state` policy fine-tuned on 10 expert
demonstrations, then online RAPolicy with the simulated operator on a real
local Ray for 600 update groups (a budget in updates, not minutes, so a slower
machine runs the same learning); both evaluated on the same 50 unseen seeds.
The margin asked for (5 more successes in 50) is well inside what was seen
(docs/RESULTS.md §4), and well outside evaluation noise at the SFT start's rate.
"""

import pytest

from rapolicy_ray.job import train
from rapolicy_ray.train_config import Budget, train_preset


@pytest.mark.learning
def test_rapolicy_improves_on_its_sft_start(ray_local, tmp_path):
    cfg = train_preset("state").replace(task="plug-charger", seed=0, budget=Budget(online_minutes=15.0, groups=600))
    s = train(cfg, tmp_path / "run", experiment="learning-check", progress=False, log=lambda *a: None)
    print(f"learning check: SFT {s['sft_success']} -> RAPolicy {s['final_success']} "
          f"({s['episodes']} episodes, {s['groups']} groups)")
    assert s["groups"] >= 600, "the budget in groups was not reached within the 15-minute ceiling"
    assert s["final_success"][0] >= s["sft_success"][0] + 5
