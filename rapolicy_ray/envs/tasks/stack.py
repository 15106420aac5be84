"""Stack Blocks: "stack the yellow block on top of the green block" (precise stacking)."""

from __future__ import annotations

import numpy as np

from ..scene import free_box
from ..sim import Sim
from .base import Outcome, StillnessTimer, Task, sample_positions, stacked

BLOCK = 0.04
YELLOW = (0.95, 0.8, 0.12, 1)
GREEN = (0.15, 0.65, 0.25, 1)
#: Control steps the released stack must stay still before it counts (0.3 s).
STILL_STEPS = 3
#: Where objects start (x range, y range), metres on the table.
OBJECT_AREA = ((-0.16, 0.16), (-0.18, 0.18))


def hand_start(rng: np.random.Generator):
    pos = np.array([rng.uniform(-0.12, 0.0), rng.uniform(-0.08, 0.08), rng.uniform(0.16, 0.22)])
    return pos, float(rng.uniform(-0.3, 0.3))


class StackBlocks(Task):
    name = "stack-blocks"
    env_id = "rapolicy/StackBlocks-v0"
    prompts = ("stack the yellow block on top of the green block",)
    chunk_len = 10
    max_steps = 150
    state_dim = 12
    objects = ("yellow_block", "green_block")
    keypoint_bodies = ("yellow_block", "green_block")

    def __init__(self) -> None:
        super().__init__()
        self.timer = StillnessTimer(STILL_STEPS)

    def objects_xml(self) -> str:
        h = BLOCK / 2
        return free_box("yellow_block", (h, h, h), YELLOW, 0.08) + free_box("green_block", (h, h, h), GREEN, 0.12)

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        pos, yaw = hand_start(rng)
        sim.set_hand(pos, yaw, opening=0.08)
        py, pg = sample_positions(rng, [OBJECT_AREA, OBJECT_AREA], min_dist=0.1)
        sim.set_free_pose("yellow_block", [*py, BLOCK / 2], yaw=rng.uniform(-np.pi, np.pi))
        sim.set_free_pose("green_block", [*pg, BLOCK / 2], yaw=rng.uniform(-np.pi, np.pi))
        self.timer.reset()

    def evaluate(self, sim: Sim) -> Outcome:
        on = stacked(sim, "yellow_block", "green_block", BLOCK)
        return self.outcome(sim, self.settled(sim, "yellow_block", on))

    def privileged_state(self, sim: Sim) -> np.ndarray:
        return np.array(self.pose_features(sim, "yellow_block") + self.pose_features(sim, "green_block"))
