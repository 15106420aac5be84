"""ReplayBuffer: the online buffer and the demo buffer over one durable column store.

* Online buffer: every transition of every finished episode.
* Demo buffer: every transition with an intervention, plus all transitions of
  the ``top_k`` (20) fastest successful episodes; a faster success evicts the
  slowest (SPEC §2).
* ``sample`` draws 50:50 online/demo (online only while the demo buffer is
  empty) from the sampling set frozen at ``begin_group``; episodes added during
  a group join at the next ``begin_group``.
* Durability: every finished episode is written (and fsynced) as its own Arrow
  IPC file before ``add_episode`` returns; once ``shard_rows`` rows have
  gathered they are sealed into one shard file and the episode files removed.
  ``ReplayBuffer.recover(dir)`` reads shards and unsealed episodes back and
  rebuilds both buffers exactly. With a ``mirror`` (a run root on an object
  store, rapolicy_ray.core.storage) each sealed shard is written through to the
  store before its episode files go, and ``recover`` first fetches the shards
  the local folder lacks (a fresh node): a lost disk costs only unsealed episodes.
* Rows cut at the operator's steps (``OPERATOR_ROWS_VERSION``, rollout.operator_rows) are in the demo buffer
  only, stored as an episode right after the one they were cut from.
* Optional ``capacity`` (rows): the oldest episodes are evicted first (FIFO).

Transitions live in contiguous numpy columns, so a batch is one fancy index
per column (Arrow ``take`` on chunked columns is 1000x slower, RESEARCH.md).
"""

from __future__ import annotations

import heapq
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from .columns import ColumnStore
from .schema import (OFFLINE_VERSION, OPERATOR_ROWS_VERSION, Dims, Episode, arrow_schema, episode_columns,
                     to_record_batch)
from .takeovers import takeover_marks

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GroupInfo:
    """The sampling set frozen by ``begin_group``."""

    online_size: int
    demo_size: int
    episodes: int


class ReplayBuffer:
    def __init__(self, dims: Dims, directory=None, *, shard_rows: int = 8192, capacity: int | None = None,
                 top_k: int = 20, seed: int = 0, mirror=None, fastest_autonomous: bool = False,
                 _recovering: bool = False):
        if capacity is not None and capacity <= 0:
            raise ValueError(f"replay capacity must be a positive number of transitions or None, got {capacity}")
        self.dims, self.shard_rows, self.capacity, self.top_k = dims, shard_rows, capacity, top_k
        #: Only episodes without a take-over race for the fastest set (``TrainConfig.fastest_autonomous``).
        self.fastest_autonomous = fastest_autonomous
        self.store = ColumnStore(dims)
        self.schema = arrow_schema(dims)
        self.rng = np.random.default_rng(seed)
        self.dir = Path(directory) if directory is not None else None
        self.mirror = mirror  # put(path): where sealed shards are written through (None: the local disk only)
        self._episodes: dict[int, tuple[int, int]] = {}   # episode id -> (first global row, rows)
        self._order: list[int] = []                       # episode ids, oldest first
        self._intervention_rows: list[np.ndarray] = []
        self._offline_rows: list[np.ndarray] = []         # offline demos: always in the demo buffer
        self._demo_only: list[np.ndarray] = []            # operator rows: in the demo buffer, never online
        self._fastest: list[tuple[int, int]] = []         # max-heap of (-length, -episode_id)
        self._next_id = 0
        self._unsealed: list[int] = []
        self._shards = 0
        self._frozen_online = (0, 0)
        self._frozen_online_rows: np.ndarray | None = None  # the frozen range less demo-only rows (None: all of it)
        self._frozen_demo = np.zeros(0, np.int64)
        self._frozen_episodes = 0
        #: What ``recover`` found: the files it could not read (moved aside) and the episodes it read.
        self.damaged: list[dict] = []
        self.episodes_read = 0
        if self.dir is not None:
            if not _recovering and (any(self.dir.glob("shard_*.arrow")) or any(self.dir.glob("open/episode_*"))):
                raise FileExistsError(f"{self.dir} already holds recorded replay; recover it "
                                      "(ReplayBuffer.recover / --resume) or use a new run directory")
            (self.dir / "open").mkdir(parents=True, exist_ok=True)

    # -- writing --------------------------------------------------------------
    def add_episode(self, ep: Episode) -> int:
        """Append a finished episode, and then its ``operator_rows`` as an episode of their own; both are durable on
        disk when this returns. Returns the episode's id."""
        if len(ep) == 0:
            raise ValueError("an episode needs at least one transition")
        ep.episode_id = self._next_id
        cols = episode_columns(ep, self.dims)
        if self.dir is not None:
            self._write(cols, self.dir / "open" / f"episode_{ep.episode_id:09d}.arrow")
            self._unsealed.append(ep.episode_id)
        self._index(cols)
        if self.dir is not None and sum(self._episodes[e][1] for e in self._unsealed) >= self.shard_rows:
            self._seal()
        self._evict()
        if ep.operator_rows is not None:
            self.add_episode(ep.operator_rows)
        return ep.episode_id

    def _index(self, cols: dict[str, np.ndarray]) -> None:
        eid = int(cols["episode_id"][0])
        start = self.store.append(cols)
        n = len(cols["chunk_return"])
        self._episodes[eid] = (start, n)
        self._order.append(eid)
        self._next_id = max(self._next_id, eid + 1)
        hits = np.flatnonzero(cols["intervened"].any(axis=1))
        if len(hits):
            self._intervention_rows.append(start + hits)
        version = int(cols["policy_version"][0])
        if version in (OFFLINE_VERSION, OPERATOR_ROWS_VERSION):
            # An offline demonstration (replay.offline) or an episode's operator rows: all of it in the demo buffer,
            # not in the fastest-20 race; operator rows never in the online buffer.
            self._offline_rows.append(np.arange(start, start + n))
            if version == OPERATOR_ROWS_VERSION:
                self._demo_only.append(np.arange(start, start + n))
        elif bool(cols["success"][0]) and not (self.fastest_autonomous and len(hits)):
            self._consider_fastest(eid, int(cols["length"][0]))

    def _consider_fastest(self, eid: int, length: int) -> None:
        if self.top_k == 0:  # no fastest-success rows (HIL-SERL's demo buffer: demos and interventions only)
            return
        # Ties keep the earlier episode: the heap's top is the slowest, newest.
        item = (-length, -eid)
        if len(self._fastest) < self.top_k:
            heapq.heappush(self._fastest, item)
        elif item > self._fastest[0]:
            heapq.heapreplace(self._fastest, item)

    def _write(self, cols: dict[str, np.ndarray], path: Path) -> None:
        tmp = path.with_suffix(".tmp")
        with pa.OSFile(str(tmp), "wb") as sink:
            with pa.ipc.new_file(sink, self.schema) as w:
                w.write_batch(to_record_batch(cols, self.schema))
            sink.flush()
            os.fsync(sink.fileno())
        os.replace(tmp, path)

    def seal(self) -> None:
        """Seal the unsealed episodes now (a run's end on an object store: every episode reaches the store)."""
        if self.dir is not None and self._unsealed:
            self._seal()

    def _seal(self) -> None:
        rows = np.concatenate([np.arange(s, s + n) for s, n in (self._episodes[e] for e in self._unsealed)])
        shard = self.dir / f"shard_{self._shards:06d}.arrow"
        self._write(self.store.take(rows), shard)
        if self.mirror is not None:  # on the store before the episode files go: a failed write keeps them
            self.mirror.put(shard)
        self._shards += 1
        for e in self._unsealed:
            (self.dir / "open" / f"episode_{e:09d}.arrow").unlink(missing_ok=True)
        self._unsealed = []

    def _evict(self) -> None:
        if self.capacity is None:
            return
        while self.store.n > self.capacity and len(self._order) > 1:
            eid = self._order.pop(0)
            start, n = self._episodes.pop(eid)
            self.store.evict_to(start + n)
        base = self.store.base
        self._intervention_rows = [r[r >= base] for r in self._intervention_rows if (r >= base).any()]
        self._offline_rows = [r[r >= base] for r in self._offline_rows if (r >= base).any()]
        self._demo_only = [r[r >= base] for r in self._demo_only if (r >= base).any()]
        self._fastest = [x for x in self._fastest if -x[1] in self._episodes]
        heapq.heapify(self._fastest)

    # -- the two buffers --------------------------------------------------------
    def fastest_episodes(self) -> list[int]:
        """Ids of the demo buffer's fastest successful episodes, fastest first."""
        return [-e for _, e in sorted(self._fastest, key=lambda x: (-x[0], -x[1]))]

    def demo_rows(self) -> np.ndarray:
        parts = list(self._intervention_rows) + list(self._offline_rows)
        parts += [np.arange(s, s + n) for s, n in (self._episodes[e] for e in self.fastest_episodes())]
        return np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)

    def as_of(self, version: int, fastest_autonomous: bool | None = None) -> "ReplayBuffer":
        """An in-memory buffer of the episodes every chunk of which a policy older than ``version`` chose, in their
        order: about the buffer (its demo rows, its fastest successes) when update group ``version`` began; its
        fastest set by this buffer's rule or by ``fastest_autonomous``'s."""
        rule = self.fastest_autonomous if fastest_autonomous is None else fastest_autonomous
        sub = ReplayBuffer(self.dims, top_k=self.top_k, fastest_autonomous=rule)
        kept = True  # offline demos come before every rollout episode; operator rows right after their episode's
        for e in self._order:
            s, n = self._episodes[e]
            cols = self.store.take(np.arange(s, s + n))
            newest = int(cols["policy_version"].max())
            kept = (kept or newest == OFFLINE_VERSION) if newest < 0 else newest < version
            if kept:
                sub._index(cols)
        return sub

    @property
    def online_size(self) -> int:
        """Rows in the online buffer (every row held but the operator rows)."""
        return self.store.n - sum(len(r) for r in self._demo_only)

    @property
    def episodes(self) -> int:
        """Episodes held (after eviction)."""
        return len(self._order)

    def episode_ids(self, unsealed: bool | None = None) -> set[int]:
        """Ids of the episodes held; ``unsealed`` True / False: only those not yet / already in a sealed shard."""
        ids = set(self._order)
        return ids if unsealed is None else ids & set(self._unsealed) if unsealed else ids - set(self._unsealed)

    def episode_starts(self, ids=None) -> dict[int, dict[str, int]]:
        """Per episode held (or of ``ids``): its reset seed and robot, read at its first row."""
        cols, base = self.store.cols, self.store.base
        return {e: {"seed": int(cols["seed"][s - base]), "robot_id": int(cols["robot_id"][s - base])}
                for e, (s, _) in self._episodes.items() if ids is None or e in ids}

    @property
    def demo_size(self) -> int:
        return len(self.demo_rows())

    def begin_group(self) -> GroupInfo:
        """Freeze the sampling set: what has arrived so far, and nothing that arrives later."""
        self._frozen_online = (self.store.base, self.store.end)
        self._frozen_online_rows = None if not self._demo_only else np.setdiff1d(
            np.arange(self.store.base, self.store.end), np.concatenate(self._demo_only), assume_unique=True)
        self._frozen_demo = self.demo_rows()
        self._frozen_episodes = len(self._order)
        return GroupInfo(self.online_size, len(self._frozen_demo), self._frozen_episodes)

    def sample(self, n_batches: int, batch_size: int,
               demo_shares: Sequence[float] | None = None) -> dict[str, np.ndarray]:
        """``n_batches`` batches of ``batch_size``: arrays shaped (n_batches, batch_size, ...).

        ``demo_shares`` (one per batch, default 0.5 each: RLPD's symmetric sampling, SPEC §3): the share of each
        batch drawn from the demo buffer, the rest from every online row; with no demo rows yet, all online."""
        lo, hi = self._frozen_online
        lo = max(lo, self.store.base)  # rows evicted since begin_group are gone
        if hi <= lo:
            raise RuntimeError("replay sampling set is empty: call begin_group() after add_episode()")
        shares = np.full(n_batches, 0.5) if demo_shares is None else np.asarray(demo_shares, float)
        if shares.shape != (n_batches,) or ((shares < 0) | (shares > 1)).any():
            raise ValueError(f"demo_shares must be {n_batches} values in [0, 1], got {demo_shares!r}")
        demo = self._frozen_demo[self._frozen_demo >= self.store.base]
        n_demo = (shares * batch_size).astype(int) if len(demo) else np.zeros(n_batches, int)
        n_online = n_batches * batch_size - n_demo.sum()
        if self._frozen_online_rows is None:
            online = self.rng.integers(lo, hi, n_online)
        else:
            held = self._frozen_online_rows[self._frozen_online_rows >= lo]
            online = held[self.rng.integers(0, len(held), n_online)]
        demo_rows = demo[self.rng.integers(0, len(demo), n_demo.sum())] if n_demo.sum() else online[:0]
        # Batch b: its online rows, then its demo rows (every batch holds exactly its share).
        parts, o, d = [], 0, 0
        for k in n_demo:
            parts += [online[o:o + batch_size - k], demo_rows[d:d + k]]
            o, d = o + batch_size - k, d + k
        rows = np.concatenate(parts)
        source = np.concatenate([np.repeat([False, True], [batch_size - k, k]) for k in n_demo])
        out = self.store.take(rows)
        out["is_demo"] = source
        cols = self.store.cols  # rows of an episode are contiguous: the take-over marks read the next rows
        marks = takeover_marks(cols["intervened"], cols["episode_id"], rows - self.store.base, self.store.n)
        decided = out["policy_version"] != OPERATOR_ROWS_VERSION  # an operator row is no decision: it summons no one
        out.update({k: v & decided for k, v in marks.items()})
        return {k: v.reshape(n_batches, batch_size, *v.shape[1:]) for k, v in out.items()}

    # -- recovery ---------------------------------------------------------------
    @classmethod
    def recover(cls, directory, dims: Dims | None = None, mirror=None, **kwargs) -> "ReplayBuffer":
        """Rebuild a buffer from the shards and unsealed episodes in ``directory`` (replay/recovery.py): a file
        that fails to read is set aside in ``directory/damaged`` and named (``damaged``); the rest loads."""
        from .recovery import recover

        return recover(cls, directory, dims, mirror, **kwargs)
