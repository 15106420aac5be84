"""The paced robot clock (SPEC §8): update groups per robot second fixed, whatever the machine's speed.

On a robot, robot time passes at the control rate whatever the learner does;
in simulation the sim runs many times faster than a robot and the learner as
fast as the cores allow, so the update-to-data ratio would be the machine's.
``RobotClock`` holds both sides to ``seconds_per_group`` robot seconds per
update group, enforced both ways:

* rollout may start a decision while its robot time is less than one group
  ahead of the groups done: ``robot_s < origin + (groups + 1) * per_group``;
* the learner may start group ``g + 1`` once the robot time has reached it:
  ``robot_s >= origin + g * per_group``.

``origin`` is the robot time at which the replay first holds a batch (SPEC §4:
learning starts there): before it the learner has nothing to learn from and
the robot runs unpaced, as a real robot would. A robot-time budget ends both
sides: rollout at ``limit_s``, the learner once its groups cover it, so a run
does ``ceil((limit_s - origin) / per_group)`` groups on any machine.
``seconds_per_group`` None is free running (no waits; the budget alone applies).
Plain Python, no Ray: the Coordinator actor holds one.
"""

from __future__ import annotations

import math

#: What a pacing call answers.
GO, WAIT, DONE = "go", "wait", "done"


class RobotClock:
    def __init__(self, seconds_per_group: float | None, batch_rows: int, limit_s: float | None = None,
                 robot_s: float = 0.0, rows: int = 0):
        if seconds_per_group is not None and not seconds_per_group > 0:
            raise ValueError(f"robot_seconds_per_group must be > 0 (or None: free running), got {seconds_per_group}")
        self.per_group, self.batch_rows, self.limit_s = seconds_per_group, batch_rows, limit_s
        #: Robot seconds executed, every robot together (decisions, not only finished episodes).
        self.robot_s = float(robot_s)
        #: Transitions of finished episodes (what the replay holds).
        self.rows = int(rows)
        #: Robot seconds at which learning could start (None: not yet).
        self.origin: float | None = float(robot_s) if rows >= batch_rows else None
        #: Update groups done.
        self.groups = 0
        #: Wall seconds each side was held back (logged; not the method's idle time).
        self.waits = {"rollout": 0.0, "learner": 0.0}

    @property
    def paced(self) -> bool:
        return self.per_group is not None

    def over_budget(self) -> bool:
        return self.limit_s is not None and self.robot_s >= self.limit_s

    # -- rollout ------------------------------------------------------------------
    def advance(self, seconds: float) -> None:
        """A decision executed ``seconds`` of robot time (summed over robots)."""
        self.robot_s += float(seconds)

    def episode_finished(self, rows: int) -> None:
        """An episode of ``rows`` transitions reached the replay; learning may start once a batch is there."""
        self.rows += int(rows)
        if self.origin is None and self.rows >= self.batch_rows:
            self.origin = self.robot_s

    def rollout_state(self) -> str:
        """GO: start the next decision; WAIT: the robot is a group ahead; DONE: the budget is spent."""
        if self.over_budget():
            return DONE
        if not self.paced or self.origin is None:
            return GO
        return GO if self.robot_s < self.origin + (self.groups + 1) * self.per_group else WAIT

    # -- learner ------------------------------------------------------------------
    def resync(self, groups: int) -> None:
        """The learner starts with ``groups`` done (restored from a checkpoint): carry on in step from here."""
        self.groups = int(groups)
        if groups and self.paced and self.origin is not None:
            self.origin = self.robot_s - groups * self.per_group

    def learner_state(self, groups: int) -> str:
        """GO: run group ``groups + 1``; WAIT: the robot time has not reached it; DONE: the budget is covered."""
        self.groups = int(groups)
        if self.limit_s is not None:
            if self.paced and self.origin is not None:
                if self.origin + groups * self.per_group >= self.limit_s:
                    return DONE
            elif self.over_budget():
                return DONE
        if not self.paced:
            return GO
        if self.origin is None:
            return WAIT
        return GO if self.robot_s >= self.origin + groups * self.per_group else WAIT

    def expected_groups(self) -> int | None:
        """Groups a paced run with a budget does once learning has started (None: unknown yet)."""
        if not self.paced or self.limit_s is None or self.origin is None:
            return None
        return max(0, math.ceil((self.limit_s - self.origin) / self.per_group))

    def waited(self, side: str, seconds: float) -> None:
        self.waits[side] += float(seconds)

    def snapshot(self) -> dict:
        return {"robot_s": self.robot_s, "groups": self.groups, "origin_s": self.origin,
                "rollout_wait_s": self.waits["rollout"], "learner_wait_s": self.waits["learner"]}


def simulated_wall_s(mode: str, robot_s: float, groups: int, seconds_per_group: float | None,
                     origin_s: float = 0.0) -> float | None:
    """Wall time on the robot clock (issue 16): a robot at its control rate, each update group
    ``seconds_per_group`` long.

    Concurrent: learning overlaps the robot, so the wall is the robot time (or the end of the last group, should the
    learner finish after the robot: ``origin_s + groups * seconds_per_group``). Sequential: the robot stands still
    while each round trains, so the wall is the robot time plus every group's seconds. None when free running (no
    group length to count).
    """
    if seconds_per_group is None:
        return None
    if mode == "sequential":
        return robot_s + groups * seconds_per_group
    return max(robot_s, origin_s + groups * seconds_per_group)


def robot_utilisation(robot_s: float, wall_s: float | None) -> float | None:
    """The share of the (simulated) wall time in which the robot acts."""
    return None if not wall_s else robot_s / wall_s
