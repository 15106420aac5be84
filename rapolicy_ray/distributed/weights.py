"""The two ends of the weight path: the learner's ``Publisher`` and the rollout's ``WeightPoller``, around the
``WeightStore`` actor (services.py) that names the newest version.

One copy per version: the learner ``ray.put``s its state into its own node's
object store and hands the store the reference (``publish_ref``); readers
(the robots, the periodic evaluation) pull it from the learner's node. An
object owned by a train worker dies with its worker group (and
``ray.put(_owner=...)`` is gone since Ray 2.56), so the run's last version is
published again by value when the learner's loop ends (``flush``): the store
then owns it and the driver reads it after the workers have exited. A
restored learner's first version goes by value too (train_loop.py). The
learner waits, at each publication, only for the store to have taken the one
before it (a reference: no copy), so a group is blocked by its own ``ray.put``
alone, and at most two versions are held (the newest and the one a robot may
still be loading). benchmarks/weights.py measures it against session 34's
path (the state by value, copied by the store again, waited for).

The rollout asks the store asynchronously: the question asked at one decision
is answered by the next, so a robot never waits on a round trip (one decision
of latency); a newer version's copy to the robot's node goes on between
decisions too (``ray.wait(fetch_local=True)``), and the robot takes it at the
first decision after it has arrived. A version whose copy is lost (its
learner died before a restart published again) is skipped: the robot keeps
acting with the weights it has.
"""

from __future__ import annotations

import time

from ..core.wire import decode


class Publisher:
    """The learner's publications to a WeightStore actor: one ``ray.put`` each, the store handed the reference."""

    def __init__(self, store):
        self.store = store
        self._pending = None
        self._last = None  # (version, ref) of the newest publication

    def publish(self, version: int, state: dict) -> float:
        """Put ``state`` as ``version`` and name it in the store; returns the seconds the caller was blocked."""
        import ray

        t0 = time.perf_counter()
        if self._pending is not None:
            ray.get(self._pending)  # the store has taken the reference before (its failure surfaces here)
        ref = ray.put(state)  # the one copy, owned by this worker; the caller may change ``state`` from here on
        self._last = (int(version), ref)
        self._pending = self.store.publish_ref.remote(int(version), [ref])
        return time.perf_counter() - t0

    def flush(self, state: dict | None = None) -> None:
        """The newest version again, by value, so that the store owns it when this worker exits (a run's end: the
        driver reads the final weights after the worker group is gone): as ``state`` (the same weights, in float32
        where they were sent rounded), or as published."""
        import ray

        if self._pending is not None:
            ray.get(self._pending)
            self._pending = None
        if self._last is not None:
            version, ref = self._last
            ray.get(self.store.publish.remote(version, ray.get(ref) if state is None else state))


class WeightPoller:
    """The rollout's view of a WeightStore: ``__call__(current)`` is a ``WeightSource`` (rollout.worker)."""

    def __init__(self, store):
        self.store = store
        self._pending = None   # the question to the store in flight
        self._incoming = None  # (version, ref, published_at) of a newer version still on its way to this node
        #: Seconds from each fetched version's publication to its arrival here, and the seconds spent asking.
        self.latencies: list[float] = []
        self.idle_s = 0.0
        #: (version, published_at) of each publication whose copy was lost before it arrived (skipped; a restarted
        #: learner's publications are others, even under the same version number).
        self.lost: set[tuple[int, float]] = set()

    def __call__(self, current: int):
        """(version, state) once a version newer than ``current`` is in this node's object store; never waits for
        the store's answer or for the copy between nodes (both go on between decisions)."""
        import ray

        t0 = time.perf_counter()
        out = None
        if self._pending is not None and ray.wait([self._pending], timeout=0)[0]:
            got, self._pending = ray.get(self._pending), None
            if got is not None and got[0] > current and (got[0], got[2]) not in self.lost \
                    and (self._incoming is None or got[0] > self._incoming[0]):
                self._incoming = (got[0], got[1][0], got[2])
        if self._incoming is not None:
            version, ref, published_at = self._incoming
            # fetch_local starts (or goes on with) the copy to this node; ready once it is here.
            if ray.wait([ref], timeout=0, fetch_local=True)[0]:
                self._incoming = None
                try:
                    out = version, decode(ray.get(ref))  # float32: a zero-copy view of this node's copy
                    self.latencies.append(time.time() - published_at)
                except ray.exceptions.RayError:  # lost with its learner: keep the weights in use
                    self.lost.add((version, published_at))
        if self._pending is None:
            newest = max(current, out[0] if out else 0, self._incoming[0] if self._incoming else 0)
            self._pending = self.store.latest.remote(newest)
        self.idle_s += time.perf_counter() - t0
        return out
