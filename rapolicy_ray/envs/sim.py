"""A thin MuJoCo wrapper: named lookups, the gripper, contacts, poses.

Tasks, experts and the operator read the world only through this class, so a
task never indexes ``qpos`` by hand and the gripper's geometry lives in one place.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .scene import FINGER_RANGE


def yaw_of_quat(q: np.ndarray) -> float:
    """Heading (rotation about world z) of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_of_yaw(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def wrap_angle(a: float, period: float = 2 * math.pi) -> float:
    """Wrap ``a`` into [-period/2, period/2): symmetric parts use period pi or pi/2."""
    return (a + period / 2) % period - period / 2


def tilt_of_quat(q: np.ndarray) -> float:
    """Angle (rad) between the body's z axis and world z."""
    w, x, y, z = q
    zz = 1.0 - 2.0 * (x * x + y * y)
    return math.acos(max(-1.0, min(1.0, zz)))


class Sim:
    """Model + data of one scene, with the lookups every task needs."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.data = mujoco.MjData(model)
        self._body = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
        self._geom = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)
        self.hand_id = self._body("hand")
        self.mocap_id = int(model.body_mocapid[self._body("mocap")])
        self.finger_geoms = (self._geom("finger_left"), self._geom("finger_right"))
        self.finger_qadr = [
            int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"finger_{s}")])
            for s in ("left", "right")
        ]
        self.finger_dadr = [
            int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"finger_{s}")])
            for s in ("left", "right")
        ]
        self._masks: dict[tuple, np.ndarray] = {}
        self._body_geoms: dict[str, np.ndarray] = {}
        self.hand_qadr = int(model.jnt_qposadr[model.body_jntadr[self.hand_id]])
        self.hand_dadr = int(model.jnt_dofadr[model.body_jntadr[self.hand_id]])

    # -- names -------------------------------------------------------------
    def body_id(self, name: str) -> int:
        i = self._body(name)
        if i < 0:
            raise KeyError(f"no body named {name!r} in model {self.model.names[:20]!r}")
        return i

    def geom_id(self, name: str) -> int:
        i = self._geom(name)
        if i < 0:
            raise KeyError(f"no geom named {name!r}")
        return i

    def body_geoms(self, name: str) -> np.ndarray:
        cached = self._body_geoms.get(name)
        if cached is None:
            cached = self._body_geoms[name] = np.flatnonzero(self.model.geom_bodyid == self.body_id(name))
        return cached

    # -- poses -------------------------------------------------------------
    def pos(self, body: str) -> np.ndarray:
        return self.data.xpos[self.body_id(body)].copy()

    def quat(self, body: str) -> np.ndarray:
        return self.data.xquat[self.body_id(body)].copy()

    def yaw(self, body: str) -> float:
        return yaw_of_quat(self.data.xquat[self.body_id(body)])

    def linvel(self, body: str) -> np.ndarray:
        """World-frame linear velocity of a body with a free joint."""
        adr = int(self.model.jnt_dofadr[self.model.body_jntadr[self.body_id(body)]])
        return self.data.qvel[adr:adr + 3].copy()

    def set_free_pose(self, body: str, pos, yaw: float = 0.0, quat=None) -> None:
        adr = int(self.model.jnt_qposadr[self.model.body_jntadr[self.body_id(body)]])
        self.data.qpos[adr:adr + 3] = pos
        self.data.qpos[adr + 3:adr + 7] = quat_of_yaw(yaw) if quat is None else quat
        dadr = int(self.model.jnt_dofadr[self.model.body_jntadr[self.body_id(body)]])
        self.data.qvel[dadr:dadr + 6] = 0.0

    def set_static_pose(self, body: str, pos, yaw: float = 0.0) -> None:
        """Move a body without joints (socket, basket, board); call ``forward`` after."""
        i = self.body_id(body)
        self.model.body_pos[i] = pos
        self.model.body_quat[i] = quat_of_yaw(yaw)

    # -- gripper -----------------------------------------------------------
    @property
    def tcp(self) -> np.ndarray:
        return self.data.xpos[self.hand_id].copy()

    @property
    def tcp_yaw(self) -> float:
        return yaw_of_quat(self.data.xquat[self.hand_id])

    @property
    def tcp_vel(self) -> np.ndarray:
        """Linear (3) and yaw-rate (1) velocity of the hand."""
        v = self.data.qvel[self.hand_dadr:self.hand_dadr + 6]
        return np.array([v[0], v[1], v[2], v[5]])

    @property
    def opening(self) -> float:
        """Distance between the finger pads (m)."""
        return float(self.data.qpos[self.finger_qadr[0]] + self.data.qpos[self.finger_qadr[1]])

    @property
    def opening_vel(self) -> float:
        return float(self.data.qvel[self.finger_dadr[0]] + self.data.qvel[self.finger_dadr[1]])

    def set_hand(self, pos, yaw: float, opening: float) -> None:
        """Teleport hand, mocap target and fingers (reset only)."""
        self.data.qpos[self.hand_qadr:self.hand_qadr + 3] = pos
        self.data.qpos[self.hand_qadr + 3:self.hand_qadr + 7] = quat_of_yaw(yaw)
        self.data.qvel[self.hand_dadr:self.hand_dadr + 6] = 0.0
        self.data.mocap_pos[self.mocap_id] = pos
        self.data.mocap_quat[self.mocap_id] = quat_of_yaw(yaw)
        q = np.clip(opening / 2, 0.0, FINGER_RANGE)
        for adr in self.finger_qadr:
            self.data.qpos[adr] = q
        self.data.ctrl[:2] = q

    def set_mocap(self, pos, yaw: float) -> None:
        self.data.mocap_pos[self.mocap_id] = pos
        self.data.mocap_quat[self.mocap_id] = quat_of_yaw(yaw)

    def set_gripper_target(self, opening: float) -> None:
        self.data.ctrl[:2] = np.clip(opening / 2, 0.0, FINGER_RANGE)

    @property
    def gripper_commanded_closed(self) -> bool:
        """Whether the fingers' last target was the closed one (not whether they have closed yet)."""
        return bool(self.data.ctrl[0] < FINGER_RANGE / 2)

    # -- contacts ----------------------------------------------------------
    def contact_pairs(self) -> np.ndarray:
        """(ncon, 2) geom ids of the active contacts."""
        return self.data.contact.geom[: self.data.ncon]

    def _mask(self, geoms) -> np.ndarray:
        key = tuple(int(g) for g in geoms)
        mask = self._masks.get(key)
        if mask is None:
            mask = np.zeros(self.model.ngeom, bool)
            mask[list(key)] = True
            self._masks[key] = mask
        return mask

    def touching(self, geoms_a, geoms_b) -> bool:
        """Some geom of ``geoms_a`` is in contact with some geom of ``geoms_b``."""
        pairs = self.contact_pairs()
        if len(pairs) == 0:
            return False
        a, b = self._mask(geoms_a)[pairs], self._mask(geoms_b)[pairs]
        return bool(np.any((a[:, 0] & b[:, 1]) | (a[:, 1] & b[:, 0])))

    def grasped(self, body: str) -> bool:
        """Both finger pads touch the body: it is held."""
        geoms = self.body_geoms(body)
        return all(self.touching([f], geoms) for f in self.finger_geoms)

    def finger_touching(self, body: str) -> bool:
        return self.touching(list(self.finger_geoms), self.body_geoms(body))

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)
