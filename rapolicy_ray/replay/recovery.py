"""Rebuilding a ReplayBuffer from its folder: the sealed shards and unsealed episode files, after a crash or for a
resumed run. A file that cannot be read is named, moved to ``damaged/`` beside them (kept, never deleted) and
listed in the buffer's ``damaged``; every other episode loads, and shard numbers go on after every shard ever
written. Part of ReplayBuffer (its ``recover``), kept in its own file for size: it fills the buffer's own index."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa

from .schema import Dims, dims_of, from_table

log = logging.getLogger(__name__)

#: The replay folder's subfolder where a recovery sets aside the files it cannot read (kept, never deleted).
DAMAGED = "damaged"


def _set_aside(f: Path, where: Path, error: Exception) -> dict:
    """Move an unreadable replay file into ``where`` (an open episode's name keeps its folder); say so."""
    where.mkdir(exist_ok=True)
    dest = where / (f.name if f.parent.name != "open" else f"open_{f.name}")
    f.replace(dest)
    log.warning("replay: skipping unreadable %s (%s); set aside as %s", f, error, dest)
    return {"file": str(f), "set_aside": str(dest), "error": str(error)}


def recover(cls, directory, dims: Dims | None = None, mirror=None, **kwargs):
    """A ``cls`` (ReplayBuffer) rebuilt from the shards and unsealed episodes in ``directory``.

    A shard or episode file that fails to read is set aside and named in a warning; the rest loads. ``mirror``: the
    store's shards the folder lacks are fetched first.
    """
    d = Path(directory)
    if mirror is not None:
        fetched = mirror.pull_missing(d, "shard_")
        if fetched:
            log.warning("replay: %d sealed shards fetched from the run root's store into %s", fetched, d)
    files = sorted(d.glob("shard_*.arrow")) + sorted((d / "open").glob("episode_*.arrow"))
    # Shard numbers go on after every shard ever written, a damaged one set aside included (never reused).
    numbers = [int(p.stem.rsplit("_", 1)[1]) for p in [*files, *(d / DAMAGED).glob("shard_*.arrow")]
               if p.name.startswith("shard_") and p.stem.rsplit("_", 1)[1].isdigit()]
    tables, damaged = [], []
    for f in files:
        try:
            with pa.memory_map(str(f)) as src:
                t = pa.ipc.open_file(src).read_all()
            file_dims = dims_of(t.schema)
            if dims is not None and file_dims != dims:
                raise ValueError(f"shape {file_dims} differs from the run's {dims}")
            dims = file_dims
            tables.append((f, t))
        except (pa.ArrowInvalid, ValueError, KeyError, OSError) as e:
            damaged.append(_set_aside(f, d / DAMAGED, e))
    if dims is None:
        raise FileNotFoundError(f"no readable replay shards or episodes in {d}"
                                + (f" ({len(damaged)} damaged, set aside in {d / DAMAGED})" if damaged else ""))
    buf = cls(dims, d, mirror=mirror, _recovering=True, **kwargs)
    buf._shards = max(numbers, default=-1) + 1
    buf.damaged = damaged
    stale = []
    for f, t in tables:
        cols = from_table(t, dims)
        for eid in np.unique(cols["episode_id"]):
            if int(eid) in buf._episodes:
                # Sealed into a shard before its episode file went (a stop between the two, or a store that
                # refused the shard): the shard holds it once.
                if f.parent.name == "open":
                    stale.append(f)
                continue
            sel = cols["episode_id"] == eid
            buf._index({k: v[sel] for k, v in cols.items()})
            if f.parent.name == "open":
                buf._unsealed.append(int(eid))
    if mirror is not None:  # shards the store refused before the stop go now, before their episode files
        for name in sorted(set(p.name for p in d.glob("shard_*.arrow")) - set(mirror.names("shard_"))):
            mirror.put(d / name)
    for f in stale:
        f.unlink(missing_ok=True)
    buf.episodes_read = len(buf._episodes)  # before eviction: what the files held
    buf._evict()
    return buf

