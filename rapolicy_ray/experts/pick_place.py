"""Pick an object and put it somewhere: the skeleton of the banana, stack and five-task experts."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..envs.sim import Sim, wrap_angle
from .base import CLOSE, OPEN, Expert, clamp_yaw, grasp_yaw

HOVER = 0.07     # approach height above the grasp point (m)
CARRY_Z = 0.14   # TCP height while carrying (m)
CLOSE_STEPS = 4
RELEASE_STEPS = 3
#: The risks of a pick-and-place (``risk``'s reasons).
DROPPED, KNOCKED, RELEASING = "dropped", "knocked away", "letting go away from the placement"
#: A take-over with the object held within this xy distance (m) of its placement corrects in place.
NEAR_PLACEMENT = 0.03
#: Hover height (m) above the placement for such an in-place correction.
LOW_HOVER = 0.03
#: With ``lift_subgoal``, a held object counts as carried once this far (m) above where it last rested.
LIFTED = 0.03


@dataclass(frozen=True)
class Placement:
    """Where the held object's centre must go, and its heading there."""

    #: Object centre at release (m, world).
    pos: np.ndarray
    #: Object heading at release (rad), or None for any.
    yaw: float | None
    #: Rotational symmetry used to pick the closest matching heading (rad).
    period: float = math.pi


class PickPlaceExpert(Expert):
    phases = ("approach", "descend", "close", "lift", "transport", "lower", "release", "retreat")

    def __init__(self, env, obj: str, place: Callable[[Sim], Placement], *, grasp_period: float,
                 grasp_z: float | None, align_tol: float = 0.008, lower_speed: float = 0.6,
                 release: bool = True, noise: float = 0.0, seed: int | None = None):
        """``grasp_z`` None grasps at the object's current height; ``align_tol`` is how close
        (m) the held object must hover over its placement before going down; ``release``
        False keeps holding at the placement (insertion)."""
        self.obj = obj
        self.place = place
        self.grasp_period = grasp_period
        self.grasp_z = grasp_z
        self.align_tol = align_tol
        self.lower_speed = lower_speed
        self.release = release
        self.correcting = False
        self._aim, self._aim_steps = (np.zeros(3), 0.0), 0
        super().__init__(env, noise, seed)

    def reset(self, seed: int | None = None) -> None:
        self._aim_steps = 0
        self._rest_z = None  # the object's height where it last lay, not held (observed_progress)
        super().reset(seed)

    def misaim(self, xy, yaw: float, steps: int) -> None:
        """Aim the placement ``xy`` (m) and ``yaw`` (rad) off until ``steps`` steps of lowering have passed, then
        at the placement again: the jams a learning policy makes at the goal (a prong pressed on the rim off its
        axis, tilting in the grip) and a recovery from them, as frames for an encoder's corpus, which a clean
        expert never shows (the notebook section 23)."""
        self._aim, self._aim_steps = (np.array([xy[0], xy[1], 0.0]), float(yaw)), int(steps)

    def set_target(self, obj: str, place: Callable[[Sim], Placement], grasp_period: float, grasp_z: float):
        """Re-aim the expert (five-task: the commanded object changes per episode)."""
        self.obj, self.place, self.grasp_period, self.grasp_z = obj, place, grasp_period, grasp_z

    def infer_phase(self) -> int:
        self.correcting = False
        if self.sim.grasped(self.obj):
            target = self.place(self.sim).pos
            if float(np.linalg.norm(self.sim.pos(self.obj)[:2] - target[:2])) < NEAR_PLACEMENT:
                # A person taking over just above the goal re-aligns there: lifting back to the
                # carry height would teach the policy to pull away from the goal (notebook §4).
                self.correcting = True
                return 4
            return 3
        if self.placed():
            return 7
        return 0

    def placed(self) -> bool:
        """The object sits at its placement (the task's own predicate decides success)."""
        target = self.place(self.sim)
        return float(np.linalg.norm(self.sim.pos(self.obj)[:2] - target.pos[:2])) < 0.02 \
            and not self.sim.finger_touching(self.obj)

    # -- geometry ----------------------------------------------------------
    def grasp_pose(self):
        p = self.sim.pos(self.obj)
        yaw = clamp_yaw(grasp_yaw(self.sim.yaw(self.obj), self.sim.tcp_yaw, self.grasp_period))
        z = p[2] if self.grasp_z is None else self.grasp_z
        return np.array([p[0], p[1], z]), yaw

    def place_pose(self):
        """TCP pose that brings the held object to its placement (uses the in-hand offset)."""
        target = self.place(self.sim)
        offset = self.sim.tcp - self.sim.pos(self.obj)
        aim_xy, aim_yaw = self._aim if self._aim_steps > 0 else (0.0, 0.0)
        yaw = self.sim.tcp_yaw
        if target.yaw is not None:
            yaw = clamp_yaw(yaw + wrap_angle(target.yaw + aim_yaw - self.sim.yaw(self.obj), target.period))
        return target.pos + aim_xy + offset, yaw

    # -- the state machine --------------------------------------------------
    def policy(self) -> np.ndarray:
        holding = self.sim.grasped(self.obj)
        if 3 <= self.phase <= 5 and not holding:
            self.set_phase(0)
        handler = getattr(self, f"_{self.phases[self.phase]}")
        return handler(holding)

    def _approach(self, holding):
        g, yaw = self.grasp_pose()
        hover = g + [0, 0, HOVER]
        tcp = self.sim.tcp
        if np.linalg.norm(tcp[:2] - g[:2]) > 0.02 and tcp[2] < hover[2] - 0.02:
            return self.toward([tcp[0], tcp[1], hover[2]], yaw, OPEN)
        if self.near(hover, 0.012) and self.yaw_close(yaw, 0.06):
            self.set_phase(1)
        return self.toward(hover, yaw, OPEN)

    def _descend(self, holding):
        g, yaw = self.grasp_pose()
        if np.linalg.norm(self.sim.tcp[:2] - g[:2]) > 0.02:
            self.set_phase(0)
        elif self.near(g, 0.005):
            self.set_phase(2)
        return self.toward(g, yaw, OPEN, max_speed=0.75)

    def _close(self, holding):
        if self.counter >= CLOSE_STEPS:
            self.set_phase(3 if holding else 0)
        return self.hold(CLOSE)

    def _lift(self, holding):
        tcp = self.sim.tcp
        target = np.array([tcp[0], tcp[1], CARRY_Z])
        if tcp[2] > CARRY_Z - 0.015:
            self.set_phase(4)
        return self.toward(target, None, CLOSE)

    def _transport(self, holding):
        p, yaw = self.place_pose()
        height = p[2] + LOW_HOVER if self.correcting else max(CARRY_Z, p[2] + 0.04)
        above = np.array([p[0], p[1], height])
        if self.near(above, self.align_tol) and self.yaw_close(yaw, min(0.05, 10 * self.align_tol)):
            self.set_phase(5)
        return self.toward(above, yaw, CLOSE)

    def _lower(self, holding):
        p, yaw = self.place_pose()
        self._aim_steps = max(0, self._aim_steps - 1)
        if self.release and self.near(p, 0.004):
            self.set_phase(6)
        # Slow for the last 2 cm: touching down at speed makes the object slip in the grip.
        touchdown = self.near(p, 0.02) and abs(p[2] - self.sim.tcp[2]) > 0.003
        speed = min(self.lower_speed, 0.25) if touchdown else self.lower_speed
        return self.toward(p, yaw, CLOSE, max_speed=speed)

    def _release(self, holding):
        if self.counter >= RELEASE_STEPS:
            self.set_phase(7)
        return self.hold(OPEN)

    def _retreat(self, holding):
        tcp = self.sim.tcp
        return self.toward([tcp[0], tcp[1], CARRY_Z], None, OPEN)

    # -- what the operator watches (no phase memory: works while the policy acts) --
    #: Carrying starts at the lift, not at the grasp (``OperatorConfig.rescue_completes``).
    lift_subgoal = False

    def observed_progress(self) -> float:
        """0..1 reaching the object, 3..4 carrying it to its placement, 7 placed; with ``lift_subgoal`` a held
        object not yet ``LIFTED`` above its last rest is still reached, 0.99."""
        held, z = self.sim.grasped(self.obj), float(self.sim.pos(self.obj)[2])
        if not held:
            self._rest_z = z
        rest = z if self._rest_z is None else self._rest_z  # never seen at rest this episode: not lifted yet
        if held and self.lift_subgoal and z < rest + LIFTED:
            return 0.99
        if held:
            p, _ = self.place_pose()
            return 3.0 + 0.99 * (1.0 - min(1.0, float(np.linalg.norm(p - self.sim.tcp)) / 0.4))
        if self.placed():
            return 7.0
        g, _ = self.grasp_pose()
        return 0.99 * (1.0 - min(1.0, float(np.linalg.norm(g - self.sim.tcp)) / 0.4))

    def danger_persists(self, why: str) -> bool:
        if why in (DROPPED, KNOCKED):
            return not self.sim.grasped(self.obj) and not self._near_goal()
        if why == RELEASING:  # still held (a reaction too slow finds it dropped: DROPPED fires instead)
            return self.sim.grasped(self.obj) and not self._near_goal()
        return super().danger_persists(why)

    def settled(self, why: str) -> bool:
        """A dropped or knocked object: held again and carried (the expert is past its lift)."""
        if why in (DROPPED, KNOCKED, RELEASING):
            return self.sim.grasped(self.obj) and self.phase >= 4
        return super().settled(why)

    def _near_goal(self) -> bool:
        target = self.place(self.sim).pos
        return float(np.linalg.norm(self.sim.pos(self.obj)[:2] - target[:2])) < 0.03

    #: Watch the gripper command the robot is about to execute (``OperatorConfig.catch_release``).
    catch_release = False

    def risk(self, memory: dict) -> str:
        """Why the robot is about to fail, or "": the object dropped away from its
        placement, or knocked away while nobody held it; with ``catch_release``, a held
        object about to be let go away from its placement (``memory["proposed_gripper"] <= 0``)."""
        held = self.sim.grasped(self.obj)
        pos = self.sim.pos(self.obj)
        was_held, last = memory.get("held", False), memory.get("pos", pos)
        memory["held"], memory["pos"] = held, pos
        near_goal = self._near_goal()
        if self.catch_release and held and not near_goal and memory.get("proposed_gripper", 1.0) <= 0:
            return RELEASING
        if was_held and not held and not near_goal:
            return DROPPED
        if not held and not was_held and float(np.linalg.norm(pos[:2] - last[:2])) > 0.015 and not near_goal:
            return KNOCKED
        return ""
