"""Recorded episodes as Arrow IPC files: one file per episode, one row per control step.

Layout of a demo directory::

    DIR/meta.json                  task, schema version, image size, action limits, seeds
    DIR/episode_000000.arrow       Arrow IPC file, one record batch, columns below
    ...

Columns (``step_schema``); row t holds the observation *before* action t:

=================  ==========================================  ==============================
name               type                                        meaning
=================  ==========================================  ==============================
episode_id         int64                                       index within this directory
step               int32                                       control step t
seed               int64                                       reset seed of the episode
task               string                                      task name
prompt             int8                                        prompt index (five-task: 0..4)
instruction        string                                      the prompt's text
proprio            fixed_size_list<float32>[11]                proprioception at t
state              fixed_size_list<float32>[state_dim]         privileged state at t
action             fixed_size_list<float32>[5]                 normalised action executed at t
reward             float32                                     reward after action t
terminated         bool                                        episode ended by success/failure
truncated          bool                                        episode ended by the time limit
intervened         bool                                        an operator chose action t
success            bool                                        the episode succeeded (all rows)
wrist_rgb          fixed_shape_tensor<uint8>[S, S, 3]          wrist camera at t (if recorded)
scene_rgb          fixed_shape_tensor<uint8>[S, S, 3]          scene camera at t (if recorded)
=================  ==========================================  ==============================

Each episode is written to a temporary name and renamed when complete, so a
crash never leaves a half-written episode behind and finished ones stay.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..core.paths import make_directory, read_json_file
from ..envs.env import ACTION_DIM, PROPRIO_DIM

SCHEMA_VERSION = 1
EPISODE_GLOB = "episode_*.arrow"


def step_schema(state_dim: int, image_size: int | None) -> pa.Schema:
    """The per-step schema; ``image_size`` None records no frames."""
    fields = [
        pa.field("episode_id", pa.int64()), pa.field("step", pa.int32()), pa.field("seed", pa.int64()),
        pa.field("task", pa.string()), pa.field("prompt", pa.int8()), pa.field("instruction", pa.string()),
        pa.field("proprio", pa.list_(pa.float32(), PROPRIO_DIM)),
        pa.field("state", pa.list_(pa.float32(), state_dim)),
        pa.field("action", pa.list_(pa.float32(), ACTION_DIM)),
        pa.field("reward", pa.float32()), pa.field("terminated", pa.bool_()), pa.field("truncated", pa.bool_()),
        pa.field("intervened", pa.bool_()), pa.field("success", pa.bool_()),
    ]
    if image_size:
        img = pa.fixed_shape_tensor(pa.uint8(), [image_size, image_size, 3])
        fields += [pa.field("wrist_rgb", img), pa.field("scene_rgb", img)]
    return pa.schema(fields, metadata={"rapolicy_schema_version": str(SCHEMA_VERSION)})


def fixed_list(a: np.ndarray) -> pa.FixedSizeListArray:
    """(N, D) numpy -> FixedSizeList array without copying the values."""
    a = np.ascontiguousarray(a)
    return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1])


def tensor_column(frames: np.ndarray) -> pa.ExtensionArray:
    return pa.FixedShapeTensorArray.from_numpy_ndarray(np.ascontiguousarray(frames))


@dataclass
class EpisodeBuffer:
    """Steps of one episode being recorded (lists of per-step arrays)."""

    seed: int
    prompt: int
    instruction: str

    def __post_init__(self):
        self.proprio, self.state, self.action, self.reward = [], [], [], []
        self.terminated, self.truncated, self.intervened = [], [], []
        self.wrist, self.scene = [], []

    def add(self, obs: dict, info: dict, action, reward, terminated, truncated, intervened=False) -> None:
        self.proprio.append(obs["proprio"])
        self.state.append(info["privileged"])
        if "wrist_rgb" in obs:
            self.wrist.append(obs["wrist_rgb"])
            self.scene.append(obs["scene_rgb"])
        self.action.append(np.asarray(action, np.float32))
        self.reward.append(reward)
        self.terminated.append(terminated)
        self.truncated.append(truncated)
        self.intervened.append(intervened)

    def __len__(self) -> int:
        return len(self.action)


class DemoWriter:
    """Writes episodes of one task into a directory (see the module docstring)."""

    def __init__(self, out: str | os.PathLike, task: str, state_dim: int, image_size: int | None, meta: dict,
                 append: bool = False):
        """``append``: continue after the episodes already there (a resumed or restarted rollout's recording),
        which must be of this task and shape; else an empty directory is required."""
        self.out = make_directory(out, "--out")
        existing = sorted(self.out.glob(EPISODE_GLOB))
        if existing and not append:
            raise FileExistsError(
                f"{self.out} already holds {len(existing)} recorded episodes; pass an empty --out "
                "directory (nothing there was changed)")
        if existing and (read_meta(self.out)["task"], read_meta(self.out)["image_size"]) != (task, image_size):
            raise ValueError(f"{self.out} holds episodes of another task or image size; record elsewhere")
        self.task = task
        self.schema = step_schema(state_dim, image_size)
        self.count = len(existing)
        self.meta = {"schema_version": SCHEMA_VERSION, "task": task, "image_size": image_size,
                     "state_dim": state_dim, **meta}
        self._write_meta()

    def _write_meta(self) -> None:
        tmp = self.out / "meta.json.tmp"
        tmp.write_text(json.dumps({**self.meta, "episodes": self.count}, indent=2))
        tmp.replace(self.out / "meta.json")

    def write(self, ep: EpisodeBuffer, success: bool) -> Path:
        n = len(ep)
        cols = {
            "episode_id": pa.array(np.full(n, self.count, np.int64)),
            "step": pa.array(np.arange(n, dtype=np.int32)),
            "seed": pa.array(np.full(n, ep.seed, np.int64)),
            "task": pa.array([self.task] * n),
            "prompt": pa.array(np.full(n, ep.prompt, np.int8)),
            "instruction": pa.array([ep.instruction] * n),
            "proprio": fixed_list(np.stack(ep.proprio).astype(np.float32)),
            "state": fixed_list(np.stack(ep.state).astype(np.float32)),
            "action": fixed_list(np.stack(ep.action)),
            "reward": pa.array(np.asarray(ep.reward, np.float32)),
            "terminated": pa.array(np.asarray(ep.terminated, bool)),
            "truncated": pa.array(np.asarray(ep.truncated, bool)),
            "intervened": pa.array(np.asarray(ep.intervened, bool)),
            "success": pa.array(np.full(n, success, bool)),
        }
        if "wrist_rgb" in self.schema.names:
            cols["wrist_rgb"] = tensor_column(np.stack(ep.wrist))
            cols["scene_rgb"] = tensor_column(np.stack(ep.scene))
        batch = pa.RecordBatch.from_arrays([cols[f.name] for f in self.schema], schema=self.schema)
        path = self.out / f"episode_{self.count:06d}.arrow"
        tmp = path.with_suffix(".arrow.tmp")
        with pa.OSFile(str(tmp), "wb") as sink, pa.ipc.new_file(sink, self.schema) as w:
            w.write_batch(batch)
        os.replace(tmp, path)
        self.count += 1
        self._write_meta()
        return path


def read_meta(directory: str | os.PathLike) -> dict:
    path = Path(directory) / "meta.json"
    if not path.exists():
        raise FileNotFoundError(f"{directory} is not a demo directory (no meta.json); record one with "
                                "`rapolicy demos --task TASK --out DIR`")
    meta = read_json_file(path, "the demo directory's meta.json is damaged: re-record the demos")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(f"{directory} was written with demo schema version {meta.get('schema_version')}, "
                         f"this rapolicy reads version {SCHEMA_VERSION}; re-record the demos")
    return meta


def read_episode(path: str | os.PathLike) -> pa.Table:
    """One episode file, memory-mapped (no copy of the frames)."""
    try:
        with pa.memory_map(str(path)) as src:
            return pa.ipc.open_file(src).read_all()
    except pa.ArrowInvalid as e:
        raise ValueError(f"{path} is not a readable Arrow IPC episode file ({e}); delete or re-record it") from e


def read_demos(directory: str | os.PathLike) -> pa.Table:
    """All episodes of a demo directory as one table (episode order)."""
    read_meta(directory)
    files = sorted(Path(directory).glob(EPISODE_GLOB))
    if not files:
        raise FileNotFoundError(f"{directory} holds no {EPISODE_GLOB} files")
    tables = [read_episode(f) for f in files]
    for f, t in zip(files, tables):
        if not t.schema.equals(tables[0].schema):
            diff = sorted(set(map(str, t.schema)) ^ set(map(str, tables[0].schema)))
            raise ValueError(f"{f} has another schema than {files[0].name} (they differ in {'; '.join(diff[:3])}): "
                             "every episode of a demo directory comes from one recording; move it to its own "
                             "directory")
    return pa.concat_tables(tables)


def column_numpy(table: pa.Table, name: str) -> np.ndarray:
    """A column as numpy: (N, D) for fixed-size lists, (N, *shape) for tensors."""
    col = table.column(name).combine_chunks()
    if isinstance(col.type, pa.FixedShapeTensorType):
        return col.to_numpy_ndarray()
    if pa.types.is_fixed_size_list(col.type):
        return col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), col.type.list_size)
    return col.to_numpy(zero_copy_only=False)
