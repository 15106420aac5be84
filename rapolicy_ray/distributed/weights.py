"""The two ends of the weight path: the learner's ``Publisher`` and the rollout's ``WeightPoller``, around the
``WeightStore`` actor (services.py) that owns each published version in the object store.

Publishing is one ``store.publish.remote(version, state)``: Ray serialises the
state into the learner node's object store as the call is made (so the
learner may go on updating its parameters the moment it returns), and the
store ``ray.put``s it again, owned by the store, because an object owned by a
train worker dies with its worker group (and ``ray.put(_owner=...)`` is gone
since Ray 2.56). The learner does not wait for the store's copy: it waits,
at its next publication, only for the one before it, so at most one version
is in flight and the store holds one (two in memory at most, the one being
published and the one in use), and a group is blocked only by the
serialisation of its own state (benchmarks/weights.py measures both).

The rollout asks the store asynchronously: the question asked at one decision
is answered by the next, so a robot never waits on a round trip (one decision
of latency); a newer version's copy from the store's node to the robot's goes
on between decisions too (``ray.wait(fetch_local=True)``), and the robot takes
it at the first decision after it has arrived.
"""

from __future__ import annotations

import time


class Publisher:
    """The learner's publications to a WeightStore actor, one in flight at a time."""

    def __init__(self, store):
        self.store = store
        self._pending = None

    def publish(self, version: int, state: dict) -> float:
        """Send ``state`` as ``version``; returns the seconds the caller was blocked (the previous publication's end
        and this one's serialisation)."""
        import ray

        t0 = time.perf_counter()
        if self._pending is not None:
            ray.get(self._pending)  # its failure surfaces here, one group late
        self._pending = self.store.publish.remote(int(version), state)
        return time.perf_counter() - t0

    def flush(self) -> None:
        """Wait until the last publication is the store's (a run's end: the driver reads the final weights next)."""
        import ray

        if self._pending is not None:
            pending, self._pending = self._pending, None
            ray.get(pending)


class WeightPoller:
    """The rollout's view of a WeightStore: ``__call__(current)`` is a ``WeightSource`` (rollout.worker)."""

    def __init__(self, store):
        self.store = store
        self._pending = None   # the question to the store in flight
        self._incoming = None  # (version, ref, published_at) of a newer version still on its way to this node
        #: Seconds from each fetched version's publication to its arrival here, and the seconds spent asking.
        self.latencies: list[float] = []
        self.idle_s = 0.0

    def __call__(self, current: int):
        """(version, state) once a version newer than ``current`` is in this node's object store; never waits for
        the store's answer or for the copy between nodes (both go on between decisions)."""
        import ray

        t0 = time.perf_counter()
        out = None
        if self._pending is not None and ray.wait([self._pending], timeout=0)[0]:
            got, self._pending = ray.get(self._pending), None
            if got is not None and got[0] > current and (self._incoming is None or got[0] > self._incoming[0]):
                self._incoming = (got[0], got[1][0], got[2])
        if self._incoming is not None:
            version, ref, published_at = self._incoming
            # fetch_local starts (or goes on with) the copy to this node; ready once it is here.
            if ray.wait([ref], timeout=0, fetch_local=True)[0]:
                out, self._incoming = (version, ray.get(ref)), None  # a zero-copy view of this node's copy
                self.latencies.append(time.time() - published_at)
        if self._pending is None:
            newest = max(current, out[0] if out else 0, self._incoming[0] if self._incoming else 0)
            self._pending = self.store.latest.remote(newest)
        self.idle_s += time.perf_counter() - t0
        return out
