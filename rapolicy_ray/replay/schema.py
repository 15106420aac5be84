"""The transition of SPEC §2, as numpy columns and as an Arrow schema.

One transition per executed action chunk:
``(s_t, a_t^b, R_t, d_t, s_{t+1}, z_t)`` plus ``episode_id, step,
policy_version, intervened (per-step mask), task_id, success, robot_id``.
``s`` is what the learner needs: the frozen encoder's features (float16) and
proprio. Chunks and latents are (H, A) float32, stored flattened with the
shape in the schema metadata.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import pyarrow as pa

SCHEMA_VERSION = 1
#: policy_version of transitions that no policy chose, offline demonstrations: the replay keeps them in both
#: buffers, outside the fastest-successes race.
OFFLINE_VERSION = -1
#: policy_version of the rows cut at a rollout episode's operator steps (rollout/operator_rows.py): the replay keeps
#: them in its demo buffer only, outside the fastest-successes race, with the episode they were cut from.
OPERATOR_ROWS_VERSION = -2


@dataclass
class Episode:
    """The transitions of one finished episode (T = decisions, F features, P proprio, H x A chunk).

    features, next_features (T, F) float16; proprio, next_proprio (T, P) float32;
    actions, latents (T, H, A) float32; chunk_return (T,) float32; done (T,) bool
    (terminated in the chunk, not truncated); intervened (T, H) bool;
    policy_version (T,) int64; step (T,) int32. Scalars per episode: episode_id,
    task_id, robot_id, success, length (control steps), seed.
    """

    features: np.ndarray
    proprio: np.ndarray
    actions: np.ndarray
    latents: np.ndarray
    chunk_return: np.ndarray
    done: np.ndarray
    next_features: np.ndarray
    next_proprio: np.ndarray
    intervened: np.ndarray
    policy_version: np.ndarray
    step: np.ndarray
    episode_id: int = -1
    task_id: int = 0
    robot_id: int = 0
    success: bool = False
    length: int = 0
    seed: int = -1
    #: Rows cut at the operator's steps of this episode (rollout.operator_rows; not a stored column): the replay
    #: stores them as an episode of their own right after this one.
    operator_rows: "Episode | None" = None

    def __len__(self) -> int:
        return len(self.chunk_return)

    @property
    def intervened_any(self) -> bool:
        return bool(self.intervened.any())


#: Per-transition columns, in storage order.
ARRAY_FIELDS = ("features", "proprio", "actions", "latents", "chunk_return", "done", "next_features",
                "next_proprio", "intervened", "policy_version", "step")
#: Per-episode values, repeated on each of its rows in storage.
EPISODE_FIELDS = ("episode_id", "task_id", "robot_id", "success", "length", "seed")

DTYPES = {"features": np.float16, "next_features": np.float16, "proprio": np.float32, "next_proprio": np.float32,
          "actions": np.float32, "latents": np.float32, "chunk_return": np.float32, "done": np.bool_,
          "intervened": np.bool_, "policy_version": np.int64, "step": np.int32, "episode_id": np.int64,
          "task_id": np.int16, "robot_id": np.int16, "success": np.bool_, "length": np.int32, "seed": np.int64}


@dataclass(frozen=True)
class Dims:
    """Shapes every transition of a buffer shares."""

    feature_dim: int
    proprio_dim: int
    chunk_len: int
    action_dim: int

    def shape(self, name: str) -> tuple[int, ...]:
        return {"features": (self.feature_dim,), "next_features": (self.feature_dim,),
                "proprio": (self.proprio_dim,), "next_proprio": (self.proprio_dim,),
                "actions": (self.chunk_len, self.action_dim), "latents": (self.chunk_len, self.action_dim),
                "intervened": (self.chunk_len,)}.get(name, ())


def arrow_schema(dims: Dims) -> pa.Schema:
    """The Arrow schema of a shard (fixed-size lists; (H, A) flattened, shape in metadata)."""
    arrow_types = {np.float16: pa.float16(), np.float32: pa.float32(), np.bool_: pa.bool_(), np.int64: pa.int64(),
                   np.int32: pa.int32(), np.int16: pa.int16()}
    out = []
    for name in ARRAY_FIELDS + EPISODE_FIELDS:
        t = arrow_types[DTYPES[name]]
        size = int(np.prod(dims.shape(name))) if dims.shape(name) else 0
        out.append(pa.field(name, pa.list_(t, size) if size else t))
    meta = {"rapolicy_replay_version": str(SCHEMA_VERSION), "feature_dim": str(dims.feature_dim),
            "proprio_dim": str(dims.proprio_dim), "chunk_len": str(dims.chunk_len), "action_dim": str(dims.action_dim)}
    return pa.schema(out, metadata=meta)


def episode_columns(ep: Episode, dims: Dims) -> dict[str, np.ndarray]:
    """The episode as storage columns (T rows), checked against ``dims``."""
    n = len(ep)
    cols = {}
    for name in ARRAY_FIELDS:
        a = np.asarray(getattr(ep, name), dtype=DTYPES[name])
        want = (n, *dims.shape(name))
        if a.shape != want:
            raise ValueError(f"episode {ep.episode_id}: {name} has shape {a.shape}, the replay expects {want}")
        cols[name] = a
    for name in EPISODE_FIELDS:
        cols[name] = np.full(n, getattr(ep, name), dtype=DTYPES[name])
    return cols


def to_record_batch(cols: dict[str, np.ndarray], schema: pa.Schema) -> pa.RecordBatch:
    arrays = []
    for f in schema:
        a = np.ascontiguousarray(cols[f.name])
        if pa.types.is_fixed_size_list(f.type):
            arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), f.type.list_size))
        else:
            arrays.append(pa.array(a))
    return pa.RecordBatch.from_arrays(arrays, schema=schema)


def from_table(table: pa.Table, dims: Dims) -> dict[str, np.ndarray]:
    """Storage columns from a shard table (copies into numpy)."""
    cols = {}
    for name in ARRAY_FIELDS + EPISODE_FIELDS:
        col = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(col.type):
            flat = col.flatten().to_numpy(zero_copy_only=False)
            cols[name] = flat.reshape(len(col), *dims.shape(name)).astype(DTYPES[name])
        else:
            cols[name] = col.to_numpy(zero_copy_only=False).astype(DTYPES[name])
    return cols


def dims_of(schema: pa.Schema) -> Dims:
    m = {k.decode(): v.decode() for k, v in (schema.metadata or {}).items()}
    if m.get("rapolicy_replay_version") != str(SCHEMA_VERSION):
        raise ValueError(f"replay shard of version {m.get('rapolicy_replay_version')!r}, expected {SCHEMA_VERSION}")
    return Dims(int(m["feature_dim"]), int(m["proprio_dim"]), int(m["chunk_len"]), int(m["action_dim"]))


#: Episode fields that are not stored columns.
UNSTORED = ("operator_rows",)
assert {f.name for f in fields(Episode)} == set(ARRAY_FIELDS + EPISODE_FIELDS + UNSTORED)
