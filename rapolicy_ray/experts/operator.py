"""The simulated operator: a person watching the robot, taking over with the expert.

It takes over when the robot is about to fail (the expert's ``risk``: object
dropped or knocked away, plug misaligned near the socket, eraser lifted off
the board) or has made no progress for ``patience`` task chunks, acts for
``takeover_steps`` control steps or until the sub-goal is reached (the
watched progress moves to the next stage), then hands back. Every decision it
makes is a function of the world and its seed, so runs are repeatable.

The defaults are the *perfect* operator: it sees every risk the step it
appears and corrects at once and flawlessly. A person is not that
(``OPERATOR_PRESETS["person"]``): they react some hundreds of milliseconds
late (``reaction_steps``; a danger the policy corrected meanwhile is left
alone), miss some moments (``attention``), correct imprecisely (``noise``,
``gain_std``), hand back once the danger is past (``handback_when_safe``) and
let the robot try again before stepping in once more (``cooldown_steps``).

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
    #: Checks without progress before taking over (K); a check every H control steps of the task (its chunk),
    #: whatever chunk the policy acts in (a single-step policy meets the same operator in time).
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
    #: Control steps between seeing a risk and acting on it (a person's reaction); the take-over starts only if
    #: the danger is still there then, so a slip the policy corrects by itself is left alone.
    reaction_steps: int = 0
    #: Probability that the operator is watching during a decision (a person misses some moments; a danger
    #: missed is seen at a later watched decision if it is still there).
    attention: float = 1.0
    #: Std of a per-take-over gain on the correction's motion (1 + N(0, gain_std^2)): a person under- or
    #: overshoots; 0: the expert's motion exactly.
    gain_std: float = 0.0
    #: Hand back as soon as the danger of a risk take-over is past (the prong back in the hole, the object held
    #: and carried again, the eraser back on the board) instead of after ``takeover_steps`` or the sub-goal.
    handback_when_safe: bool = False
    #: Control steps after a hand-back during which the operator does not take over again (lets the robot try).
    cooldown_steps: int = 0
    #: Take over when the policy commands a held object open away from its placement (a person keeping the
    #: teleop's grasp button down), so the correction lands on the decision that drops it (notebook §9.2).
    catch_release: bool = False
    #: A rescue that completes (issue 43): a take-over is not cut at ``takeover_steps`` but lasts to its sub-goal
    #: (or the episode's end), and on a pick-and-place the sub-goal from the reach is the object held and lifted
    #: (``PickPlaceExpert.LIFTED``), not the touch of the grasp: by default a rescue from the reach hands back at
    #: the touch (``tests/test_rescue.py``), leaving the policy the lift, and one from the carry ends at 20 steps.
    #: It overrides ``handback_when_safe``: the person-like operator with it carries a rescue to the sub-goal too.
    rescue_completes: bool = False

    #: HOST:PORT of an openpi-served policy whose actions the operator's take-overs execute, the scripted rule
    #: still deciding when (docs/INTEROP.md); None: the scripted expert's corrections.
    corrections_from: str | None = None

    def __post_init__(self) -> None:
        if self.max_takeovers is not None and self.max_takeovers < 0:
            raise ValueError(f"OperatorConfig.max_takeovers must be >= 0 (or None: no limit), got {self.max_takeovers}")
        if self.patience < 1 or self.takeover_steps < 1:
            raise ValueError("OperatorConfig.patience and takeover_steps must be >= 1, "
                             f"got {self.patience} and {self.takeover_steps}")
        if not 0 < self.speed <= 1:
            raise ValueError(f"OperatorConfig.speed must be in (0, 1] (a fraction of the expert's), got {self.speed}")
        if min(self.noise, self.min_progress, self.risk_height, self.gain_std) < 0 \
                or min(self.reaction_steps, self.cooldown_steps) < 0:
            raise ValueError("OperatorConfig.noise, min_progress, risk_height, gain_std, reaction_steps and "
                             "cooldown_steps must be >= 0")
        if not 0 < self.attention <= 1:
            raise ValueError(f"OperatorConfig.attention must be in (0, 1] (a probability), got {self.attention}")


#: Named operators (``rapolicy train --operator NAME``); docs/OPERATOR.md gives the sources of the person's numbers.
OPERATOR_PRESETS: dict[str, OperatorConfig] = {
    # The scripted expert, instant and flawless: the best case for behaviour cloning.
    "perfect": OperatorConfig(),
    # A person at a teleop device: 0.4 s to react at 10 Hz, watching 85% of decisions, 0.6 of the expert's
    # speed with a 20% gain error and noise, handing back once safe, at most 3 take-overs an episode.
    "person": OperatorConfig(reaction_steps=4, attention=0.85, speed=0.6, gain_std=0.2, noise=0.05,
                             handback_when_safe=True, cooldown_steps=10, max_takeovers=3),
    # A tired or untrained person: slower to react and to move, less attentive, less precise.
    "poor": OperatorConfig(reaction_steps=8, attention=0.6, speed=0.4, gain_std=0.35, noise=0.1,
                           handback_when_safe=True, cooldown_steps=20, max_takeovers=2),
}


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
        self.expert.catch_release = self.config.catch_release
        self.expert.lift_subgoal = self.config.rescue_completes
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        # The person's own randomness (attention, gain), apart from the expert's noise stream.
        self.rng = np.random.default_rng(None if seed is None else [seed, 7])
        self.memory: dict = {}
        self.active = 0          # control steps left in the current take-over
        self.stage = 0           # integer part of the progress when it took over
        self.best = -math.inf
        self.stale = 0
        self.takeovers = 0
        self.reasons: list[str] = []
        #: Risks seen and left alone because the danger was gone when the operator would have acted.
        self.let_pass = 0
        self.watching = True
        self.pending: tuple[int, str] | None = None   # (steps until acting, why) while reacting
        self.unseen = ""         # a risk that appeared while the operator was not watching
        self.cooldown = 0
        self.why = ""
        self.gain = 1.0
        self.steps = 0           # control steps the operator has seen this episode
        self.checked_at = None   # self.steps at the last progress check

    def _may_take_over(self) -> bool:
        limit = self.config.max_takeovers
        return self.config.enabled and (limit is None or self.takeovers < limit) and not self.cooldown

    def begin_decision(self) -> None:
        if not self.config.enabled:
            return
        self.watching = self.config.attention >= 1 or self.rng.random() < self.config.attention
        if not self._may_take_over() or self.active:
            return
        if self.watching and self.unseen and self.pending is None:
            if self.expert.danger_persists(self.unseen):
                self.pending = (self.config.reaction_steps, self.unseen)
            self.unseen = ""
        # Progress is judged once per task chunk (H steps), not per decision: a decision every step would
        # otherwise run out of patience in 4 steps instead of 4 H.
        if self.checked_at is not None and self.steps - self.checked_at < self.env.task.chunk_len:
            return
        self.checked_at = self.steps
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
        self.steps += 1
        if not self.active:
            self.memory["proposed_gripper"] = float(proposed[-1])  # what the robot is about to do (catch_release)
            self._watch()
        if not self.active:
            return proposed, False
        return self._correct(), True

    def _watch(self) -> None:
        """One control step of the robot acting: see risks, react to them after the reaction time."""
        self.cooldown = max(0, self.cooldown - 1)
        if self.config.watch_risk:
            why = self.expert.risk(self.memory)  # called every step: the rule keeps memory of the last one
            if why and self.pending is None and self._may_take_over():
                if self.watching:
                    self.pending = (self.config.reaction_steps, why)
                else:
                    self.unseen = why
        if self.pending is None:
            return
        left, why = self.pending
        if left > 0:
            self.pending = (left - 1, why)
            return
        self.pending = None
        if not self._may_take_over():
            return
        if self.expert.danger_persists(why):
            self._take_over(why, self.expert.observed_progress())
        else:
            self.let_pass += 1

    def _correct(self) -> np.ndarray:
        action = self.expert.act()
        scale = self.config.speed * self.gain
        if scale != 1.0:
            action = np.concatenate([np.clip(action[:-1] * scale, -1, 1), action[-1:]]).astype(action.dtype)
        if not self.config.rescue_completes:  # a rescue that completes ends only at its sub-goal
            self.active -= 1
        progress = self.expert.observed_progress()
        if self.config.handback_on_subgoal and math.floor(progress) > self.stage:
            self.active = 0
        # Never for "no progress"; a rescue that completes is not handed back before its sub-goal either.
        if self.config.handback_when_safe and not self.config.rescue_completes and self.expert.settled(self.why):
            self.active = 0
        if not self.active:
            self.best, self.stale = progress, 0
            self.memory.clear()
            self.cooldown = self.config.cooldown_steps
        return action

    def _take_over(self, why: str, progress: float) -> None:
        self.expert.resync()
        self.active = self.config.takeover_steps
        self.stage = math.floor(progress)
        self.takeovers += 1
        self.reasons.append(why)
        self.why = why
        self.pending, self.unseen = None, ""
        if self.config.gain_std > 0:
            self.gain = float(np.clip(1.0 + self.rng.normal(0.0, self.config.gain_std), 0.3, 1.7))
