"""Pick Banana: "put the banana into the basket" (pick and place)."""

from __future__ import annotations

import numpy as np

from ..scene import basket_xml
from ..sim import Sim
from .base import Outcome, StillnessTimer, Task, in_basket, sample_positions
from .stack import hand_start

RADIUS = 0.017
BASKET_INNER = (0.095, 0.095)
BASKET_RIM = 0.055
BANANA_RGBA = "0.98 0.85 0.25 1"


def banana_xml(name: str = "banana") -> str:
    """Two capsules in a shallow V: a banana's curve, grasped across its middle."""
    r = RADIUS
    return f"""
    <body name="{name}" pos="0 0 0.5">
      <freejoint name="{name}_free"/>
      <geom name="{name}_a" type="capsule" fromto="-0.062 0.012 0 0 0 0" size="{r}" mass="0.06"
            rgba="{BANANA_RGBA}" friction="1.3 0.01 0.001" condim="4"/>
      <geom name="{name}_b" type="capsule" fromto="0 0 0 0.062 0.012 0" size="{r}" mass="0.06"
            rgba="{BANANA_RGBA}" friction="1.3 0.01 0.001" condim="4"/>
      <geom name="{name}_tip" type="sphere" pos="0.066 0.013 0" size="{r * 0.55}" mass="0.002"
            rgba="0.35 0.25 0.1 1" contype="0" conaffinity="0"/>
    </body>"""


class PickBanana(Task):
    name = "pick-banana"
    env_id = "rapolicy/PickBanana-v0"
    prompts = ("put the banana into the basket",)
    chunk_len = 10
    max_steps = 150
    state_dim = 9
    objects = ("banana",)
    keypoint_bodies = ("banana", "basket")

    def __init__(self) -> None:
        super().__init__()
        self.timer = StillnessTimer(2, speed=0.05)

    def objects_xml(self) -> str:
        return banana_xml() + basket_xml(inner_half=BASKET_INNER, wall_h=BASKET_RIM)

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        pos, yaw = hand_start(rng)
        sim.set_hand(pos, yaw, opening=0.08)
        basket, banana = sample_positions(
            rng, [((0.02, 0.18), (-0.15, 0.15)), ((-0.2, 0.15), (-0.2, 0.2))], min_dist=0.23)
        sim.set_static_pose("basket", [*basket, 0.0])
        sim.set_free_pose("banana", [*banana, RADIUS], yaw=rng.uniform(-np.pi, np.pi))
        self.timer.reset()

    def evaluate(self, sim: Sim) -> Outcome:
        inside = in_basket(sim, "banana", inner_half=BASKET_INNER, rim=BASKET_RIM)
        return self.outcome(sim, self.settled(sim, "banana", inside))

    def privileged_state(self, sim: Sim) -> np.ndarray:
        return np.array(self.pose_features(sim, "banana") + list(sim.pos("basket")))
