"""Five-Task expert: the pick-and-place skeleton aimed at the commanded object and goal."""

from __future__ import annotations

import math

from ..envs.tasks.five import BASKET_RIM, LEMON
from ..envs.tasks.stack import BLOCK
from .banana import into_basket
from .pick_place import PickPlaceExpert
from .stack import on_top_of


class FiveTaskExpert(PickPlaceExpert):
    def __init__(self, env, noise: float = 0.0, seed: int | None = None):
        super().__init__(env, "lemon", into_basket(), grasp_period=math.pi, grasp_z=LEMON[2],
                         noise=noise, seed=seed)

    def resync(self) -> None:
        kind, obj, other = self.env.task.goal
        place = into_basket(height=BASKET_RIM + 0.03) if kind == "basket" else on_top_of(other)
        period = math.pi if obj == "lemon" else math.pi / 2
        self.set_target(obj, place, period, LEMON[2] if obj == "lemon" else BLOCK / 2)
        super().resync()
