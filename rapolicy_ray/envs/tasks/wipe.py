"""Wipe Whiteboard: "pick up the whiteboard eraser and erase the red writing from the whiteboard".

The writing is a random wavy stroke of ``N_MARKS`` small red marks on a board
lying on the table. A mark vanishes only when it lies under the eraser's
footprint while the eraser is held (both fingers on it) and touches the board.
Success: at least 90% of the marks erased.
"""

from __future__ import annotations

import numpy as np

from ..scene import fmt
from ..sim import Sim
from .base import Outcome, Task

BOARD = (0.14, 0.09, 0.005)
BOARD_TOP = 2 * BOARD[2]
ERASER = (0.04, 0.02, 0.015)
N_MARKS = 24
MARK = 0.006
SUCCESS_FRACTION = 0.9
MARK_RGBA = (0.85, 0.08, 0.08, 1.0)


def board_xml() -> str:
    marks = "".join(
        f'<geom name="mark{i}" type="box" pos="0 0 {BOARD[2] + 0.0006}" size="{MARK} {MARK} 0.0004" '
        f'rgba="{fmt(MARK_RGBA)}" contype="0" conaffinity="0"/>' for i in range(N_MARKS))
    return f"""
    <body name="board" pos="0.05 0 {BOARD[2]}">
      <geom name="board" type="box" size="{fmt(BOARD)}" rgba="0.97 0.97 0.97 1" friction="0.12 0.005 0.0005"/>
      {marks}
    </body>"""


def eraser_xml() -> str:
    return f"""
    <body name="eraser" pos="0 0 0.5">
      <freejoint name="eraser_free"/>
      <!-- Low friction of its own: MuJoCo takes the larger of two geoms' coefficients, so the
           felt slides on the board (0.12) while the fingers (1.6) still hold it firmly. -->
      <geom name="eraser" type="box" size="{fmt(ERASER)}" mass="0.06" rgba="0.15 0.3 0.75 1"
            friction="0.12 0.005 0.0005" condim="4"/>
      <geom name="eraser_felt" type="box" pos="0 0 {-ERASER[2] + 0.002}" size="{ERASER[0] + 0.0005} {ERASER[1] + 0.0005} 0.002"
            rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0" mass="0.001"/>
    </body>"""


def stroke(rng: np.random.Generator) -> np.ndarray:
    """(N_MARKS, 2) board-frame positions along a random wave: the "writing"."""
    x = np.linspace(-0.09, 0.09, N_MARKS) + rng.uniform(-0.02, 0.02)
    amp, freq, phase = rng.uniform(0.015, 0.035), rng.uniform(1.0, 2.5), rng.uniform(0, 2 * np.pi)
    y = amp * np.sin(2 * np.pi * freq * (x / 0.18) + phase) + rng.uniform(-0.02, 0.02)
    return np.stack([x, y], axis=1)


class WipeWhiteboard(Task):
    name = "wipe-whiteboard"
    env_id = "rapolicy/WipeWhiteboard-v0"
    prompts = ("pick up the whiteboard eraser and erase the red writing from the whiteboard",)
    chunk_len = 10
    max_steps = 200
    state_dim = 6 + 3 + N_MARKS * 3
    objects = ("eraser",)

    def __init__(self) -> None:
        super().__init__()
        self.erased = np.zeros(N_MARKS, dtype=bool)
        self.marks_xy = np.zeros((N_MARKS, 2))
        self._mark_ids: np.ndarray | None = None

    def objects_xml(self) -> str:
        return board_xml() + eraser_xml()

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        if self._mark_ids is None:
            self._mark_ids = np.array([sim.geom_id(f"mark{i}") for i in range(N_MARKS)])
            self._eraser_geoms = sim.body_geoms("eraser")
            self._board_geom = [sim.geom_id("board")]
        from .stack import hand_start

        pos, yaw = hand_start(rng)
        sim.set_hand(pos, yaw, opening=0.08)
        board = np.array([rng.uniform(0.04, 0.12), rng.uniform(-0.05, 0.05)])
        sim.set_static_pose("board", [*board, BOARD[2]])
        local = stroke(rng)
        sim.model.geom_pos[self._mark_ids, :2] = local
        self.marks_xy = board + local
        # In front of the board, far enough that open fingers clear its edge at any heading.
        eraser = [board[0] - BOARD[0] - rng.uniform(0.075, 0.1), rng.uniform(-0.15, 0.15), ERASER[2]]
        sim.set_free_pose("eraser", eraser, yaw=rng.uniform(-np.pi, np.pi))
        self.set_erased(sim, np.zeros(N_MARKS, dtype=bool))

    def set_erased(self, sim: Sim, erased: np.ndarray) -> None:
        self.erased = erased.astype(bool).copy()
        sim.model.geom_rgba[self._mark_ids, 3] = np.where(self.erased, 0.0, 1.0)

    def wiping(self, sim: Sim) -> bool:
        """The eraser is held and touches the board."""
        return sim.grasped("eraser") and sim.touching(self._eraser_geoms, self._board_geom)

    def under_eraser(self, sim: Sim) -> np.ndarray:
        i = sim.body_id("eraser")
        rot = sim.data.xmat[i].reshape(3, 3)[:2, :2]
        local = (self.marks_xy - sim.data.xpos[i, :2]) @ rot
        return (np.abs(local[:, 0]) < ERASER[0]) & (np.abs(local[:, 1]) < ERASER[1])

    def after_substeps(self, sim: Sim) -> None:
        if self.erased.all() or not self.wiping(sim):
            return
        hit = self.under_eraser(sim) & ~self.erased
        if hit.any():
            self.set_erased(sim, self.erased | hit)

    @property
    def erased_fraction(self) -> float:
        return float(self.erased.mean())

    def evaluate(self, sim: Sim) -> Outcome:
        success = self.erased_fraction >= SUCCESS_FRACTION
        fell = self.off_table(sim)
        return Outcome(success=success, failure=bool(fell) and not success,
                       reason=f"{fell} off the table" if fell else "",
                       extras={"erased_fraction": self.erased_fraction})

    def privileged_state(self, sim: Sim) -> np.ndarray:
        marks = np.concatenate([self.marks_xy, (~self.erased)[:, None].astype(float)], axis=1)
        return np.concatenate([self.pose_features(sim, "eraser"), sim.pos("board"), marks.ravel()])
