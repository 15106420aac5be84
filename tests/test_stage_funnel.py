"""benchmarks/learning/stage_funnel.py on the real simulator: the stages an episode reaches, and whether the
operator's rule would have taken over had one watched (issue 42: does a policy that succeeds still summon it?)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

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


@pytest.mark.parametrize("hysteresis", [0.0, 0.5])
def test_the_expert_carries_the_banana_closed_and_never_drops_it(hysteresis):
    """Its commands are +-1: the gripper's dead band leaves the expert's episodes as they were."""
    got = stage_funnel.run("pick-banana", "expert", 2, hysteresis)
    assert got["success"] == 2 and got["carry"]["carried steps"] > 10 and got["gripper_hysteresis"] == hysteresis
    assert got["carry"]["open commands"] == got["carry"]["drops"] == got["carry"]["episodes with a drop"] == 0


def test_the_tracker_counts_an_open_command_while_carried_and_the_drop_after_it():
    """Issue 43's release rate: a step counts as carried when the object was carried before its action; the drop is
    the step after which it is no longer held."""
    held = iter([True, True, True, False])  # grasped() after each of four steps

    class Sim:
        holding = False

        def grasped(self, _):
            return self.holding

        def pos(self, name):
            return np.array([0.0, 0.0, 0.2 if name == "banana" else 0.0]) + (name == "basket") * 0.5

    class Env:
        sim, task = Sim(), None

    env = Env()
    track = stage_funnel.Tracker(env, lambda sim, task: {"stages": {}, "near": {}},
                                 carried=stage_funnel.CARRIED["pick-banana"])
    for grip in (1.0, 0.1, 0.9, -0.5):
        env.sim.holding = next(held)
        track(np.array([0, 0, 0, 0, grip]))
    # Carried before steps 2-4 (held and lifted after step 1); the last one opens and drops it.
    assert track.carry == {"carried steps": 3, "open commands": 1, "near the threshold": 1, "drops": 1}
    # Let go 6 cm from the basket's centre, inside its 9.5 cm walls: a placement, never carried there.
    Sim.pos = lambda self, name: np.array([0.06 if name == "banana" else 0.0, 0.0, 0.2 if name == "banana" else 0.0])
    over = stage_funnel.Tracker(env, lambda sim, task: {"stages": {}, "near": {}},
                                carried=stage_funnel.CARRIED["pick-banana"])
    for holding, grip in ((True, 1.0), (False, -1.0)):
        env.sim.holding = holding
        over(np.array([0, 0, 0, 0, grip]))
    assert over.carry["carried steps"] == over.carry["drops"] == 0
