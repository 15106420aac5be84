"""The keypoint head's targets (the notebook section 1.2 (k)): where a task's objects are in each camera, in the
soft-argmax's coordinates (-1..1 over the centres of the last map's cells), from a corpus frame's state and proprio.
"""
from __future__ import annotations

import numpy as np

from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.envs.cameras import camera_models, project as project_points, to_grid

#: Per task, the world points of the privileged state to locate: (state index of x, stored dims, z if not stored).
POINTS = {"plug-charger": ((0, 3, None), (6, 2, 0.012))}  # the charger's centre; the socket's mouth


def world_points(task: str, state: np.ndarray) -> np.ndarray:
    """(N, K, 3) world positions of the task's POINTS."""
    pts = []
    for i, dims, z in POINTS[task]:
        p = state[:, i:i + dims]
        pts.append(p if dims == 3 else np.c_[p, np.full(len(p), z)])
    return np.stack(pts, 1)


def project(task: str, state: np.ndarray, proprio: np.ndarray, grid: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Camera -> ((N, K, 2) soft-argmax grid coordinates (x right, y down), (N, K) in view)."""
    env = make_env(task, EnvConfig(render=False))
    models = camera_models(env.sim.model)
    env.close()
    out = {}
    for name, camera in models.items():
        xy, visible = project_points(camera, world_points(task, state), proprio)
        out[name] = (to_grid(xy, grid), visible)
    return out
