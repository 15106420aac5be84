"""Plug Charger: "plug the charger into the socket" (precise insertion, H = 5).

The charger starts in the gripper at a random pose with a small random in-hand
offset, so the insertion must be aligned from the charger's pose, not the hand's.
Its prong is 20 x 10 mm; the socket's hole is 25 x 15 mm and 25 mm deep
(2.5 mm clearance per side). Seated means: prong at least 20 mm deep, prong
centre within 4 mm of the hole's axis, heading within 10 degrees (mod 180),
and tilt under 10 degrees.
"""

from __future__ import annotations

import math

import numpy as np

from ..scene import fmt
from ..sim import Sim, tilt_of_quat, wrap_angle
from .base import Outcome, Task, sample_positions

HOUSING = (0.02, 0.015, 0.0125)
PRONG = (0.01, 0.005, 0.015)
HOLE = (0.0125, 0.0075)
DEPTH = 0.025
WALL = 0.008
#: Prong tip below the charger's origin (m).
TIP_BELOW = HOUSING[2] + 2 * PRONG[2]
SEAT_DEPTH = 0.02
SEAT_XY = 0.004
SEAT_ANGLE = math.radians(10)


def charger_xml() -> str:
    pz = -(HOUSING[2] + PRONG[2])
    return f"""
    <body name="charger" pos="0 0 0.5">
      <freejoint name="charger_free"/>
      <geom name="charger_housing" type="box" size="{fmt(HOUSING)}" mass="0.07" rgba="0.95 0.95 0.95 1"
            friction="1.5 0.02 0.002" condim="4"/>
      <geom name="charger_prong" type="box" pos="0 0 {pz}" size="{fmt(PRONG)}" mass="0.01"
            rgba="0.75 0.6 0.2 1" friction="0.4 0.01 0.001"/>
    </body>"""


def socket_xml() -> str:
    hx, hy, w, h = HOLE[0], HOLE[1], WALL, DEPTH / 2
    walls = [((hx + w), 0, w, hy + 2 * w), (-(hx + w), 0, w, hy + 2 * w), (0, hy + w, hx, w), (0, -(hy + w), hx, w)]
    geoms = "".join(
        f'<geom name="socket_wall{i}" type="box" pos="{x:.5f} {y:.5f} {h}" size="{sx:.5f} {sy:.5f} {h}" '
        f'rgba="0.2 0.2 0.22 1" friction="0.4 0.01 0.001"/>'
        for i, (x, y, sx, sy) in enumerate(walls))
    return f"""
    <body name="socket" pos="0.1 0 0">
      {geoms}
      <geom name="socket_plate" type="box" pos="0 0 0.0005" size="{hx + 2 * w} {hy + 2 * w} 0.0005"
            rgba="0.1 0.1 0.1 1" contype="0" conaffinity="0"/>
    </body>"""


class PlugCharger(Task):
    name = "plug-charger"
    env_id = "rapolicy/PlugCharger-v0"
    prompts = ("plug the charger into the socket",)
    chunk_len = 5
    max_steps = 100
    state_dim = 10
    objects = ("charger",)
    keypoint_bodies = ("charger", "socket")

    def objects_xml(self) -> str:
        return charger_xml() + socket_xml()

    def reset(self, sim: Sim, rng: np.random.Generator) -> None:
        hand, socket = sample_positions(rng, [((-0.18, 0.0), (-0.15, 0.15)), ((0.05, 0.2), (-0.15, 0.15))],
                                        min_dist=0.12)
        sim.set_static_pose("socket", [*socket, 0.0], yaw=rng.uniform(-0.8, 0.8))
        tcp = np.array([*hand, rng.uniform(0.12, 0.18)])
        yaw = float(rng.uniform(-0.6, 0.6))
        dx = rng.uniform(-0.004, 0.004)
        sim.set_hand(tcp, yaw, opening=2 * HOUSING[1])
        sim.set_gripper_target(0.0)
        offset = np.array([math.cos(yaw) * dx, math.sin(yaw) * dx, 0.0])
        sim.set_free_pose("charger", tcp + offset, yaw=yaw + rng.uniform(-0.12, 0.12))
        sim.step(40)  # let the fingers settle on the housing before the first decision

    def tip(self, sim: Sim) -> np.ndarray:
        i = sim.body_id("charger")
        return sim.data.xpos[i] - TIP_BELOW * sim.data.xmat[i].reshape(3, 3)[:, 2]

    def alignment(self, sim: Sim) -> tuple[float, float, float, float]:
        """(depth, xy offset, heading error, tilt) of the prong relative to the hole."""
        i = sim.body_id("charger")
        centre = sim.data.xpos[i] - (HOUSING[2] + PRONG[2]) * sim.data.xmat[i].reshape(3, 3)[:, 2]
        sock = sim.pos("socket")
        depth = DEPTH - float(self.tip(sim)[2] - sock[2])
        xy = float(np.linalg.norm(centre[:2] - sock[:2]))
        heading = abs(wrap_angle(sim.yaw("charger") - sim.yaw("socket"), math.pi))
        return depth, xy, heading, tilt_of_quat(sim.quat("charger"))

    def evaluate(self, sim: Sim) -> Outcome:
        depth, xy, heading, tilt = self.alignment(sim)
        seated = depth >= SEAT_DEPTH and xy < SEAT_XY and heading < SEAT_ANGLE and tilt < SEAT_ANGLE
        toppled = tilt > 0.6 and not sim.finger_touching("charger") and not seated
        return self.outcome(sim, seated, reason="charger dropped and toppled" if toppled else "",
                            extras={"insert_depth": depth, "insert_xy_err": xy})

    def privileged_state(self, sim: Sim) -> np.ndarray:
        yaw = sim.yaw("socket")
        return np.array(self.pose_features(sim, "charger") + [*sim.pos("socket")[:2], math.sin(yaw), math.cos(yaw)])
