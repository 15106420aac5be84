"""`rapolicy demos import`: a LeRobotDataset v3.0 tree as a demo directory that SFT and the replay read.

Everything is read and checked first (the structure, the action and state sizes against the task's, every
image's size, every instruction against the task's prompts); only then is the demo directory written, into a
temporary name renamed when complete. A refused dataset leaves nothing behind.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..envs import ACTION_DIM, PROPRIO_DIM, TASKS, resolve_task
from ..envs.config import EnvConfig
from .demos import SCHEMA_VERSION, DemoWriter, EpisodeBuffer
from .lerobot import DATA_PATH, FEATURES, check_dataset, episode_files, new_directory, read_parquet, unpng

#: Demo column -> (LeRobot feature, the size the task needs (None: the task's state_dim)).
SIZES = {"proprio": PROPRIO_DIM, "state": None, "action": ACTION_DIM}


def _check_shapes(info: dict, task) -> None:
    """The action and state sizes the task takes, and two cameras of one square RGB size (or none)."""
    feats = info["features"]
    cams = [FEATURES[c] for c in ("wrist_rgb", "scene_rgb")]
    for col, size in SIZES.items():
        name, want = FEATURES[col], size or task.state_dim
        if name not in feats and col == "state" and all(c in feats for c in cams):
            continue  # a real robot's dataset: no privileged state, the cameras are what a vision policy reads
        if name not in feats:
            raise ValueError(f"the dataset has no {name!r} feature; {task.name} needs it ({want} values)"
                             + (" or both cameras" if col == "state" else ""))
        got = list(feats[name]["shape"])
        if got != [want]:
            raise ValueError(f"the dataset's {name!r} has shape {got}, task {task.name!r} takes [{want}]: "
                             f"import a dataset recorded for {task.name!r}'s robot")
    have = [c in feats for c in cams]
    if any(have) and not all(have):
        raise ValueError(f"the dataset has only one of the cameras {cams}; a vision policy needs both")
    shapes = {tuple(feats[c]["shape"]) for c in cams if c in feats}
    if shapes and (len(shapes) != 1 or not _square_rgb(next(iter(shapes)))):
        raise ValueError(f"the cameras' shapes {sorted(shapes)} are not one square RGB size (S, S, 3)")


def _square_rgb(shape: tuple) -> bool:
    return len(shape) == 3 and shape[0] == shape[1] and shape[2] == 3


def _frames(root: Path, info: dict) -> tuple[pa.Table, pa.Table]:
    """(frames, episodes) of the whole dataset, in episode order."""
    eps = pa.concat_tables([read_parquet(f) for f in episode_files(root)]).sort_by("episode_index")
    files = sorted({(c, f) for c, f in zip(eps.column("data/chunk_index").to_pylist(),
                                           eps.column("data/file_index").to_pylist())})
    return pa.concat_tables([read_parquet(root / DATA_PATH.format(chunk_index=c, file_index=f)) for c, f in files]), eps


def _vectors(table: pa.Table, name: str) -> np.ndarray:
    """A feature column as (N, D) numpy: fixed-size lists (ours) and lists (Hugging Face's) alike, no Python lists."""
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        return col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), -1)
    return col.to_numpy(zero_copy_only=False).reshape(len(col), -1)


def _images(table: pa.Table, name: str, size: int) -> np.ndarray:
    out = np.empty((table.num_rows, size, size, 3), np.uint8)
    for i, cell in enumerate(table.column(name).to_pylist()):
        img = unpng(cell["bytes"], f"{name} of frame {i}")
        if img.shape != (size, size, 3):
            raise ValueError(f"{name} of frame {i} is {img.shape[1]}x{img.shape[0]}, the dataset declares "
                             f"{size}x{size}: re-export the dataset with one image size")
        out[i] = img
    return out


def import_lerobot(dataset, out, task: str) -> dict:
    """Read the LeRobotDataset at ``dataset`` as episodes of ``task`` into the new demo directory ``out``."""
    root, out = Path(dataset), Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} already exists and is not empty; pass a new --out (nothing was changed)")
    task_obj = TASKS[resolve_task(task)]()
    info = check_dataset(root)
    _check_shapes(info, task_obj)
    extra_path = root / "meta" / "rapolicy.json"
    extra = json.loads(extra_path.read_text()) if extra_path.exists() else {}
    if abs(float(info["fps"]) - EnvConfig().control_hz) > 1e-6:
        raise ValueError(f"the dataset runs at {info['fps']} fps, the tasks' control rate is "
                         f"{EnvConfig().control_hz} Hz: resample it to one action per control step")
    data, eps = _frames(root, info)
    cams = FEATURES["wrist_rgb"] in info["features"]
    size = int(info["features"][FEATURES["wrist_rgb"]]["shape"][0]) if cams else None
    cols = {c: _vectors(data, FEATURES[c]) for c in SIZES if FEATURES[c] in info["features"]}
    if "state" not in cols:  # recorded as zeros, and said so in meta.json
        cols["state"] = np.zeros((data.num_rows, task_obj.state_dim), np.float32)
        extra = {**extra, "privileged_state": "absent (zeros): the dataset has none"}
    if cams:
        cols["wrist_rgb"], cols["scene_rgb"] = (_images(data, FEATURES[c], size) for c in ("wrist_rgb", "scene_rgb"))
    tasks = read_parquet(root / "meta" / "tasks.parquet").column("task").to_pylist()
    instructions = [tasks[i] for i in data.column("task_index").to_pylist()]
    unknown = sorted(set(instructions) - set(task_obj.prompts))
    if unknown:
        raise ValueError(f"instructions {unknown} are not prompts of {task_obj.name!r} "
                         f"({list(task_obj.prompts)}); rename them in meta/tasks.parquet")
    return _write(out, task_obj, data, eps, cols, instructions, size, extra)


def _write(out: Path, task, data: pa.Table, eps: pa.Table, cols: dict, instructions: list[str], size, extra: dict):
    meta = {k: v for k, v in extra.items() if k not in ("schema_version", "task", "image_size", "state_dim",
                                                        "episodes")}
    meta.setdefault("chunk_len", task.chunk_len)
    meta.setdefault("prompts", list(task.prompts))
    col = lambda name: _vectors(data, name)[:, 0]  # noqa: E731  (LeRobot's scalars are shape [1])
    reward, done, trunc = col("next.reward"), col("next.done").astype(bool), col("next.truncated").astype(bool) \
        if "next.truncated" in data.column_names else np.zeros(data.num_rows, bool)
    success = col("next.success").astype(bool) if "next.success" in data.column_names else np.zeros(data.num_rows, bool)
    flag = "complementary_info.is_intervention"
    intervened = col(flag).astype(bool) if flag in data.column_names else np.zeros(data.num_rows, bool)
    seeds = eps.column("rapolicy_seed").to_pylist() if "rapolicy_seed" in eps.column_names else None
    with new_directory(out) as tmp:
        writer = DemoWriter(tmp, task.name, task.state_dim, size, meta={**meta, "imported_from": "lerobot v3.0"})
        for i, (a, b) in enumerate(zip(eps.column("dataset_from_index").to_pylist(),
                                       eps.column("dataset_to_index").to_pylist())):
            ep = EpisodeBuffer(seeds[i] if seeds else i, task.prompts.index(instructions[a]), instructions[a])
            for t in range(a, b):
                obs = {"proprio": cols["proprio"][t]}
                if size:
                    obs.update(wrist_rgb=cols["wrist_rgb"][t], scene_rgb=cols["scene_rgb"][t])
                ep.add(obs, {"privileged": cols["state"][t]}, cols["action"][t], float(reward[t]),
                       bool(done[t] and not trunc[t]), bool(trunc[t]), bool(intervened[t]))
            writer.write(ep, success=bool(success[a:b].any()))
    return {"episodes": writer.count, "frames": data.num_rows, "out": str(out), "schema_version": SCHEMA_VERSION}
