"""Environment configuration: a frozen dataclass, one line of doc per field."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class EnvConfig:
    """How a simulated task is run and observed."""

    #: Side of both square camera images (px); 0 or less is rejected.
    image_size: int = 96
    #: False: no rendering, the privileged state is the observation (fast tests).
    render: bool = True
    #: Control rate (Hz); one action is one control period.
    control_hz: float = 10.0
    #: Physics step (s); control_period / timestep substeps per action.
    timestep: float = 0.004
    #: TCP translation for a normalised action of 1 (m per control step).
    pos_limit: float = 0.02
    #: Yaw change for a normalised action of 1 (rad per control step).
    yaw_limit: float = 0.15
    #: Time limit in control steps; None uses the task's own.
    max_steps: int | None = None
    #: The gripper command's dead band h in [0, 1): once closed the fingers open only on a command at or below -h,
    #: once open they close only above +h, as a teleop's grasp button is held (issue 43: a one-step actor's chunk
    #: commands open for a step mid-carry); 0: the binary command at 0, the paper's robot.
    gripper_hysteresis: float = 0.0

    def __post_init__(self) -> None:
        if self.render and self.image_size <= 0:
            raise ValueError(
                f"EnvConfig.image_size must be a positive number of pixels, got {self.image_size}; "
                "use e.g. image_size=96, or render=False for state-only observations"
            )
        for name in ("control_hz", "timestep", "pos_limit", "yaw_limit"):
            if getattr(self, name) <= 0:
                raise ValueError(f"EnvConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.gripper_hysteresis < 1.0:
            raise ValueError(f"EnvConfig.gripper_hysteresis must be in [0, 1) (a dead band on the command's [-1, 1]), "
                             f"got {self.gripper_hysteresis}")
        if self.max_steps is not None and self.max_steps <= 0:
            raise ValueError(f"EnvConfig.max_steps must be > 0 or None, got {self.max_steps}")
        ratio = 1.0 / (self.control_hz * self.timestep)
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"control period 1/{self.control_hz} s is not a whole number of timesteps "
                f"({self.timestep} s); pick values whose ratio is an integer"
            )

    @property
    def substeps(self) -> int:
        return int(round(1.0 / (self.control_hz * self.timestep)))

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_hz

    def replace(self, **changes) -> "EnvConfig":
        return dataclasses.replace(self, **changes)
