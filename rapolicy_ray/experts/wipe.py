"""Wipe Whiteboard expert: grasp the eraser, press it on the board, sweep to the nearest mark left."""

from __future__ import annotations

import math

import numpy as np

from ..envs.tasks.wipe import BOARD, BOARD_TOP, ERASER, SUCCESS_FRACTION
from .pick_place import Placement, PickPlaceExpert

LIFTED = "eraser lifted off the board"

#: How far the eraser is pushed below the board surface (m): keeps contact under noise.
PRESS = 0.0008


class WipeExpert(PickPlaceExpert):
    def __init__(self, env, noise: float = 0.0, seed: int | None = None):
        super().__init__(env, "eraser", self.next_mark, grasp_period=math.pi, grasp_z=None,
                         align_tol=0.01, lower_speed=0.5, release=False, noise=noise, seed=seed)

    def next_mark(self, sim) -> Placement:
        task = self.env.task
        left = np.flatnonzero(~task.erased)
        z = BOARD_TOP + ERASER[2] - PRESS
        if len(left) == 0:
            return Placement(np.array([*sim.pos("board")[:2], z]), None)
        here = sim.pos("eraser")[:2]
        nearest = left[np.argmin(np.linalg.norm(task.marks_xy[left] - here, axis=1))]
        return Placement(np.array([*task.marks_xy[nearest], z]), None)

    def placed(self) -> bool:
        return False

    @property
    def progress(self) -> float:
        # While wiping, the target jumps from mark to mark: count erased marks instead.
        if self.phase >= 5:
            return 5.0 + self.env.task.erased_fraction
        return super().progress

    def _close(self, holding):
        # Re-grasped where it lay on the board: go on wiping instead of lifting it off.
        if self.counter >= 4 and holding and self.on_board():
            self._offset = self.sim.tcp - self.sim.pos(self.obj)
            self.set_phase(5)
            return self.hold(1.0)
        return super()._close(holding)

    def on_board(self) -> bool:
        """The eraser lies flat on the board (not on the table beside it)."""
        p, b = self.sim.pos(self.obj), self.sim.pos("board")
        over = abs(p[0] - b[0]) < BOARD[0] and abs(p[1] - b[1]) < BOARD[1]
        return over and abs(p[2] - ERASER[2] - BOARD_TOP) < 0.006

    def _lift(self, holding):
        # Remember how the eraser sits in the hand: pressing with the live offset would
        # chase the eraser as it slides up between the fingers and drive the hand down.
        self._offset = self.sim.tcp - self.sim.pos(self.obj)
        return super()._lift(holding)

    def place_pose(self):
        target = self.place(self.sim)
        live = self.sim.tcp - self.sim.pos(self.obj)
        pose = target.pos + [live[0], live[1], getattr(self, "_offset", live)[2]]
        bottom = self.sim.pos(self.obj)[2] - ERASER[2]
        if bottom < BOARD_TOP + 0.005:
            # Near the board, servo the felt's height (not the hand's) to just below the
            # surface: a light press that does not push the eraser up between the fingers.
            pose[2] = self.sim.tcp[2] + float(np.clip(BOARD_TOP - PRESS - bottom, -0.003, 0.003))
        return pose, self.sim.tcp_yaw

    def observed_progress(self) -> float:
        task = self.env.task
        if task.erased.any():
            # Between marks the target jumps: only erased marks count.
            return 4.0 + 3.0 * task.erased_fraction
        return super().observed_progress()

    def infer_phase(self) -> int:
        # Held on the board: keep wiping rather than lifting the eraser off.
        if self.sim.grasped(self.obj) and self.on_board():
            self._offset = self.sim.tcp - self.sim.pos(self.obj)
            return 5
        return super().infer_phase()

    def _lifted(self) -> bool:
        return self.sim.pos(self.obj)[2] - ERASER[2] > BOARD_TOP + 0.01

    def danger_persists(self, why: str) -> bool:
        if why == LIFTED:
            return self._lifted() and self.env.task.erased_fraction < SUCCESS_FRACTION
        return super().danger_persists(why)

    def settled(self, why: str) -> bool:
        """Lifted off: the eraser held on the board again."""
        if why == LIFTED:
            return self.sim.grasped(self.obj) and self.on_board()
        return super().settled(why)

    def risk(self, memory: dict) -> str:
        """Adds wiping's own failure: the eraser lifted off the board with writing left."""
        task = self.env.task
        memory["wiped"] = memory.get("wiped", False) or task.wiping(self.sim)
        if memory["wiped"] and self._lifted() and task.erased_fraction < SUCCESS_FRACTION:
            memory["wiped"] = False
            return LIFTED
        if task.erased.any():
            memory["held"] = self.sim.grasped(self.obj)
            return ""  # between marks the eraser is wherever the writing is
        return super().risk(memory)
