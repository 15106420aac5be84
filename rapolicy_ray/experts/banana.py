"""Pick Banana expert: grasp across the middle, carry over the basket, drop from above the rim."""

from __future__ import annotations

import math

from ..envs.tasks.banana import BASKET_RIM, RADIUS
from .pick_place import Placement, PickPlaceExpert


def into_basket(basket: str = "basket", height: float = BASKET_RIM + 0.03):
    def place(sim):
        return Placement(sim.pos(basket) + [0.0, 0.0, height], 0.0, math.pi / 2)
    return place


class BananaExpert(PickPlaceExpert):
    def __init__(self, env, noise: float = 0.0, seed: int | None = None):
        super().__init__(env, "banana", into_basket(), grasp_period=math.pi, grasp_z=RADIUS,
                         noise=noise, seed=seed)
