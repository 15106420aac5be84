"""Five-Task: one scene (lemon, yellow block, green block, basket), five commanded prompts.

The prompt is drawn from the reset seed unless ``reset(options={"prompt": k})``
names one. Only the commanded object and relation count: putting another object
in the basket, or stacking the blocks the other way round, ends the episode as
a failure.
"""

from __future__ import annotations

import numpy as np

from ..scene import basket_xml, fmt, free_box
from ..sim import Sim
from .base import Outcome, StillnessTimer, Task, in_basket, sample_positions, stacked
from .stack import BLOCK, GREEN, YELLOW, hand_start

LEMON = (0.03, 0.023, 0.023)
BASKET_INNER = (0.075, 0.075)
BASKET_RIM = 0.055

#: (kind, object, other): "basket" puts ``object`` in the basket; "stack" puts it on ``other``.
GOALS = (
    ("basket", "lemon", None),
    ("basket", "yellow_block", None),
    ("basket", "green_block", None),
    ("stack", "yellow_block", "green_block"),
    ("stack", "green_block", "yellow_block"),
)


class FiveTask(Task):
    name = "five-task"
    env_id = "rapolicy/FiveTask-v0"
    prompts = (
        "Put the lemon into the basket.",
        "Put the yellow block into the basket.",
        "Put the green block into the basket.",
        "Stack the yellow block on top of the green block.",
        "Stack the green block on top of the yellow block.",
    )
    chunk_len = 10
    max_steps = 150
    state_dim = 6 * 3 + 3 + 5
    objects = ("lemon", "yellow_block", "green_block")
    keypoint_bodies = ("lemon", "yellow_block", "green_block", "basket")

    def __init__(self) -> None:
        super().__init__()
        self.timer = StillnessTimer(3)

    @property
    def goal(self):
        return GOALS[self.prompt]

    def objects_xml(self) -> str:
        h = BLOCK / 2
        lemon = f"""
    <body name="lemon" pos="0 0 0.5">
      <freejoint name="lemon_free"/>
      <geom name="lemon" type="ellipsoid" size="{fmt(LEMON)}" mass="0.08" rgba="0.85 0.92 0.2 1"
            friction="1.3 0.01 0.001" condim="4"/>
    </body>"""
        return (lemon + free_box("yellow_block", (h, h, h), YELLOW, 0.08)
                + free_box("green_block", (h, h, h), GREEN, 0.08)
                + basket_xml(inner_half=BASKET_INNER, wall_h=BASKET_RIM))

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        pos, yaw = hand_start(rng)
        sim.set_hand(pos, yaw, opening=0.08)
        area = ((-0.2, 0.2), (-0.22, 0.22))
        basket, lemon, yellow, green = sample_positions(
            rng, [((0.06, 0.2), (-0.16, 0.16)), area, area, area], min_dist=0.14)
        sim.set_static_pose("basket", [*basket, 0.0])
        sim.set_free_pose("lemon", [*lemon, LEMON[2]], yaw=rng.uniform(-np.pi, np.pi))
        sim.set_free_pose("yellow_block", [*yellow, BLOCK / 2], yaw=rng.uniform(-np.pi, np.pi))
        sim.set_free_pose("green_block", [*green, BLOCK / 2], yaw=rng.uniform(-np.pi, np.pi))
        self.timer.reset()

    def _in_basket(self, sim: Sim, obj: str) -> bool:
        return in_basket(sim, obj, inner_half=BASKET_INNER, rim=BASKET_RIM)

    def evaluate(self, sim: Sim) -> Outcome:
        kind, obj, other = self.goal
        if kind == "basket":
            done = self._in_basket(sim, obj)
            wrong = [o for o in self.objects if o != obj and self._in_basket(sim, o)]
        else:
            done = stacked(sim, obj, other, BLOCK)
            wrong = [o for o in self.objects if self._in_basket(sim, o)]
            if stacked(sim, other, obj, BLOCK):
                wrong.append(f"{other} stacked on {obj}")
        success = self.settled(sim, obj, done) and not wrong
        return self.outcome(sim, success, reason=f"wrong placement: {', '.join(wrong)}" if wrong else "")

    def privileged_state(self, sim: Sim) -> np.ndarray:
        onehot = np.eye(len(self.prompts))[self.prompt]
        feats = sum((self.pose_features(sim, o) for o in self.objects), [])
        return np.array(feats + list(sim.pos("basket")) + list(onehot))
