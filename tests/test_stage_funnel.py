"""benchmarks/learning/stage_funnel.py on the real simulator: the stages an episode reaches, and whether the
operator's rule would have taken over had one watched (issue 42: does a policy that succeeds still summon it?)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "learning"))
import stage_funnel  # noqa: E402


def test_the_expert_reaches_every_plug_stage_and_never_trips_the_operators_rule():
    got = stage_funnel.run("plug-charger", "expert", 2)
    assert got["success"] == 2 and set(got["counts"].values()) == {2}
    assert got["would_summon"] == {}  # it hovers within 1.5 mm of the axis before it lowers


def test_the_tracker_keeps_every_reason_the_rule_gave():
    reasons = iter(["", "dropped", "", "dropped", "knocked away"])

    class Env:
        sim = task = None

    track = stage_funnel.Tracker(Env(), lambda sim, task: {"stages": {}, "near": {}}, risk=lambda: next(reasons))
    for _ in range(5):
        track()
    assert track.summons == {"dropped", "knocked away"}
