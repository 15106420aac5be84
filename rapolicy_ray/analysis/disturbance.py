"""An operator knocking the task's object away once, as the paper's person moves the lemon before the grasp.

The physics of the disturbance the value figure shows: where the object may
land (inside the hand's reach, resting on the table), the fingers opened first
when it is held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..envs import ManipulationEnv
from ..envs.env import WORKSPACE
from ..envs.scene import FINGER_RANGE
from ..envs.sim import Sim

#: A knocked object stays this far inside the hand's reach (m), so the policy can still get it.
REACH_MARGIN = 0.03
#: Gap left between a placed object and the table top (m): no initial interpenetration.
TABLE_CLEARANCE = 0.0005


@dataclass(frozen=True)
class Disturbance:
    """An operator knocking the task's object away once, as in the paper's disturbed rollout."""

    #: Decision (action chunk index, from 0) before which the object is moved.
    at: int = 1
    #: Displacement of the object on the table (dx, dy), metres.
    shift: tuple[float, float] = (0.06, 0.08)
    #: Open the fingers if the object is held (pulled out of the hand); False leaves the hand as it is.
    release: bool = True

    def __post_init__(self) -> None:
        if self.at < 0:
            raise ValueError(f"Disturbance.at must be a decision index >= 0, got {self.at}")
        if len(self.shift) != 2 or not all(math.isfinite(s) for s in self.shift) or not any(self.shift):
            raise ValueError(f"Disturbance.shift must be two finite metres (dx, dy), not both 0, got {self.shift}")


@dataclass(frozen=True)
class DisturbanceEvent:
    """What one disturbance did."""

    #: Decision index it came before.
    decision: int
    #: The body moved.
    object: str
    #: Its xy just before (m).
    xy_before: tuple[float, float]
    #: Its xy just after (m).
    xy_after: tuple[float, float]
    #: The object was held and the fingers were opened.
    released: bool


def main_object(task) -> str:
    """The object the instruction is about: five-task's commanded one, else the task's first."""
    goal = getattr(task, "goal", None)
    return goal[1] if goal is not None else task.objects[0]


def _shifted_xy(xy: np.ndarray, shift) -> np.ndarray:
    """xy + shift; a component that would leave the hand's reach is mirrored (same distance, other way)."""
    out = xy.astype(float).copy()
    for k in range(2):
        lo, hi = WORKSPACE[k, 0] + REACH_MARGIN, WORKSPACE[k, 1] - REACH_MARGIN
        v = xy[k] + shift[k]
        out[k] = v if lo <= v <= hi else xy[k] - shift[k]
    return np.clip(out, WORKSPACE[:2, 0] + REACH_MARGIN, WORKSPACE[:2, 1] - REACH_MARGIN)


def _rest_z(sim: Sim, body: str) -> float:
    """The body's z that puts its lowest point (geom bounding boxes, current pose) on the table top (z = 0)."""
    m, d = sim.model, sim.data
    lowest = math.inf
    for g in sim.body_geoms(body):
        centre, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        rot = d.geom_xmat[g].reshape(3, 3)
        lowest = min(lowest, d.geom_xpos[g, 2] + rot[2] @ centre - np.abs(rot[2]) @ half)
    return float(sim.pos(body)[2] - lowest + TABLE_CLEARANCE)


def _open_fingers(sim: Sim) -> None:
    """Fingers fully open at once (a person pulling the object out of the hand); the next action commands them."""
    for q, v in zip(sim.finger_qadr, sim.finger_dadr):
        sim.data.qpos[q] = FINGER_RANGE
        sim.data.qvel[v] = 0.0
    sim.set_gripper_target(2 * FINGER_RANGE)


def disturb(env: ManipulationEnv, d: Disturbance, decision: int) -> DisturbanceEvent:
    """Knock the task's object ``d.shift`` away on the table, upright at its current yaw; returns what moved.

    Works on any ``ManipulationEnv`` between decisions (a simulated operator could call it too).
    """
    sim = env.sim
    obj = main_object(env.task)
    before = sim.pos(obj)
    held = d.release and sim.grasped(obj)
    if held:
        _open_fingers(sim)
    xy = _shifted_xy(before[:2], d.shift)
    yaw = sim.yaw(obj)
    # Upright first, then lowered onto the table: a charger knocked from the hand lands, it is not left hanging.
    sim.set_free_pose(obj, [*xy, before[2]], yaw=yaw)
    sim.forward()
    sim.set_free_pose(obj, [*xy, _rest_z(sim, obj)], yaw=yaw)
    sim.forward()
    after = sim.pos(obj)
    return DisturbanceEvent(decision, obj, (float(before[0]), float(before[1])), (float(after[0]), float(after[1])),
                            bool(held))
