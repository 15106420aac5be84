"""Whether each robot still answers: one whose node left the cluster is reported, waited for while Ray restarts its
actor where the placement allows (``max_restarts``: a node that offers the resources it asks for), and given up on
after ``TrainConfig.robot_lost_after_s``; the run then ends as a budget ends (the learner stops at its group, every
recorded episode stays in the replay, the clocks are written for a resume) and says why in one line.

The question is the actor's ``node_id`` (remote.py's ``Located``): its second thread answers within milliseconds
while the first runs an episode, and a call to an actor that Ray is restarting waits for the restart, so an
unanswered question is a robot that is not there.
"""

from __future__ import annotations

import time

#: Seconds a question to a robot that answered before may go unanswered before the run says it is gone.
REPORT_AFTER_S = 5.0
#: The same for a robot that has not answered yet (its first start loads the policy, the sim and the operator).
FIRST_START_S = 60.0
#: Seconds a robot that never answered is waited for before the run ends (``robot_lost_after_s`` is for a robot
#: that was there: a first start on a busy node takes longer, and the cluster check has already seen its resources).
FIRST_START_GIVE_UP_S = 600.0


class RobotLost(ConnectionError):
    """A robot did not come back in time (a ConnectionError: the command line says it in one line)."""


class RobotWatch:
    """Asks every robot where it is, at most one question in flight each; ``poll`` reports and raises RobotLost."""

    def __init__(self, robots: list, wants: dict, give_up_s: float | None, resume_hint: str, log=print,
                 clock=time.monotonic):
        self.robots, self.wants, self.give_up_s, self.hint = robots, wants, give_up_s, resume_hint
        self.log, self.clock = log, clock
        self.asked: dict[int, tuple] = {}  # robot -> (question in flight, when asked)
        self.node: dict[int, str] = {}  # robot -> the node it last answered from
        self.missing: set[int] = set()  # robots reported gone, not back yet

    def poll(self) -> None:
        import ray

        now = self.clock()
        for r, actor in enumerate(self.robots):
            if r not in self.asked:
                self.asked[r] = (actor.node_id.remote(), now)
                continue
            ref, asked_at = self.asked[r]
            if ray.wait([ref], timeout=0)[0]:
                del self.asked[r]
                self._answered(r, ref, now - asked_at)
                continue
            self._unanswered(r, now - asked_at)

    def _answered(self, r: int, ref, waited: float) -> None:
        import ray

        try:
            node = ray.get(ref)
        except ray.exceptions.RayActorError as e:  # its restarts are spent: it will not come back
            raise RobotLost(f"robot {r} is gone for good ({type(e).__name__}: its restarts, rollout_max_restarts, "
                            f"are spent); the run stopped with its records kept: {self.hint}") from None
        if r in self.missing:
            self.missing.discard(r)
            self.log(f"robot {r} is back on node {node[:8]} after {waited:.0f} s (its actor restarted there; the "
                     "unfinished episode is dropped, the next one has a fresh seed)" if r in self.node else
                     f"robot {r} started on node {node[:8]} after {waited:.0f} s")
        self.node[r] = node

    def _unanswered(self, r: int, waited: float) -> None:
        seen = r in self.node
        report_after, give_up = (REPORT_AFTER_S, self.give_up_s) if seen else (
            FIRST_START_S, None if self.give_up_s is None else max(self.give_up_s, FIRST_START_GIVE_UP_S))
        limit = f"{give_up:g} s ({'robot_lost_after_s' if seen else 'a first start'})" if give_up else "for ever"
        wants = self.wants or "nothing named"
        if waited > report_after and r not in self.missing:
            self.missing.add(r)
            why = (f"(on node {self.node[r][:8]}) has not answered for {waited:.0f} s: its node left the cluster or"
                   if seen else f"has not started after {waited:.0f} s: slow to load, or")
            self.log(f"robot {r} {why} no node offers what it asks for ({wants}); the learner waits on the robot "
                     f"clock; waiting {limit} for a node with those resources")
        if give_up is not None and waited > give_up:
            raise RobotLost(f"robot {r} has not answered for {waited:.0f} s, past {limit}: no node offers what it "
                            f"asks for ({wants}); the run stopped with its records kept: start a node with those "
                            f"resources, then {self.hint}")

    def lost(self) -> list[int]:
        """The robots reported gone and not back (the driver ends them before it waits for the robots' loops)."""
        return sorted(self.missing)
