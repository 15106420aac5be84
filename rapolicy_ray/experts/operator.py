"""The simulated operator: a person watching the robot, taking over with the expert.

It takes over when the robot is about to fail (the expert's ``risk``: object
dropped or knocked away, plug misaligned near the socket, eraser lifted off
the board) or has made no progress for ``patience`` decisions, acts for
``takeover_steps`` control steps or until the sub-goal is reached (the
watched progress moves to the next stage), then hands back. Every decision it
makes is a function of the world and its seed, so runs are repeatable.

A real robot's operator (keyboard, spacemouse) implements the same ``Operator``
protocol; ``NoOperator`` is the unattended case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..envs.env import ManipulationEnv
from . import make_expert


@dataclass(frozen=True)
class OperatorConfig:
    """The take-over rule. Hold it fixed across the variants of a comparison (SPEC §7)."""

    #: False: the operator never intervenes.
    enabled: bool = True
    #: Decisions (action chunks) without progress before taking over (K).
    patience: int = 4
    #: Gain in watched progress that counts as progress.
    min_progress: float = 0.05
    #: Control steps the operator acts per take-over at most (M).
    takeover_steps: int = 20
    #: Hand back as soon as the sub-goal of the take-over is reached.
    handback_on_subgoal: bool = True
    #: Take over when the robot is about to fail, not only when it stalls.
    watch_risk: bool = True
    #: Std of the operator's own action noise (normalised units): an imperfect person.
    noise: float = 0.0
    #: Speed of the operator's corrections against the scripted expert's (a person at a teleop device is slower:
    #: < 1 scales its motion, not its gripper), so a rescue costs the time a person's would.
    speed: float = 1.0
    #: Take-overs per episode at most (None: every time the rule fires); after them the robot is on its own
    #: and the episode can fail, as when a person stops rescuing a hopeless attempt.
    max_takeovers: int | None = None
    #: Height (m) above the goal within which a misaligned approach is "about to fail" (plug-charger's risk);
    #: small: the operator waits until contact is near, leaving the policy room to correct itself.
    risk_height: float = 0.012

    def __post_init__(self) -> None:
        if self.max_takeovers is not None and self.max_takeovers < 0:
            raise ValueError(f"OperatorConfig.max_takeovers must be >= 0 (or None: no limit), got {self.max_takeovers}")
        if self.patience < 1 or self.takeover_steps < 1:
            raise ValueError("OperatorConfig.patience and takeover_steps must be >= 1, "
                             f"got {self.patience} and {self.takeover_steps}")
        if not 0 < self.speed <= 1:
            raise ValueError(f"OperatorConfig.speed must be in (0, 1] (a fraction of the expert's), got {self.speed}")
        if self.noise < 0 or self.min_progress < 0 or self.risk_height < 0:
            raise ValueError("OperatorConfig.noise, min_progress and risk_height must be >= 0")


class Operator(Protocol):
    """Who may take the robot over: simulated, a person at a keyboard, or nobody."""

    def reset(self, seed: int | None = None) -> None:
        """A new episode starts."""

    def begin_decision(self) -> None:
        """The policy is about to propose a new action chunk."""

    def act(self, proposed: np.ndarray) -> tuple[np.ndarray, bool]:
        """The action to execute this control step, and whether the operator chose it."""


class NoOperator:
    def reset(self, seed: int | None = None) -> None:
        pass

    def begin_decision(self) -> None:
        pass

    def act(self, proposed: np.ndarray) -> tuple[np.ndarray, bool]:
        return proposed, False


class SimulatedOperator:
    """Takes over with the task's scripted expert by the rule in ``OperatorConfig``."""

    def __init__(self, env: ManipulationEnv, config: OperatorConfig | None = None, seed: int | None = None):
        self.env = env
        self.config = config or OperatorConfig()
        self.expert = make_expert(env, noise=self.config.noise, seed=seed)
        self.expert.risk_height = self.config.risk_height
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        self.memory: dict = {}
        self.active = 0          # control steps left in the current take-over
        self.stage = 0           # integer part of the progress when it took over
        self.best = -math.inf
        self.stale = 0
        self.takeovers = 0
        self.reasons: list[str] = []

    def _may_take_over(self) -> bool:
        limit = self.config.max_takeovers
        return self.config.enabled and (limit is None or self.takeovers < limit)

    def begin_decision(self) -> None:
        if not self._may_take_over() or self.active:
            return
        progress = self.expert.observed_progress()
        if progress > self.best + self.config.min_progress:
            self.best, self.stale = progress, 0
        else:
            self.stale += 1
        if self.stale >= self.config.patience:
            self._take_over("no progress", progress)

    def act(self, proposed: np.ndarray) -> tuple[np.ndarray, bool]:
        if not self.config.enabled:
            return proposed, False
        if not self.active and self.config.watch_risk and self._may_take_over():
            why = self.expert.risk(self.memory)
            if why:
                self._take_over(why, self.expert.observed_progress())
        if not self.active:
            return proposed, False
        action = self.expert.act()
        if self.config.speed != 1.0:
            action = np.concatenate([action[:-1] * self.config.speed, action[-1:]]).astype(action.dtype)
        self.active -= 1
        progress = self.expert.observed_progress()
        if self.config.handback_on_subgoal and math.floor(progress) > self.stage:
            self.active = 0
        if not self.active:
            self.best, self.stale = progress, 0
            self.memory.clear()
        return action, True

    def _take_over(self, why: str, progress: float) -> None:
        self.expert.resync()
        self.active = self.config.takeover_steps
        self.stage = math.floor(progress)
        self.takeovers += 1
        self.reasons.append(why)
