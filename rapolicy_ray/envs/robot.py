"""The interface a robot implements: the simulated tasks are its first implementation.

A real arm (Franka behind a ROS 2 or libfranka bridge, say) plugs into rollout
by implementing ``RobotEnv``; nothing else in the framework looks further.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np


@runtime_checkable
class RobotEnv(Protocol):
    """One robot cell running one task, stepped at its control rate.

    Spaces (identical for sim and robot):
      * ``action_space``: Box(-1, 1, (5,)): dx, dy, dz, dyaw of the end-effector
        target per control step, scaled by the documented limits (sim: 2 cm and
        0.15 rad at 10 Hz), and the gripper command (> 0 grasp, <= 0 open).
      * ``observation_space``: Dict with ``wrist_rgb`` and ``scene_rgb`` (uint8
        S x S x 3), ``proprio`` (float32 (11,): EE xyz, sin/cos yaw, gripper
        opening, EE linear velocity, yaw rate, opening rate) and ``instruction``
        (str). A state-only sim replaces the images with ``state``.

    ``step`` returns gymnasium's 5-tuple. ``reward`` is 10 on success, else 0;
    ``terminated`` on success or an unrecoverable failure; ``truncated`` at the
    time limit. A robot without automatic success detection sets
    ``info["success"]`` from the operator's key press.

    ``info`` keys (a robot fills what it can): ``task`` (str), ``prompt`` (int),
    ``step`` (int), ``success`` (bool), ``failure`` (bool), ``failure_reason``
    (str), ``clipped`` (int, components clipped this step), ``clip_count`` (int,
    this episode); the sim adds ``privileged`` (float32 object state), which
    only experts, the simulated operator and tests may read.

    Optional: ``advance(action) -> (reward, terminated, truncated, info)`` and
    ``observe() -> obs``, a step without its observation and the observation
    on demand; chunk execution then reads cameras once per chunk (the sim
    renders only then). A robot without them is stepped with ``step``.

    ``task`` carries ``name``, ``prompts``, ``chunk_len`` (H) and ``max_steps``;
    ``config.control_period`` is the seconds one step stands for on the robot.
    """

    observation_space: gym.spaces.Dict
    action_space: gym.spaces.Box
    task: Any
    config: Any
    max_steps: int

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Bring the cell to a start state (a robot: move home, the person resets the scene)."""

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        """Apply one action for one control period."""

    def close(self) -> None:
        """Release cameras and connections."""
