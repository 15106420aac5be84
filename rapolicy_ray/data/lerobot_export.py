"""`rapolicy demos export --format lerobot`: a demo directory (data/demos.py) as a LeRobotDataset v3.0 tree.

Written into a temporary directory beside the destination and renamed when complete: a crash leaves no
half-written dataset, and an existing destination is never touched.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .demos import column_numpy, read_demos, read_meta
from .lerobot import (ACTION_NAMES, CHUNKS_SIZE, CODEBASE_VERSION, DATA_PATH, EPISODES_PATH, EPISODES_PER_FILE,
                      FEATURES, check_dataset, feature_stats, image_column, new_directory)


def _features(table: pa.Table, meta: dict) -> dict:
    """info.json's features for the columns this demo directory has."""
    f32 = lambda n, names=None: {"dtype": "float32", "shape": [n], "names": names}  # noqa: E731
    out = {"observation.state": f32(column_numpy(table, "proprio").shape[1]),
           "observation.environment_state": f32(int(meta["state_dim"])),
           "action": f32(len(ACTION_NAMES), ACTION_NAMES)}
    if "wrist_rgb" in table.column_names:
        s = int(meta["image_size"])
        for cam in ("wrist", "scene"):
            out[f"observation.images.{cam}"] = {"dtype": "image", "shape": [s, s, 3],
                                                "names": ["height", "width", "channel"]}
    out.update({"next.reward": f32(1), "next.done": {"dtype": "bool", "shape": [1], "names": None},
                "next.success": {"dtype": "bool", "shape": [1], "names": None},
                "next.truncated": {"dtype": "bool", "shape": [1], "names": None},
                "complementary_info.is_intervention": f32(1, ["is_intervention"])})
    for name, dtype in (("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"),
                        ("index", "int64"), ("task_index", "int64")):
        out[name] = {"dtype": dtype, "shape": [1], "names": None}
    return out


def _frames(table: pa.Table, tasks: list[str], fps: float) -> dict[str, np.ndarray]:
    """Every LeRobot feature of every frame, as numpy (images still as frames)."""
    ep = column_numpy(table, "episode_id").astype(np.int64)
    step = column_numpy(table, "step").astype(np.int64)
    term, trunc = column_numpy(table, "terminated").astype(bool), column_numpy(table, "truncated").astype(bool)
    last = np.r_[ep[1:] != ep[:-1], True]
    cols = {new: column_numpy(table, old) for old, new in FEATURES.items() if old in table.column_names}
    instruction = table.column("instruction").to_pylist()
    cols.update({"next.reward": column_numpy(table, "reward").astype(np.float32)[:, None],
                 "next.done": (term | trunc)[:, None], "next.truncated": trunc[:, None],
                 "next.success": (column_numpy(table, "success").astype(bool) & last)[:, None],
                 "complementary_info.is_intervention": column_numpy(table, "intervened").astype(np.float32)[:, None],
                 "timestamp": (step / fps).astype(np.float32), "frame_index": step, "episode_index": ep,
                 "index": np.arange(len(ep), dtype=np.int64),
                 "task_index": np.array([tasks.index(t) for t in instruction], np.int64)})
    return cols


def _arrow(name: str, values: np.ndarray, dtype: str) -> pa.Array:
    if dtype == "image":
        return image_column(values)
    if values.ndim == 1:
        return pa.array(values)
    flat = pa.array(np.ascontiguousarray(values).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])


def _write_data(root: Path, cols: dict, features: dict, bounds: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The data files, EPISODES_PER_FILE episodes each; returns each episode's (chunk, file)."""
    where = []
    for i in range(0, len(bounds), EPISODES_PER_FILE):
        group = bounds[i:i + EPISODES_PER_FILE]
        lo, hi = group[0][0], group[-1][1]
        k = i // EPISODES_PER_FILE
        chunk, file = divmod(k, CHUNKS_SIZE)
        path = root / DATA_PATH.format(chunk_index=chunk, file_index=file)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = pa.table({n: _arrow(n, cols[n][lo:hi], f["dtype"]) for n, f in features.items()})
        pq.write_table(table, path)
        where += [(chunk, file)] * len(group)
    return where


def export_lerobot(demo_dir, out, robot_type: str = "rapolicy-mujoco") -> dict:
    """Write the demos of ``demo_dir`` as a LeRobotDataset v3.0 at ``out`` (which must not exist yet)."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):  # before reading anything
        raise FileExistsError(f"{out} already exists and is not empty; pass a new --out (nothing was changed)")
    meta, table = read_meta(demo_dir), read_demos(demo_dir)
    fps = float(meta.get("control_hz", 10.0))
    tasks = list(dict.fromkeys(table.column("instruction").to_pylist()))
    features = _features(table, meta)
    cols = _frames(table, tasks, fps)
    ep = cols["episode_index"]
    cuts = np.flatnonzero(np.r_[True, ep[1:] != ep[:-1], True])
    bounds = [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:])]
    with new_directory(out) as tmp:
        files = _write_data(tmp, cols, features, bounds)
        seeds = [int(x) for x in column_numpy(table, "seed")[[a for a, _ in bounds]]]
        _write_meta(tmp, meta, features, cols, tasks, bounds, files, fps, robot_type, seeds)
        check_dataset(tmp)  # what we wrote is what LeRobot reads
    return {"episodes": len(bounds), "frames": len(ep), "tasks": len(tasks), "out": str(out)}


def _write_meta(root: Path, meta: dict, features: dict, cols: dict, tasks: list[str], bounds, files, fps: float,
                robot_type: str, seeds: list[int]) -> None:
    (root / "meta").mkdir(parents=True, exist_ok=True)
    n_ep, n = len(bounds), len(cols["index"])
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type, "total_episodes": n_ep,
            "total_frames": n, "total_tasks": len(tasks), "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 500, "fps": fps, "splits": {"train": f"0:{n_ep}"}, "data_path": DATA_PATH,
            "video_path": None, "features": features}
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    stats = {k: feature_stats(cols[k], f["dtype"] == "image") for k, f in features.items()}
    (root / "meta" / "stats.json").write_text(json.dumps(stats, indent=4))
    task_table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": tasks})
    pandas_meta = {b"pandas": json.dumps({"index_columns": ["task"], "columns": []}).encode()}
    pq.write_table(task_table.replace_schema_metadata(pandas_meta), root / "meta" / "tasks.parquet")
    eps = {"episode_index": list(range(n_ep)),
           "tasks": [[tasks[int(cols["task_index"][a])]] for a, _ in bounds],
           "length": [b - a for a, b in bounds], "data/chunk_index": [c for c, _ in files],
           "data/file_index": [f for _, f in files], "dataset_from_index": [a for a, _ in bounds],
           "dataset_to_index": [b for _, b in bounds], "meta/episodes/chunk_index": [0] * n_ep,
           "meta/episodes/file_index": [0] * n_ep, "rapolicy_seed": seeds}
    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(eps), path)
    (root / "meta" / "rapolicy.json").write_text(json.dumps(meta, indent=2))
