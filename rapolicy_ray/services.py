"""The long-lived pieces of an online run as plain classes; ``launch`` wraps them as Ray actors.

* ``WeightStore``: owns the published actor weights (by value: the learner's
  own ``ray.put`` refs die with its worker group, RESEARCH.md).
* ``ReplayService``: the ReplayBuffer behind a small call surface.
* ``Coordinator``: stop flag and the metric queues the driver drains and logs.
* ``RolloutService``: a RolloutWorker in a loop, pushing episodes to replay.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import asdict

import numpy as np

from .replay.buffer import ReplayBuffer
from .replay.schema import Dims, Episode

log = logging.getLogger(__name__)


class WeightStore:
    def __init__(self):
        self.version = 0
        self.refs: list = []
        self.published_at = 0.0

    def publish(self, version: int, state: dict[str, np.ndarray]) -> int:
        import ray

        self.refs = [ray.put(state)]
        self.version, self.published_at = int(version), time.time()
        return self.version

    def latest(self, than: int):
        """(version, [ref], published_at) when newer than ``than``; the ref in a list is not resolved."""
        if self.version <= than or not self.refs:
            return None
        return self.version, self.refs, self.published_at

    def current_version(self) -> int:
        return self.version


class ReplayService:
    def __init__(self, dims: Dims, directory, shard_rows: int, capacity: int | None, seed: int = 0,
                 recover: bool = False):
        if recover:
            self.buffer = ReplayBuffer.recover(directory, dims, shard_rows=shard_rows, capacity=capacity, seed=seed)
        else:
            self.buffer = ReplayBuffer(dims, directory, shard_rows=shard_rows, capacity=capacity, seed=seed)

    def add_episode(self, ep: Episode) -> int:
        return self.buffer.add_episode(ep)

    def begin_group(self) -> dict:
        return asdict(self.buffer.begin_group())

    def sample(self, n_batches: int, batch_size: int) -> dict[str, np.ndarray]:
        return self.buffer.sample(n_batches, batch_size)

    def online_size(self) -> int:
        """Cheap: the learner polls it while waiting for data (``sizes`` walks the demo buffer)."""
        return self.buffer.online_size

    def sizes(self) -> dict[str, int]:
        return {"online": self.buffer.online_size, "demo": self.buffer.demo_size,
                "episodes": len(self.buffer._order)}


class Coordinator:
    """Stop flag and metric queues; every method is cheap and never blocks."""

    def __init__(self):
        self.stopped = False
        self.learner: list[dict] = []
        self.rollout: list[dict] = []
        self.started = time.time()

    def stop(self) -> None:
        self.stopped = True

    def should_stop(self) -> bool:
        return self.stopped

    def push_learner(self, metrics: dict) -> None:
        self.learner.append(metrics)

    def push_rollout(self, stats: dict) -> None:
        self.rollout.append(stats)

    def drain(self) -> tuple[list[dict], list[dict]]:
        out = (self.learner, self.rollout)
        self.learner, self.rollout = [], []
        return out


class RolloutService:
    """Runs episodes until told to stop; episode k of robot r resets with seed + 1000 * r + k."""

    def __init__(self, task: str, policy_dir: str, operator_config, rollout_config, replay, store, coordinator,
                 seed: int = 0):
        from .envs import EnvConfig, make_env
        from .experts.operator import SimulatedOperator
        from .policy.policy import Policy
        from .rollout.worker import RolloutWorker

        self.policy = Policy.load(policy_dir, task=task)
        enc = self.policy.config.encoder
        self.env = make_env(task, EnvConfig(render=enc.kind != "state", image_size=enc.image_size))
        self.operator = SimulatedOperator(self.env, operator_config, seed=seed)
        self.replay, self.store, self.coordinator = replay, store, coordinator
        self.seed = seed + 1000 * rollout_config.robot_id
        self.worker = RolloutWorker(self.env, self.policy, self.operator, rollout_config, weights=self._weights,
                                    seed=self.seed)
        self._latencies: list[float] = []
        self._idle = 0.0
        self._pending = None
        self._stop = threading.Event()
        self.episodes = 0
        self.dropped = 0

    def _weights(self, current: int):
        """Asynchronous poll: the question asked at one decision is answered by the next,
        so the robot never waits on a round trip to the store (one decision of latency)."""
        import ray

        t0 = time.perf_counter()
        out = None
        if self._pending is not None and ray.wait([self._pending], timeout=0)[0]:
            got, self._pending = ray.get(self._pending), None
            if got is not None and got[0] > current:
                version, refs, published_at = got
                out = version, ray.get(refs[0])  # same-node object store: a zero-copy view
                self._latencies.append(time.time() - published_at)
        if self._pending is None:
            self._pending = self.store.latest.remote(out[0] if out else current)
        self._idle += time.perf_counter() - t0
        return out

    def run(self, max_episodes: int | None = None) -> int:
        import ray

        pending = None
        while not self._stop.is_set() and not ray.get(self.coordinator.should_stop.remote()):
            if max_episodes is not None and self.episodes >= max_episodes:
                break
            self._idle, self._latencies = 0.0, []
            try:
                ep, stats = self.worker.run_episode(self.seed + self.episodes)
            except Exception as e:  # the operator or env raised: drop the episode, go on
                log.error("rollout: episode %d dropped: %s", self.episodes, e)
                self.dropped += 1
                self.episodes += 1
                continue
            t0 = time.perf_counter()
            if pending is not None:
                ray.get(pending)  # the previous episode is durable before we queue another
            pending = self.replay.add_episode.remote(ep)
            self._idle += time.perf_counter() - t0
            report = asdict(stats)
            report.update(idle_s=self._idle, sync_latency_s=float(np.mean(self._latencies)) if self._latencies else None,
                          robot_id=self.worker.config.robot_id, time=time.time(), autonomous=stats.autonomous_success)
            self.coordinator.push_rollout.remote(report)
            self.episodes += 1
        if pending is not None:
            ray.get(pending)
        return self.episodes

    def stop(self) -> None:
        self._stop.set()

    def version(self) -> int:
        return self.worker.version
