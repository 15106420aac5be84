"""Where a task's objects appear in each camera: world points projected with the scene's camera models.

The targets of a keypoint head (docs/RESULTS.md section 1.2 (k)): each camera's first few soft-argmax channels
are asked to sit on an object, in the coordinates the soft-argmax reads (its grid, -1..1 over the cell centres).
The scene camera is fixed in the world; the wrist camera rides on the hand, which turns only about z, so its pose
is the TCP's position and yaw (the proprio) composed with the camera's pose on the hand.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from rapolicy_ray.envs import EnvConfig, make_env

#: Per task, the world points of the privileged state to locate: (state index of x, y[, z], z if not stored).
POINTS = {"plug-charger": ((0, 3, None), (6, 2, 0.012))}  # the charger's centre; the socket's mouth


def camera_models(task: str) -> dict[str, tuple[int, np.ndarray, np.ndarray, float]]:
    """Camera name -> (parent body id, position, rotation (columns: the camera's x, y, z in its parent), fovy)."""
    env = make_env(task, EnvConfig(render=False))
    m = env.sim.model
    out = {}
    for cam in range(m.ncam):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, m.cam_quat[cam])
        out[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, cam)] = (int(m.cam_bodyid[cam]), m.cam_pos[cam].copy(),
                                                                       rot.reshape(3, 3), float(m.cam_fovy[cam]))
    env.close()
    return out


def world_points(task: str, state: np.ndarray) -> np.ndarray:
    """(N, K, 3) world positions of the task's POINTS."""
    pts = []
    for i, dims, z in POINTS[task]:
        p = state[:, i:i + dims]
        pts.append(p if dims == 3 else np.c_[p, np.full(len(p), z)])
    return np.stack(pts, 1)


def project(task: str, state: np.ndarray, proprio: np.ndarray, grid: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Camera -> ((N, K, 2) soft-argmax grid coordinates (x right, y down), (N, K) in view)."""
    pts, out = world_points(task, state), {}
    s, c = proprio[:, 3], proprio[:, 4]
    for name, (body, pos, rot, fovy) in camera_models(task).items():
        if body == 0:
            cam_pos, cam_rot = np.broadcast_to(pos, (len(state), 3)), np.broadcast_to(rot, (len(state), 3, 3))
        else:  # on the hand: turned by its yaw about z, at the TCP
            rz = np.zeros((len(state), 3, 3))
            rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -s, s, c, 1
            cam_pos, cam_rot = proprio[:, :3] + rz @ pos, rz @ rot
        local = np.einsum("nji,nkj->nki", cam_rot, pts - cam_pos[:, None])  # R^T (p - c)
        depth = -local[..., 2]  # the camera looks along its -z
        f = 1.0 / math.tan(math.radians(fovy) / 2)
        ndc = np.stack([f * local[..., 0], -f * local[..., 1]], -1) / np.maximum(depth, 1e-6)[..., None]
        visible = (depth > 0) & (np.abs(ndc) < 1).all(-1)
        out[name] = (-1 + (grid * (ndc + 1) - 1) / (grid - 1), visible)  # pixel ndc -> the grid of cell centres
    return out
