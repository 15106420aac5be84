"""The long-lived pieces of an online run as plain classes; ``launch`` wraps them as Ray actors.

* ``WeightStore``: names the newest published actor weights: the learner's own
  put by reference while the learner runs, a copy it owns by value for what
  must outlive the worker group (a ref put by a train worker dies with it,
  RESEARCH.md; weights.py).
* ``ReplayService``: the ReplayBuffer behind a small call surface.
* ``Coordinator``: stop flag, the metric queues the driver drains and logs,
  and the ledger of episodes claimed, dropped and of rollout restarts.

``rollout_service.RolloutService`` is the fourth: a RolloutWorker in a loop.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import asdict, dataclass

import numpy as np

from ..core.clock import DONE, RobotClock
from ..replay.schema import Dims, Episode


class WeightStore:
    def __init__(self):
        self.version = 0
        self.refs: list = []
        self.published_at = 0.0

    def publish(self, version: int, state: dict[str, np.ndarray]) -> int:
        """By value: the store puts (and owns) the copy, which outlives the learner's workers (a run's last version,
        a restored learner's first)."""
        import ray

        return self.publish_ref(version, [ray.put(state)])

    def publish_ref(self, version: int, refs: list) -> int:
        """By reference: ``refs`` ([the ref], unresolved) points at a copy the learner put and owns; the store only
        hands it on (one copy per version: weights.Publisher)."""
        self.refs = list(refs)
        self.version, self.published_at = int(version), time.time()
        return self.version

    def latest(self, than: int):
        """(version, [ref], published_at) when newer than ``than``; the ref in a list is not resolved."""
        if self.version <= than or not self.refs:
            return None
        return self.version, self.refs, self.published_at

    def current_version(self) -> int:
        return self.version


def restarted_actor() -> bool:
    """True inside a Ray actor that Ray has restarted after a crash (False outside Ray)."""
    try:
        import ray

        return ray.is_initialized() and bool(ray.get_runtime_context().was_current_actor_reconstructed)
    except (ImportError, RuntimeError, AttributeError):
        return False


class ReplayService:
    def __init__(self, builder, dims: Dims, directory, recover: bool = False, mirror=None,
                 coordinator: str | None = None):
        """The run's replay, as ``builder`` (config.Builder) makes every run's: rebuilt from its shards when
        ``recover`` or when Ray has restarted this actor after a crash (what it held is on disk). ``mirror``: the
        run root's replay folder on an object store (sealed shards written through, fetched back: a restart on
        another node). ``coordinator``: the Coordinator's name, told of a restart (the driver's log says it)."""
        restarted = restarted_actor()
        self.buffer = builder.replay(dims, directory, recover=recover or restarted, mirror=mirror)
        if restarted:
            # A learner's sample in flight when the old actor died is retried here, after the begin_group that
            # froze its set went with the old one: the recovered episodes are that set.
            self.buffer.begin_group()
            if coordinator is not None:
                import ray

                where = ray.get_runtime_context().get_node_id()[:8]
                ray.get_actor(coordinator).report.remote(
                    f"replay restarted on node {where}: {self.buffer.episodes} episodes rebuilt from its shards"
                    + (" (the sealed ones fetched from the run root's store where this node lacked them)"
                       if mirror is not None else ""))

    def add_episode(self, ep: Episode) -> int:
        return self.buffer.add_episode(ep)

    def recovery(self) -> dict:
        """What rebuilding from the shards found: the damaged files set aside, the episodes read."""
        return {"damaged": list(self.buffer.damaged), "episodes_read": self.buffer.episodes_read}

    def seal(self) -> None:
        self.buffer.seal()

    def begin_group(self) -> dict:
        return asdict(self.buffer.begin_group())

    def sample(self, n_batches: int, batch_size: int, demo_shares=None) -> dict[str, np.ndarray]:
        return self.buffer.sample(n_batches, batch_size, demo_shares)

    def online_size(self) -> int:
        """Cheap: the learner polls it while waiting for data (``sizes`` walks the demo buffer)."""
        return self.buffer.online_size

    def fastest_episodes(self) -> list[int]:
        """The demo buffer's fastest successful episodes (ids), fastest first."""
        return self.buffer.fastest_episodes()

    def sizes(self) -> dict[str, int]:
        return {"online": self.buffer.online_size, "demo": self.buffer.demo_size,
                "episodes": self.buffer.episodes}

    def last_seeds(self) -> dict[int, int]:
        """The highest reset seed recorded per robot: a resumed run's rollout starts after it."""
        out: dict[int, int] = {}
        for e in self.buffer.episode_starts().values():
            out[e["robot_id"]] = max(e["seed"], out.get(e["robot_id"], e["seed"]))
        return out


class Coordinator:
    """Stop flag, metric queues and the rollout's episode ledger; every method is cheap and never blocks.

    Rollout claims each episode's index here before running it, so the
    ledger knows which episode a robot was in when its actor died: a
    restarted actor is registered again, that unfinished episode is counted
    as dropped, and the restarted actor's next claim is a fresh index (its
    reset seed was never used, so no recorded seed is reused).
    """

    def __init__(self, first_episodes: dict[int, int] | None = None, clock: RobotClock | None = None):
        self.stopped = False
        #: The robot clock (SPEC §8): paced, or free running with only its budget.
        self.clock = clock or RobotClock(None, batch_rows=1)
        self.learner: list[dict] = []
        self.rollout: list[dict] = []
        self.events: list[str] = []
        self.started = time.time()
        self.next_episode: dict[int, int] = dict(first_episodes or {})  # robot -> next episode index
        self.running: dict[int, int | None] = {}                        # robot -> the episode in progress
        self.counts = {"dropped_episodes": 0, "failed_episodes": 0, "rollout_restarts": 0}

    def stop(self) -> None:
        self.stopped = True

    def should_stop(self) -> bool:
        return self.stopped

    def register_rollout(self, robot_id: int) -> bool:
        """A rollout actor of ``robot_id`` (re)starts; True when it is a restart."""
        restart = robot_id in self.running
        if restart:
            self.counts["rollout_restarts"] += 1
            lost = self.running[robot_id]
            if lost is not None:
                self.counts["dropped_episodes"] += 1
            self.events.append(f"rollout: robot {robot_id} restarted"
                               + (f"; its unfinished episode {lost} was dropped" if lost is not None else ""))
        self.running[robot_id] = None
        return restart

    def claim_episode(self, robot_id: int) -> int | None:
        """The index of the next episode ``robot_id`` runs, or None once the run is stopping."""
        if self.stopped:
            return None
        k = self.next_episode.get(robot_id, 0)
        self.next_episode[robot_id] = k + 1
        self.running[robot_id] = k
        return k

    def episode_cut(self, robot_id: int, episode: int) -> None:
        """The robot-time budget ended ``episode`` before it finished: not recorded, not a fault."""
        self.running[robot_id] = None
        self.counts["cut_episodes"] = self.counts.get("cut_episodes", 0) + 1

    def episode_failed(self, robot_id: int, episode: int, reason: str) -> None:
        """The operator or env raised inside the episode: it is dropped, and logged by the driver."""
        self.counts["dropped_episodes"] += 1
        self.counts["failed_episodes"] += 1
        self.running[robot_id] = None
        self.events.append(f"rollout: robot {robot_id} episode {episode} dropped: {reason}")

    def push_learner(self, metrics: dict) -> None:
        self.learner.append(metrics)

    def push_rollout(self, stats: dict) -> None:
        self.running[int(stats["robot_id"])] = None
        self.clock.episode_finished(int(stats.get("decisions", 0)))
        self.rollout.append(stats)

    # -- the robot clock (rapolicy_ray.core.clock) ---------------------------------------
    def advance_robot(self, seconds: float) -> str:
        """A decision executed ``seconds`` of robot time; returns whether rollout may go on."""
        self.clock.advance(seconds)
        return self.rollout_state()

    def rollout_state(self) -> str:
        # Stopped (another budget, an error, the driver): a robot waiting for the learner must not wait on.
        return DONE if self.stopped else self.clock.rollout_state()

    def learner_state(self, groups: int) -> str:
        return DONE if self.stopped else self.clock.learner_state(groups)

    def resync_learner(self, groups: int) -> None:
        self.clock.resync(groups)

    def waited(self, side: str, seconds: float) -> None:
        self.clock.waited(side, seconds)

    def clock_snapshot(self) -> dict:
        return self.clock.snapshot()

    def drain(self) -> tuple[list[dict], list[dict]]:
        out = (self.learner, self.rollout)
        self.learner, self.rollout = [], []
        return out

    def report(self, text: str) -> None:
        """A line for the driver's log from another service (a restarted replay)."""
        self.events.append(text)

    def drain_events(self) -> tuple[list[str], dict[str, int]]:
        """Messages for the driver's log since the last call, and the counters so far."""
        out, self.events = self.events, []
        return out, dict(self.counts)


@dataclass(frozen=True)
class ServiceNames:
    """The Ray names of one run's replay, weight store and coordinator.

    A rollout actor gets these names, not the actors' handles: Ray keeps a
    constructor argument that holds a handle in its object store, where a
    restart after a crash cannot count on finding it (ray-project/ray#53727);
    a name is looked up again by every restart."""

    replay: str
    store: str
    coordinator: str

    @classmethod
    def for_new_run(cls) -> "ServiceNames":
        tag = uuid.uuid4().hex[:12]  # unique per run: two runs in one cluster never share a name
        return cls(f"rapolicy-{tag}-replay", f"rapolicy-{tag}-store", f"rapolicy-{tag}-coordinator")

    def handles(self):
        """(replay, store, coordinator), looked up by name."""
        import ray

        return ray.get_actor(self.replay), ray.get_actor(self.store), ray.get_actor(self.coordinator)
