"""What a task adds to the bench: bodies, randomisation, success and failure.

A task object is owned by one env and may keep per-episode state (erased
marks, a stillness counter, the commanded prompt). Shared geometric
predicates live here so every task judges "in the basket" or "stacked" alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..scene import TABLE_HALF
from ..sim import Sim, tilt_of_quat, wrap_angle


@dataclass
class Outcome:
    """The task's judgement of the current state."""

    #: The task is done as a person would judge it.
    success: bool = False
    #: The episode cannot be recovered (object off the table, wrong object placed).
    failure: bool = False
    #: Why it failed, for logs and tests ("" when it did not).
    reason: str = ""
    #: Task-specific scalars for ``info`` (e.g. erased fraction).
    extras: dict = field(default_factory=dict)


class Task:
    """Base of the five tasks; subclasses fill in the scene and the judgement."""

    name: str = ""
    env_id: str = ""
    prompts: tuple[str, ...] = ()
    #: Action-chunk horizon H of this task (SPEC §2).
    chunk_len: int = 10
    #: Time limit in control steps.
    max_steps: int = 200
    #: Length of the privileged state vector.
    state_dim: int = 0
    #: Names of the movable objects (for the off-table check and the operator).
    objects: tuple[str, ...] = ()
    #: Bodies a keypoint head locates in the cameras (the objects and their goals; PretrainConfig.keypoint_weight).
    keypoint_bodies: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.prompt = 0
        #: Texture ids whose pixels the task changed; the env re-uploads them before rendering.
        self.dirty_textures: set[int] = set()

    @property
    def instruction(self) -> str:
        return self.prompts[self.prompt]

    def objects_xml(self) -> str:
        raise NotImplementedError

    def extra_contact(self) -> str:
        return ""

    def assets_xml(self) -> str:
        """Extra ``<asset>`` children (textures, materials)."""
        return ""

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        """Place the hand and objects for a new episode (``self.prompt`` is already set)."""
        raise NotImplementedError

    def after_substeps(self, sim: Sim) -> None:
        """Called several times per control step (wiping erases here)."""

    def evaluate(self, sim: Sim) -> Outcome:
        raise NotImplementedError

    def privileged_state(self, sim: Sim) -> np.ndarray:
        raise NotImplementedError

    # -- helpers shared by the tasks --------------------------------------
    def outcome(self, sim: Sim, success: bool, reason: str = "", extras: dict | None = None) -> Outcome:
        """Success, or failure for ``reason`` (default: an object off the table)."""
        if not reason:
            fell = self.off_table(sim)
            reason = f"{fell} off the table" if fell else ""
        return Outcome(success=success, failure=bool(reason) and not success, reason=reason, extras=extras or {})

    def settled(self, sim: Sim, obj: str, placed: bool) -> bool:
        """``placed`` held, with ``obj`` released and still, for the task's timer's steps."""
        return self.timer.update(placed and not sim.finger_touching(obj), sim, obj)

    def off_table(self, sim: Sim) -> str:
        """Name of an object that fell off the table, or ""."""
        for obj in self.objects:
            p = sim.pos(obj)
            if p[2] < -0.05 or abs(p[0]) > TABLE_HALF[0] + 0.02 or abs(p[1]) > TABLE_HALF[1] + 0.02:
                return obj
        return ""

    @staticmethod
    def pose_features(sim: Sim, body: str) -> list[float]:
        """Position, heading as (sin, cos), and tilt: 6 numbers."""
        p = sim.pos(body)
        yaw = sim.yaw(body)
        return [*p, math.sin(yaw), math.cos(yaw), tilt_of_quat(sim.quat(body))]


def sample_positions(rng: np.random.Generator, boxes, min_dist: float, tries: int = 200):
    """One xy per box ((xmin, xmax), (ymin, ymax)), pairwise at least ``min_dist`` apart."""
    for _ in range(tries):
        pts = [np.array([rng.uniform(*bx), rng.uniform(*by)]) for bx, by in boxes]
        if all(np.linalg.norm(a - b) >= min_dist for i, a in enumerate(pts) for b in pts[i + 1:]):
            return pts
    raise RuntimeError(f"could not place {len(boxes)} objects {min_dist} m apart; widen the ranges")


def in_basket(sim: Sim, obj: str, basket: str = "basket", inner_half=(0.075, 0.075), rim=0.055) -> bool:
    """The object's centre is inside the basket's walls and below its rim."""
    p = sim.pos(obj)
    b = sim.pos(basket)
    return bool(abs(p[0] - b[0]) < inner_half[0] and abs(p[1] - b[1]) < inner_half[1] and p[2] < b[2] + rim)


def stacked(sim: Sim, top: str, bottom: str, block: float, xy_tol=0.01, yaw_tol=math.radians(12)) -> bool:
    """``top`` rests on ``bottom``: one block height above, centred, and square to it."""
    pt, pb = sim.pos(top), sim.pos(bottom)
    dz = pt[2] - pb[2]
    aligned = abs(wrap_angle(sim.yaw(top) - sim.yaw(bottom), math.pi / 2)) < yaw_tol
    return bool(abs(dz - block) < 0.006 and np.linalg.norm(pt[:2] - pb[:2]) < xy_tol and aligned)


class StillnessTimer:
    """Counts consecutive control steps a condition held while a body was still."""

    def __init__(self, needed: int, speed: float = 0.02):
        self.needed, self.speed, self.count = needed, speed, 0

    def reset(self) -> None:
        self.count = 0

    def update(self, condition: bool, sim: Sim, body: str) -> bool:
        still = float(np.linalg.norm(sim.linvel(body))) < self.speed
        self.count = self.count + 1 if (condition and still) else 0
        return self.count >= self.needed
