"""Scripted experts: privileged-state controllers that record demos and play the operator.

An expert is a small state machine over named phases. Each call re-checks its
phase against the world (a dropped object sends a carry phase back to the
approach), so the operator can hand it control at any moment: ``resync``
infers the phase from the state alone. ``progress`` is monotone along a
successful run (phase index plus the fraction of the phase's distance
covered), which is what the operator watches for "no progress".

Noise: Gaussian of std ``noise`` (normalised units) on the translation and yaw
components; the gripper command is never perturbed. ``last_clean`` keeps the
action before the noise: recorded as the label while the noisy one is executed,
the demos visit the states around the expert's path with the expert's
corrections from them (DART: Laskey et al., "DART: Noise injection for robust
imitation learning", CoRL 2017).
"""

from __future__ import annotations

import math

import numpy as np

from ..envs.env import ManipulationEnv
from ..envs.sim import wrap_angle

OPEN, CLOSE = -1.0, 1.0


class Expert:
    """Base of the per-task experts: phase bookkeeping, motion primitive, noise."""

    #: Phase names in order; progress counts through them.
    phases: tuple[str, ...] = ()
    #: How far above its goal (m) a misaligned approach counts as about to fail (the operator's risk rule;
    #: plug-charger); set from ``OperatorConfig.risk_height``.
    risk_height: float = 0.012

    def __init__(self, env: ManipulationEnv, noise: float = 0.0, seed: int | None = None):
        if noise < 0:
            raise ValueError(f"expert noise must be >= 0, got {noise}")
        self.env = env
        self.sim = env.sim
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.phase = 0
        self.counter = 0
        self._dist = 0.0
        self._dist0 = 1.0

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.resync()

    def resync(self) -> None:
        """Infer the phase from the world (episode start or an operator take-over)."""
        self.set_phase(self.infer_phase())

    def set_phase(self, phase: int) -> None:
        if phase != self.phase:
            self.counter = 0
            self._dist0 = 1e-9
        self.phase = phase

    def infer_phase(self) -> int:
        return 0

    def act(self) -> np.ndarray:
        """The next normalised action (5,), noise included."""
        a = self.policy()
        self.counter += 1
        self.last_clean = np.clip(a, -1.0, 1.0).astype(np.float32)
        if self.noise > 0:
            a = a.copy()
            a[:4] += self.rng.normal(0.0, self.noise, 4)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def policy(self) -> np.ndarray:
        raise NotImplementedError

    # -- what a person watching decides (experts.operator) -----------------
    def danger_persists(self, why: str) -> bool:
        """Whether the danger that ``risk`` named is still there (a late operator acts only then)."""
        return True

    def settled(self, why: str) -> bool:
        """Whether a take-over for ``why`` has put the danger behind (a person hands back then)."""
        return False

    @property
    def progress(self) -> float:
        """Phase index plus the fraction of the current phase's distance covered."""
        frac = 1.0 - min(1.0, self._dist / max(self._dist0, 1e-6))
        return self.phase + 0.99 * frac

    @property
    def phase_name(self) -> str:
        return self.phases[self.phase]

    # -- motion primitive --------------------------------------------------
    def toward(self, target, yaw: float | None, grip: float, max_speed: float = 1.0,
               yaw_period: float = 2 * math.pi) -> np.ndarray:
        """Move the TCP straight at ``target`` (m) and turn to ``yaw`` (rad), saturated."""
        cfg = self.env.config
        delta = (np.asarray(target, dtype=float) - self.sim.tcp) / cfg.pos_limit
        dist = float(np.linalg.norm(np.asarray(target) - self.sim.tcp))
        self._dist = dist
        self._dist0 = max(self._dist0, dist)
        peak = np.max(np.abs(delta))
        if peak > max_speed:
            delta *= max_speed / peak
        dyaw = 0.0
        if yaw is not None:
            dyaw = float(np.clip(wrap_angle(yaw - self.sim.tcp_yaw, yaw_period) / cfg.yaw_limit, -1, 1))
        return np.array([*delta, dyaw, grip], dtype=np.float64)

    def hold(self, grip: float) -> np.ndarray:
        return self.toward(self.sim.tcp, None, grip)

    def near(self, target, tol: float) -> bool:
        return float(np.linalg.norm(np.asarray(target) - self.sim.tcp)) < tol

    def yaw_close(self, yaw: float, tol: float, period: float = 2 * math.pi) -> bool:
        return abs(wrap_angle(yaw - self.sim.tcp_yaw, period)) < tol


def grasp_yaw(obj_yaw: float, hand_yaw: float, period: float) -> float:
    """The hand heading that grasps an object of rotational symmetry ``period`` with least turning."""
    return hand_yaw + wrap_angle(obj_yaw - hand_yaw, period)


def clamp_yaw(yaw: float) -> float:
    """Keep a commanded heading inside the env's yaw range [-pi, pi]."""
    if yaw > math.pi:
        return yaw - math.pi
    if yaw < -math.pi:
        return yaw + math.pi
    return yaw
