"""Wipe Whiteboard: "pick up the whiteboard eraser and erase the red writing from the whiteboard".

The writing is a random wavy stroke of ``N_MARKS`` small red marks on a board
lying on the table. A mark vanishes only when it lies under the eraser's
footprint while the eraser is held (both fingers on it) and touches the board.
Success: at least 90% of the marks erased.

The marks are painted into the board's texture rather than drawn as geoms:
software rendering pays per draw call, and 24 mark geoms cost more than the
rest of the scene together. The env re-uploads the texture when marks vanish.
"""

from __future__ import annotations

import numpy as np

from ..scene import fmt
from ..sim import Sim
from .base import Outcome, Task
from .stack import hand_start

BOARD = (0.14, 0.09, 0.005)
BOARD_TOP = 2 * BOARD[2]
ERASER = (0.04, 0.02, 0.015)
N_MARKS = 24
MARK = 0.006
SUCCESS_FRACTION = 0.9
MARK_RGBA = (0.85, 0.08, 0.08, 1.0)


#: Texture resolution of the board face: 2 mm per texel.
TEX_W, TEX_H = 140, 90
BOARD_RGB = (247, 247, 247)


def board_assets() -> str:
    return f"""
    <texture name="board_tex" type="2d" builtin="flat" rgb1="0.97 0.97 0.97" width="{TEX_W}" height="{TEX_H}"/>
    <material name="board_mat" texture="board_tex" texrepeat="1 1" texuniform="false" specular="0"/>"""


def board_xml() -> str:
    return f"""
    <body name="board" pos="0.05 0 {BOARD[2]}">
      <geom name="board" type="box" size="{fmt(BOARD)}" rgba="0.97 0.97 0.97 1" friction="0.12 0.005 0.0005"/>
      <geom name="board_face" type="plane" pos="0 0 {BOARD[2] + 0.0003}" size="{BOARD[0]} {BOARD[1]} 0.01"
            material="board_mat" contype="0" conaffinity="0"/>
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
    keypoint_bodies = ("eraser", "board")

    def __init__(self) -> None:
        super().__init__()
        self.erased = np.zeros(N_MARKS, dtype=bool)
        self.marks_xy = np.zeros((N_MARKS, 2))
        self.local_xy = np.zeros((N_MARKS, 2))
        self._texels: np.ndarray | None = None

    def objects_xml(self) -> str:
        return board_xml() + eraser_xml()

    def assets_xml(self) -> str:
        return board_assets()

    def _bind(self, sim: Sim) -> None:
        import mujoco

        m = sim.model
        self._tex_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, "board_tex")
        adr, nc = int(m.tex_adr[self._tex_id]), int(m.tex_nchannel[self._tex_id])
        self._texels = m.tex_data[adr:adr + TEX_W * TEX_H * nc].reshape(TEX_H, TEX_W, nc)
        self._eraser_geoms = sim.body_geoms("eraser")
        self._board_geom = [sim.geom_id("board")]

    def mark_texels(self) -> np.ndarray:
        """(N_MARKS, 2) integer (row, column) of each mark's centre in the board texture."""
        col = (self.local_xy[:, 0] + BOARD[0]) / (2 * BOARD[0]) * TEX_W
        row = (BOARD[1] - self.local_xy[:, 1]) / (2 * BOARD[1]) * TEX_H  # texture rows run along -y
        return np.stack([row, col], axis=1).astype(int).clip(0, [TEX_H - 1, TEX_W - 1])

    def paint(self) -> None:
        """Redraw the writing into the texture; the env uploads it before the next frame."""
        tex = self._texels
        tex[...] = BOARD_RGB[: tex.shape[2]]
        r = max(1, int(round(MARK / (2 * BOARD[0]) * TEX_W)))
        red = (np.array(MARK_RGBA[:3]) * 255).astype(np.uint8)[: tex.shape[2]]
        for (row, col), gone in zip(self.mark_texels(), self.erased):
            if not gone:
                tex[max(0, row - r):row + r, max(0, col - r):col + r] = red
        self.dirty_textures.add(self._tex_id)

    def painted_marks(self) -> int:
        """Marks still visible in the texture (what the cameras show)."""
        rc = self.mark_texels()
        return int((self._texels[rc[:, 0], rc[:, 1], 0] != BOARD_RGB[0]).sum())

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        if self._texels is None:
            self._bind(sim)
        pos, yaw = hand_start(rng)
        sim.set_hand(pos, yaw, opening=0.08)
        board = np.array([rng.uniform(0.04, 0.12), rng.uniform(-0.05, 0.05)])
        sim.set_static_pose("board", [*board, BOARD[2]])
        self.local_xy = stroke(rng)
        self.marks_xy = board + self.local_xy
        # In front of the board, far enough that open fingers clear its edge at any heading.
        eraser = [board[0] - BOARD[0] - rng.uniform(0.075, 0.1), rng.uniform(-0.15, 0.15), ERASER[2]]
        sim.set_free_pose("eraser", eraser, yaw=rng.uniform(-np.pi, np.pi))
        self.set_erased(sim, np.zeros(N_MARKS, dtype=bool))

    def set_erased(self, sim: Sim, erased: np.ndarray) -> None:
        self.erased = erased.astype(bool).copy()
        self.paint()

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
        return self.outcome(sim, self.erased_fraction >= SUCCESS_FRACTION,
                            extras={"erased_fraction": self.erased_fraction})

    def privileged_state(self, sim: Sim) -> np.ndarray:
        marks = np.concatenate([self.marks_xy, (~self.erased)[:, None].astype(float)], axis=1)
        return np.concatenate([self.pose_features(sim, "eraser"), sim.pos("board"), marks.ravel()])
