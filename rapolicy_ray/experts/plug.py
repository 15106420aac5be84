"""Plug Charger expert: align the prong over the hole from the charger's own pose, insert.

It shares the pick-and-place skeleton: a dropped charger is grasped again at
its current height; the placement is the hole with the prong seated, reached
slowly and only after the prong hovers within 1.5 mm of the hole's axis.
"""

from __future__ import annotations

import math

from ..envs.tasks.plug import HOLE, TIP_BELOW
from .pick_place import Placement, PickPlaceExpert


MISALIGNED = "plug misaligned near the socket"


def seated(sim):
    # Charger origin where the prong tip rests 2 mm above the hole's floor.
    return Placement(sim.pos("socket") + [0.0, 0.0, TIP_BELOW + 0.002], sim.yaw("socket"), math.pi)


class PlugExpert(PickPlaceExpert):
    def __init__(self, env, noise: float = 0.0, seed: int | None = None):
        super().__init__(env, "charger", seated, grasp_period=math.pi, grasp_z=None,
                         align_tol=min(HOLE) * 0.2, lower_speed=0.35, release=False,
                         noise=noise, seed=seed)

    def risk(self, memory: dict) -> str:
        """Adds the insertion's own failure: the prong low over the socket but off its axis."""
        why = super().risk(memory)
        if why:
            return why
        return MISALIGNED if self._misaligned() else ""

    def _misaligned(self) -> bool:
        depth, xy, heading, _ = self.env.task.alignment(self.sim)
        low = depth > -self.risk_height  # prong tip within risk_height above the socket's top
        return low and xy < 0.02 and (xy > 0.003 or heading > math.radians(8)) and depth < 0.005

    def danger_persists(self, why: str) -> bool:
        return self._misaligned() if why == MISALIGNED else super().danger_persists(why)

    def settled(self, why: str) -> bool:
        """Misaligned: the prong is in the hole again (a person guides it in and lets go; the push is the robot's)."""
        if why == MISALIGNED:
            depth, xy, heading, _ = self.env.task.alignment(self.sim)
            return depth > 0.003 and xy < 0.003 and heading < math.radians(8)
        return super().settled(why)
