"""Stack Blocks expert: pick the yellow block, square it over the green one, release."""

from __future__ import annotations

import math

from ..envs.tasks.stack import BLOCK
from .pick_place import Placement, PickPlaceExpert


def on_top_of(bottom: str, gap: float = 0.004):
    def place(sim):
        return Placement(sim.pos(bottom) + [0.0, 0.0, BLOCK + gap], sim.yaw(bottom), math.pi / 2)
    return place


class StackExpert(PickPlaceExpert):
    def __init__(self, env, noise: float = 0.0, seed: int | None = None):
        super().__init__(env, "yellow_block", on_top_of("green_block"), grasp_period=math.pi / 2,
                         grasp_z=BLOCK / 2, noise=noise, seed=seed)
