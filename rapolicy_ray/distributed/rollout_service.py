"""``RolloutService``: a RolloutWorker in a loop, pushing episodes to replay; ``launch`` makes it a Ray actor.

An episode whose operator or env raises is dropped, logged and counted; the
robot's time is paced against the learner's groups (SPEC §8).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import asdict

import numpy as np

from ..core.clock import DONE, WAIT
from ..rollout.worker import BudgetSpent
from .services import ServiceNames
from .weights import WeightPoller

log = logging.getLogger(__name__)


class RolloutService:
    """Runs episodes until told to stop; episode k of robot r resets with seed + 1000 * r + k.

    k is claimed from the Coordinator's ledger before each episode, so an
    actor Ray restarts after a crash carries on with fresh seeds, and a
    resumed run starts after the last recorded one. The robot, the policy and
    the operator come from the run's ``config.builder.Builder`` (a user's env,
    VLA and teleop device through its factories).
    """

    def __init__(self, builder, task: str, policy_dir: str, rollout_config, services: ServiceNames, seed: int = 0,
                 run_dir: str | None = None):
        import ray

        from ..rollout.worker import RolloutWorker

        self.policy = builder.policy(policy_dir, task=task)
        self.env = builder.env(task, self.policy)
        self.operator = builder.operator(self.env, seed)
        self.replay, self.store, self.coordinator = services.handles()
        self.robot_id = rollout_config.robot_id
        self.seed = seed + 1000 * self.robot_id
        self.weights = WeightPoller(self.store)
        self.worker = RolloutWorker(self.env, self.policy, self.operator, rollout_config, weights=self.weights,
                                    seed=self.seed, pace=self._pace,
                                    recorder=builder.recorder(self.env, run_dir, self.robot_id))
        self._idle = 0.0  # waiting on the replay (the weights' own: self.weights.idle_s)
        self._pace_wait = 0.0
        self.budget_spent = False
        self._stop = threading.Event()
        self.episodes = 0
        self.dropped = 0
        # After a crash Ray runs this constructor again: the ledger counts the restart and the lost episode.
        self.restarted = ray.get(self.coordinator.register_rollout.remote(self.robot_id))

    def _pace(self, seconds: float) -> bool:
        """The robot clock after a decision: wait while a group ahead of the learner; True once the budget is spent.

        The sim stands still while it waits, as a robot's time would not pass;
        the wait is the clock's, not the method's idle time (``time/robot_pace_wait_s``).
        """
        import ray

        state = ray.get(self.coordinator.advance_robot.remote(seconds))
        t0 = time.perf_counter()
        while state == WAIT and not self._stop.is_set():
            time.sleep(0.005)
            state = ray.get(self.coordinator.rollout_state.remote())
        if (waited := time.perf_counter() - t0) > 1e-3:
            self._pace_wait += waited
            self.coordinator.waited.remote("rollout", waited)
        self.budget_spent = self.budget_spent or state == DONE
        return self.budget_spent

    def run(self, max_episodes: int | None = None) -> int:
        """Episodes until stopped (or ``max_episodes`` by this actor); returns how many it started."""
        import ray

        pending = None
        while not self._stop.is_set() and (max_episodes is None or self.episodes < max_episodes):
            if self.budget_spent or ray.get(self.coordinator.rollout_state.remote()) == DONE:
                break
            k = ray.get(self.coordinator.claim_episode.remote(self.robot_id))
            if k is None:
                break
            self._idle, self._pace_wait, self.weights.idle_s, self.weights.latencies = 0.0, 0.0, 0.0, []
            self.episodes += 1
            try:
                ep, stats = self.worker.run_episode(self.seed + k)
            except BudgetSpent:  # the robot's time is up: the unfinished episode is not recorded
                self.coordinator.episode_cut.remote(self.robot_id, k)
                break
            except Exception as e:  # the operator or env raised: drop the episode, go on
                reason = f"{type(e).__name__}: {e}"
                log.error("rollout: robot %d episode %d (seed %d) dropped: %s", self.robot_id, k, self.seed + k, reason)
                self.coordinator.episode_failed.remote(self.robot_id, k, reason)
                self.dropped += 1
                continue
            t0 = time.perf_counter()
            if pending is not None:
                ray.get(pending)  # the previous episode is durable before we queue another
            pending = self.replay.add_episode.remote(ep)
            self._idle += time.perf_counter() - t0
            report = asdict(stats)
            lat = self.weights.latencies
            report.update(idle_s=self._idle + self.weights.idle_s, pace_wait_s=self._pace_wait,
                          sync_latency_s=float(np.mean(lat)) if lat else None,
                          robot_id=self.robot_id, time=time.time(), autonomous=stats.autonomous_success, episode=k)
            self.coordinator.push_rollout.remote(report)
        if pending is not None:
            ray.get(pending)
        return self.episodes

    def stop(self) -> None:
        self._stop.set()

    def version(self) -> int:
        return self.worker.version
