"""Where world points appear in the scene's two cameras: the pinhole models of the MJCF's cameras.

What a keypoint head is trained against (the notebook section 1.2 (k)). The scene camera is fixed in the world;
the wrist camera rides on the hand, which turns only about z, so its pose is the TCP's position and yaw (the
proprio's first five numbers) composed with the camera's pose on the hand: a frame's projections need only its
privileged state and proprio, as a corpus stores them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """One camera: its pose in its parent (the world, or the hand), and its vertical field of view."""

    name: str
    on_hand: bool
    #: Position (3,) in the parent's frame.
    pos: np.ndarray
    #: (3, 3): columns are the camera's x (right), y (up) and z (backwards: it looks along -z) in the parent's frame.
    rot: np.ndarray
    fovy_deg: float


def camera_models(model: mujoco.MjModel) -> dict[str, CameraModel]:
    """The model's cameras by name (a camera not on the world body is taken to be on the hand)."""
    out = {}
    for cam in range(model.ncam):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.cam_quat[cam])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, cam)
        out[name] = CameraModel(name, bool(model.cam_bodyid[cam] != 0), model.cam_pos[cam].copy(), rot.reshape(3, 3),
                                float(model.cam_fovy[cam]))
    return out


def to_grid(xy: np.ndarray, grid: int) -> np.ndarray:
    """Image coordinates (-1 and 1 at the image's edges) -> a ``grid`` x ``grid`` soft-argmax's (-1 and 1 at the
    centres of its first and last cells), where a keypoint channel reads them."""
    return -1 + (grid * (xy + 1) - 1) / (grid - 1)


def project(camera: CameraModel, points: np.ndarray, proprio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, K, 3) of N frames with their proprio (N, P) -> (image coordinates (N, K, 2): x right and y
    down, -1 and 1 at the image's edges; in view (N, K): in front of the camera and inside the image)."""
    n = len(points)
    if camera.on_hand:  # turned by the hand's yaw about z, at the TCP
        s, c = proprio[:, 3], proprio[:, 4]
        rz = np.zeros((n, 3, 3))
        rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1.0
        cam_pos, cam_rot = proprio[:, :3] + rz @ camera.pos, rz @ camera.rot
    else:
        cam_pos, cam_rot = np.broadcast_to(camera.pos, (n, 3)), np.broadcast_to(camera.rot, (n, 3, 3))
    local = np.einsum("nji,nkj->nki", cam_rot, points - cam_pos[:, None])  # R^T (p - c)
    depth = -local[..., 2]
    f = 1.0 / math.tan(math.radians(camera.fovy_deg) / 2)  # square images: the same in x and y
    xy = np.stack([f * local[..., 0], -f * local[..., 1]], -1) / np.maximum(depth, 1e-9)[..., None]
    return xy, (depth > 0) & (np.abs(xy) < 1).all(-1)
